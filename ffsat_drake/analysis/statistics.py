"""Statistics of Monte Carlo campaigns: a thin layer over :mod:`scipy.stats`.

What it adds to scipy: results as plain dicts of floats (the columns of the campaign tables);
non-finite values (NaN from a failed run, ±inf) left out of every sample, with the count kept;
a defined answer for degenerate samples (see :func:`welch`); and
:func:`ratio_of_geometric_means`, Welch's interval on log values mapped back by exp, so a ratio
of typical errors comes with its (asymmetric, log-space) confidence interval.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Iterable

import numpy as np

#: The confidence level used when none is given.
CONFIDENCE = 0.95


def _check_confidence(confidence: float) -> None:
    if not 0.0 < confidence < 1.0:  # also rejects nan
        raise ValueError(f"confidence = {confidence!r}: must be in (0, 1)")


def _finite(values: Iterable[float]) -> np.ndarray:
    x = np.asarray(list(values) if not isinstance(values, np.ndarray) else values, dtype=float)
    return x[np.isfinite(x)]


def describe(values: Iterable[float], *, confidence: float = CONFIDENCE) -> dict[str, float]:
    """Count, mean, sample std (ddof = 1), standard error of the mean and the Student-t
    confidence interval of the mean (mean ± t_{(1+confidence)/2, n-1} · std / sqrt(n)) of the
    finite values (NaN, e.g. a failed run's metric, and ±inf are left out: ``count`` says how
    many were used). With fewer than 2 values std and the interval are NaN; with none, the mean
    too."""
    _check_confidence(confidence)
    x = _finite(values)
    n = len(x)
    nan = math.nan
    mean = float(np.mean(x)) if n else nan
    if n < 2:
        return {"count": n, "mean": mean, "std": nan, "sem": nan, "ci_low": nan, "ci_high": nan}
    std = float(np.std(x, ddof=1))
    sem = std / math.sqrt(n)
    from scipy import stats  # here: scipy.stats takes ~1 s to import, every command would wait

    half = float(stats.t.ppf(0.5 + 0.5 * confidence, n - 1)) * sem
    return {
        "count": n,
        "mean": mean,
        "std": std,
        "sem": sem,
        "ci_low": mean - half,
        "ci_high": mean + half,
    }


def welch(
    a: Iterable[float], b: Iterable[float], *, confidence: float = CONFIDENCE
) -> dict[str, float]:
    """Welch's t interval of mean(a) - mean(b) (unequal variances, ``scipy.stats.ttest_ind``
    with ``equal_var=False``): the difference, its standard error sqrt(s_a²/n_a + s_b²/n_b),
    the Welch-Satterthwaite degrees of freedom, the confidence interval and the two-sided
    p-value of "no difference". Finite values only; each sample needs at least 2 (ValueError
    otherwise).

    If both samples are constant (each has all its values equal) the difference is known
    exactly: se = 0, df = inf, the interval is the single point, and the p-value is 1 if the
    constants are equal, else 0 (scipy would give NaN)."""
    _check_confidence(confidence)
    x, y = _finite(a), _finite(b)
    if len(x) < 2 or len(y) < 2:
        raise ValueError(
            f"Welch's test needs at least 2 finite values per sample, got {len(x)} and {len(y)}"
        )
    constant_x, constant_y = np.ptp(x) == 0, np.ptp(y) == 0
    if constant_x and constant_y:
        diff = float(x[0] - y[0])
        return {
            "difference": diff,
            "se": 0.0,
            "df": math.inf,
            "ci_low": diff,
            "ci_high": diff,
            "p_value": 1.0 if diff == 0.0 else 0.0,
        }
    from scipy import stats

    with warnings.catch_warnings():
        if constant_x or constant_y:  # its variance is exactly 0, not a precision loss
            warnings.filterwarnings("ignore", "Precision loss", RuntimeWarning)
        result = stats.ttest_ind(x, y, equal_var=False)
    interval = result.confidence_interval(confidence_level=confidence)
    return {
        "difference": float(np.mean(x) - np.mean(y)),
        "se": math.sqrt(np.var(x, ddof=1) / len(x) + np.var(y, ddof=1) / len(y)),
        "df": float(result.df),
        "ci_low": float(interval.low),
        "ci_high": float(interval.high),
        "p_value": float(result.pvalue),
    }


def geometric_mean(values: Iterable[float]) -> float:
    """exp(mean(log x)) of the finite values (all must be > 0); NaN if there are none."""
    x = _finite(values)
    if len(x) == 0:
        return math.nan
    if np.any(x <= 0):
        raise ValueError("a geometric mean needs positive values")
    from scipy import stats

    return float(stats.gmean(x))


def geometric_interval(
    values: Iterable[float], *, confidence: float = CONFIDENCE
) -> tuple[float, float, float]:
    """(geometric mean, low, high) of the finite values (all must be > 0): exp of the mean log
    and of its Student-t confidence interval (:func:`describe` of the logs), the interval of a
    log-normal quantity such as a steady error. With fewer than 2 values the interval is NaN;
    with none, the mean too."""
    x = _finite(values)
    if np.any(x <= 0):
        raise ValueError("a geometric interval needs positive values")
    d = describe(np.log(x), confidence=confidence)
    return math.exp(d["mean"]), math.exp(d["ci_low"]), math.exp(d["ci_high"])


def ratio_of_geometric_means(
    a: Iterable[float], b: Iterable[float], *, confidence: float = CONFIDENCE
) -> dict[str, float]:
    """gmean(a) / gmean(b) with the confidence interval from Welch's t on the log values
    (exp of the interval of mean(log a) - mean(log b)), the Welch df and the p-value of
    "ratio = 1", and the sample sizes n_a, n_b. Finite values only, which must be positive and
    at least 2 per sample (ValueError otherwise). Two constant samples give the exact ratio,
    a one-point interval, df = inf and p = 1 if they are equal, else 0 (see :func:`welch`)."""
    x, y = _finite(a), _finite(b)
    if np.any(x <= 0) or np.any(y <= 0):
        raise ValueError("a ratio of geometric means needs positive values")
    w = welch(np.log(x), np.log(y), confidence=confidence)
    return {
        "ratio": math.exp(w["difference"]),
        "ci_low": math.exp(w["ci_low"]),
        "ci_high": math.exp(w["ci_high"]),
        "df": w["df"],
        "p_value": w["p_value"],
        "n_a": len(x),
        "n_b": len(y),
    }


def wilson_interval(
    successes: int, trials: int, *, confidence: float = CONFIDENCE
) -> tuple[float, float]:
    """The Wilson score interval of a success rate: ``successes`` of ``trials`` (integers,
    0 <= successes <= trials, trials >= 1). With z the normal quantile at (1 + confidence) / 2
    and p = successes / trials, the centre (p + z²/2n) / (1 + z²/n) ± z sqrt(p(1-p)/n +
    z²/4n²) / (1 + z²/n): unlike the normal approximation it stays in [0, 1] and is not empty
    at 0 or n successes (20 of 20 at 95 %: [0.839, 1])."""
    _check_confidence(confidence)
    if not (
        isinstance(successes, int | np.integer)
        and isinstance(trials, int | np.integer)
        and 0 <= successes <= trials
        and trials >= 1
    ):
        raise ValueError(f"successes, trials = {successes!r}, {trials!r}: need 0 <= k <= n, n >= 1")
    from scipy import stats  # here: see describe

    z = float(stats.norm.ppf(0.5 + 0.5 * confidence))
    n, p = float(trials), successes / trials
    scale = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / scale
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / scale
    low, high = centre - half, centre + half
    # At 0 or n successes one end is exactly 0 or 1 (the formula's rounding aside).
    return (0.0 if successes == 0 else low), (1.0 if successes == trials else high)
