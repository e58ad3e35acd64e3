"""Statistics of Monte Carlo campaigns, numpy and the standard library only (no scipy).

- :func:`t_ppf` / :func:`t_cdf` / :func:`t_sf`: Student's t distribution (the quantile by a
  safeguarded Newton iteration on the exact CDF, written with the regularised incomplete beta
  function evaluated by its continued fraction; relative error ~1e-12 or less for df <= 1000,
  fractional dfs (Welch's test) included, and ~1e-8 for larger df; checked against scipy).
- :func:`describe`: count, mean, sample standard deviation (ddof = 1), standard error and the
  Student-t confidence interval of the mean of a sample.
- :func:`welch`: Welch's unequal-variance t interval (and two-sided p-value) of a difference of
  means; :func:`ratio_of_geometric_means` applies it to log values, so that a ratio of typical
  errors comes with its confidence interval.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from statistics import NormalDist

import numpy as np

#: The confidence level used when none is given.
CONFIDENCE = 0.95

_EPS = 1e-15
_MAX_ITERATIONS = 20_000


def _check_df(df: float) -> float:
    if isinstance(df, bool) or not isinstance(df, (int, float, np.integer, np.floating)):
        raise ValueError(f"df = {df!r}: must be a number > 0")
    df = float(df)
    if not df > 0:  # also rejects nan
        raise ValueError(f"df = {df!r}: must be a number > 0 (or inf)")
    return df


def _beta_continued_fraction(a: float, b: float, x: float) -> float:
    """The continued fraction of I_x(a, b) (modified Lentz), converging for x < (a+1)/(a+b+2)."""
    tiny = 1e-300
    qab, qap, qam = a + b, a + 1.0, a - 1.0
    c, d = 1.0, 1.0 - qab * x / qap
    d = 1.0 / (d if abs(d) > tiny else tiny)
    h = d
    for m in range(1, _MAX_ITERATIONS + 1):
        m2 = 2 * m
        for numerator in (
            m * (b - m) * x / ((qam + m2) * (a + m2)),
            -(a + m) * (qab + m) * x / ((a + m2) * (qap + m2)),
        ):
            d = 1.0 + numerator * d
            d = 1.0 / (d if abs(d) > tiny else tiny)
            c = 1.0 + numerator / c
            c = c if abs(c) > tiny else tiny
            delta = c * d
            h *= delta
        if abs(delta - 1.0) < _EPS:
            return h
    raise ArithmeticError(f"incomplete beta I_{x}({a}, {b}): no convergence")


def _stirling_correction(x: float) -> float:
    """lgamma(x) - [(x - 1/2) log x - x + log(2 pi) / 2], for x >= 100 (error < 1e-17)."""
    return 1.0 / (12.0 * x) - 1.0 / (360.0 * x**3) + 1.0 / (1260.0 * x**5)


def _log_beta(a: float, b: float) -> float:
    """log B(a, b) = lgamma(a) + lgamma(b) - lgamma(a + b), without the cancellation of the
    lgamma difference when one argument is large (the t distribution at large df)."""
    small, large = min(a, b), max(a, b)
    if large < 100.0:
        return math.lgamma(a) + math.lgamma(b) - math.lgamma(a + b)
    # lgamma(large + small) - lgamma(large) by Stirling's series, written without cancellation.
    difference = (
        (large - 0.5) * math.log1p(small / large)
        + small * math.log(large + small)
        - small
        + _stirling_correction(large + small)
        - _stirling_correction(large)
    )
    return math.lgamma(small) - difference


def betainc(a: float, b: float, x: float) -> float:
    """The regularised incomplete beta function I_x(a, b), for a, b > 0 and x in [0, 1]."""
    if not (a > 0 and b > 0):
        raise ValueError(f"betainc: a = {a!r} and b = {b!r} must be > 0")
    if not 0.0 <= x <= 1.0:
        raise ValueError(f"betainc: x = {x!r} must be in [0, 1]")
    if x == 0.0 or x == 1.0:
        return x
    return _betainc(a, b, x, 1.0 - x, math.log(x), math.log1p(-x))


def _betainc(a: float, b: float, x: float, y: float, log_x: float, log_y: float) -> float:
    """I_x(a, b) given x, y = 1 - x and their logs, each computed accurately by the caller."""
    log_front = a * log_x + b * log_y - _log_beta(a, b)
    if x < (a + 1.0) / (a + b + 2.0):
        return math.exp(log_front) * _beta_continued_fraction(a, b, x) / a
    return 1.0 - math.exp(log_front) * _beta_continued_fraction(b, a, y) / b


def t_sf(t: float, df: float) -> float:
    """P(T > t) for Student's t with ``df`` degrees of freedom (df = inf: the normal)."""
    df = _check_df(df)
    t = float(t)
    if math.isnan(t):
        return math.nan
    if math.isinf(df):
        return NormalDist().cdf(-t)
    if math.isinf(t):
        return 0.0 if t > 0 else 1.0
    if t == 0.0:
        return 0.5
    # With r = t^2 / df: x = df / (df + t^2) = 1 / (1 + r) and 1 - x = r / (1 + r).
    r = t * t / df
    x, y = 1.0 / (1.0 + r), r / (1.0 + r)
    log_x, log_y = -math.log1p(r), math.log(r) - math.log1p(r)
    if t * t < 0.01:  # P(|T| < |t|) = I_{1-x}(1/2, df/2): relative accuracy near t = 0
        tail = 0.5 - 0.5 * _betainc(0.5, 0.5 * df, y, x, log_y, log_x)
    else:  # P(|T| > |t|) = I_x(df/2, 1/2): accurate in the tails
        tail = 0.5 * _betainc(0.5 * df, 0.5, x, y, log_x, log_y)
    return tail if t > 0 else 1.0 - tail


def t_cdf(t: float, df: float) -> float:
    """P(T <= t) for Student's t with ``df`` degrees of freedom."""
    return 1.0 - t_sf(t, df) if t > 0 else t_sf(-t, df)


def t_pdf(t: float, df: float) -> float:
    """The density of Student's t with ``df`` degrees of freedom."""
    df = _check_df(df)
    if math.isinf(df):
        return math.exp(-0.5 * t * t) / math.sqrt(2.0 * math.pi)
    log_norm = -_log_beta(0.5 * df, 0.5) - 0.5 * math.log(df)
    return math.exp(log_norm - 0.5 * (df + 1) * math.log1p(t * t / df))


def t_ppf(p: float, df: float) -> float:
    """The quantile (inverse CDF) of Student's t: the t with P(T <= t) = p, for p in (0, 1) and
    df > 0 (fractional allowed; inf gives the normal quantile).

    Closed forms for df = 1 and 2; otherwise Newton's method on the smaller tail (no
    cancellation near p = 0 or 1), started from the Cornish-Fisher expansion around the normal
    quantile and kept inside a bracket.
    """
    df = _check_df(df)
    p = float(p)
    if not 0.0 < p < 1.0:
        raise ValueError(f"p = {p!r}: must be a probability in (0, 1)")
    if p == 0.5:
        return 0.0
    return _t_upper_quantile(1.0 - p, df) if p > 0.5 else -_t_upper_quantile(p, df)


def _t_upper_quantile(q: float, df: float) -> float:
    """The t > 0 with P(T > t) = q, for q in (0, 1/2)."""
    if math.isinf(df):
        return -NormalDist().inv_cdf(q)
    if df == 1.0:
        return 1.0 / math.tan(math.pi * q)
    if df == 2.0:
        return (1.0 - 2.0 * q) / math.sqrt(2.0 * q * (1.0 - q))
    z = -NormalDist().inv_cdf(q)
    # Abramowitz & Stegun 26.7.5: a good start for df >= 3, too large for small df (kept in the
    # bracket below either way).
    t = (
        z
        + (z**3 + z) / (4 * df)
        + (5 * z**5 + 16 * z**3 + 3 * z) / (96 * df**2)
        + (3 * z**7 + 19 * z**5 + 17 * z**3 - 15 * z) / (384 * df**3)
    )
    low, high = 0.0, max(t, 1.0)
    while t_sf(high, df) > q:  # grow the bracket until it holds the root
        low, high = high, 2.0 * high
    t = min(max(t, low), high)
    for _ in range(200):
        f = t_sf(t, df) - q  # decreasing in t
        if f == 0.0:
            return t
        if f > 0:
            low = t
        else:
            high = t
        new = t + f / t_pdf(t, df)  # Newton, f' = -pdf
        if not low < new < high:  # outside the bracket: bisect instead
            new = 0.5 * (low + high)
        if abs(new - t) <= 1e-15 * abs(t):
            return new
        t = new
    return t


def _finite(values: Iterable[float]) -> np.ndarray:
    x = np.asarray(list(values) if not isinstance(values, np.ndarray) else values, dtype=float)
    return x[np.isfinite(x)]


def describe(values: Iterable[float], *, confidence: float = CONFIDENCE) -> dict[str, float]:
    """Count, mean, sample std (ddof = 1), standard error of the mean and the Student-t
    confidence interval of the mean (mean ± t_{(1+confidence)/2, n-1} · std / sqrt(n)) of the
    finite values (NaN, e.g. a failed run's metric, and ±inf are left out: ``count`` says how
    many were used). With fewer than 2 values std and the interval are NaN; with none, the mean
    too."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence!r}: must be in (0, 1)")
    x = _finite(values)
    n = len(x)
    nan = math.nan
    mean = float(np.mean(x)) if n else nan
    if n < 2:
        return {
            "count": n,
            "mean": mean,
            "std": nan,
            "sem": nan,
            "ci_low": nan,
            "ci_high": nan,
        }
    std = float(np.std(x, ddof=1))
    sem = std / math.sqrt(n)
    half = t_ppf(0.5 + 0.5 * confidence, n - 1) * sem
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
    """Welch's t interval of mean(a) - mean(b) (unequal variances): the difference, its
    standard error sqrt(s_a²/n_a + s_b²/n_b), the Welch-Satterthwaite degrees of freedom, the
    confidence interval and the two-sided p-value of "no difference". Finite values only; each
    sample needs at least 2 (ValueError otherwise)."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence = {confidence!r}: must be in (0, 1)")
    x, y = _finite(a), _finite(b)
    if len(x) < 2 or len(y) < 2:
        raise ValueError(
            f"Welch's test needs at least 2 finite values per sample, got {len(x)} and {len(y)}"
        )
    va, vb = np.var(x, ddof=1) / len(x), np.var(y, ddof=1) / len(y)
    diff = float(np.mean(x) - np.mean(y))
    se = float(math.sqrt(va + vb))
    if se == 0.0:  # both samples constant
        return {
            "difference": diff,
            "se": 0.0,
            "df": math.inf,
            "ci_low": diff,
            "ci_high": diff,
            "p_value": 1.0 if diff == 0.0 else 0.0,
        }
    df = float((va + vb) ** 2 / (va**2 / (len(x) - 1) + vb**2 / (len(y) - 1)))
    half = t_ppf(0.5 + 0.5 * confidence, df) * se
    return {
        "difference": diff,
        "se": se,
        "df": df,
        "ci_low": diff - half,
        "ci_high": diff + half,
        "p_value": min(1.0, 2.0 * t_sf(abs(diff) / se, df)),
    }


def geometric_mean(values: Iterable[float]) -> float:
    """exp(mean(log x)) of the finite values (all must be > 0)."""
    x = _finite(values)
    if len(x) == 0:
        return math.nan
    if np.any(x <= 0):
        raise ValueError("a geometric mean needs positive values")
    return float(np.exp(np.mean(np.log(x))))


def ratio_of_geometric_means(
    a: Iterable[float], b: Iterable[float], *, confidence: float = CONFIDENCE
) -> dict[str, float]:
    """gmean(a) / gmean(b) with the confidence interval from Welch's t on the log values
    (exp of the interval of mean(log a) - mean(log b)), the Welch df and the p-value of
    "ratio = 1". Values must be positive (ValueError otherwise)."""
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
