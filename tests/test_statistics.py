"""ffsat_drake.statistics: the intervals against printed t tables and closed forms, Welch's test
and the ratio of geometric means against the textbook formulas evaluated here, and the handling
of failed runs and degenerate samples."""

import math

import numpy as np
import pytest
from scipy import stats as scipy_stats

from ffsat_drake.analysis import statistics as st

# Two-sided 95 % critical values t_{0.975, df} as printed in a standard t table (3 decimals;
# the last row, df = inf, is the normal 1.960).
T_TABLE_95 = [(1, 12.706), (2, 4.303), (5, 2.571), (10, 2.228), (30, 2.042), (10**6, 1.960)]


def _unit_sem_sample(n: int) -> np.ndarray:
    """n values with standard error of the mean 1 (up to rounding)."""
    z = np.arange(n, dtype=float)
    return (z - z.mean()) / (z.std(ddof=1) / math.sqrt(n))


@pytest.mark.parametrize("df, table", T_TABLE_95)
def test_describe_interval_uses_the_tabulated_t_quantile(df, table):
    d = st.describe(_unit_sem_sample(df + 1))
    assert d["count"] == df + 1 and d["sem"] == pytest.approx(1.0, rel=1e-12)
    # The table is rounded to 3 decimals, so the exact quantile is within half a unit of the
    # last digit: 5e-4. (Using df = n rather than n - 1 misses the df = 30 row by 2.5e-3.)
    assert (d["ci_high"] - d["mean"]) / d["sem"] == pytest.approx(table, abs=5e-4)
    assert (d["mean"] - d["ci_low"]) / d["sem"] == pytest.approx(table, abs=5e-4)


def test_describe_a_known_sample():
    d = st.describe([1, 2, 3, 4, 5])
    # mean 3, s^2 = 10 / 4, sem = sqrt(2.5 / 5); t_{0.975, 4} = 2.776445 (6-decimal table).
    assert d["count"] == 5 and d["mean"] == 3.0
    assert d["std"] == pytest.approx(math.sqrt(2.5), rel=1e-15)
    assert d["sem"] == pytest.approx(math.sqrt(0.5), rel=1e-15)
    assert d["ci_low"] == pytest.approx(3 - 2.776445 * math.sqrt(0.5), abs=1e-6)
    assert d["ci_high"] == pytest.approx(3 + 2.776445 * math.sqrt(0.5), abs=1e-6)
    # 90 % interval: t_{0.95, 4} = 2.131847.
    d90 = st.describe([1, 2, 3, 4, 5], confidence=0.90)
    assert d90["ci_high"] == pytest.approx(3 + 2.131847 * math.sqrt(0.5), abs=1e-6)


@pytest.mark.filterwarnings("error")  # small samples take their own path, not numpy's warning
def test_describe_skips_failed_runs_and_small_samples():
    d = st.describe([2.0, float("nan"), 4.0, float("-inf"), float("inf")])
    assert d["count"] == 2 and d["mean"] == 3.0 and d["std"] == pytest.approx(math.sqrt(2))
    # sem = 1 and t_{0.975, 1} = cot(pi / 40) = 12.706205 (6 decimals).
    assert d["ci_high"] - d["mean"] == pytest.approx(12.706205, abs=1e-6)
    one = st.describe([7.0])
    assert one["count"] == 1 and one["mean"] == 7.0 and math.isnan(one["std"])
    assert math.isnan(one["sem"]) and math.isnan(one["ci_low"]) and math.isnan(one["ci_high"])
    none = st.describe(iter([]))
    assert none["count"] == 0 and math.isnan(none["mean"]) and math.isnan(none["ci_high"])
    constant = st.describe([0.5] * 4)
    assert constant["std"] == 0.0 and constant["ci_low"] == constant["ci_high"] == 0.5


def test_confidence_interval_coverage():
    """Seeded: the 95 % t interval of n = 5 normal samples covers the true mean ~95 % of the
    time (a normal quantile instead of t would give ~88 %)."""
    rng = np.random.default_rng(20240601)
    trials, covered = 2000, 0
    for _ in range(trials):
        d = st.describe(rng.normal(3.0, 2.0, size=5))
        covered += d["ci_low"] <= 3.0 <= d["ci_high"]
    assert 0.935 <= covered / trials <= 0.965, covered / trials


def test_welch_closed_form_at_two_degrees_of_freedom():
    # Two samples of 2 with equal variances 2: se^2 = 2/2 + 2/2 = 2 and the Welch-Satterthwaite
    # df = 2^2 / (1^2/1 + 1^2/1) = 2, where Student's t has the closed forms
    # quantile t_p = (2p - 1) / sqrt(2 p (1 - p)) and P(|T| > t) = 1 - t / sqrt(2 + t^2).
    w = st.welch([0.0, 2.0], [5.0, 7.0])
    t_975 = 0.95 / math.sqrt(2 * 0.975 * 0.025)  # 4.3027, the table's 4.303
    t = 5 / math.sqrt(2)
    assert w["difference"] == -5.0 and w["se"] == pytest.approx(math.sqrt(2), rel=1e-15)
    assert w["df"] == pytest.approx(2.0, rel=1e-14)
    # Double-precision arithmetic on both sides: 1e-12 relative leaves room only for rounding.
    assert w["ci_low"] == pytest.approx(-5 - t_975 * math.sqrt(2), rel=1e-12)
    assert w["ci_high"] == pytest.approx(-5 + t_975 * math.sqrt(2), rel=1e-12)
    assert w["p_value"] == pytest.approx(1 - t / math.sqrt(2 + t * t), rel=1e-12)


def test_welch_degrees_of_freedom_and_error():
    w = st.welch([1, 2, 3], [4, 5, 6, 7])
    # s_a^2 = 1, s_b^2 = 5/3: se^2 = 1/3 + 5/12 = 3/4; df = (3/4)^2 / ((1/3)^2/2 + (5/12)^2/3)
    # = 243/49 (exact rationals; 1e-14 is a few rounding errors).
    assert w["difference"] == -3.5
    assert w["se"] == pytest.approx(math.sqrt(0.75), rel=1e-15)
    assert w["df"] == pytest.approx(243 / 49, rel=1e-14)
    assert w["ci_low"] < -3.5 < w["ci_high"] < 0 and 0 < w["p_value"] < 0.05
    same = st.welch([1, 2, 3], [3, 1, 2])
    assert same["difference"] == 0.0 and same["p_value"] == pytest.approx(1.0, rel=1e-15)


def test_ratio_of_geometric_means_against_the_formulas():
    a = [0.8, 1.3, 2.9, 1.1, 4.2, 2.2]
    b = [0.5, 0.45, 0.7, 0.62]
    r = st.ratio_of_geometric_means(a, b)
    la, lb = np.log(a), np.log(b)
    diff = la.mean() - lb.mean()
    va, vb = la.var(ddof=1) / len(la), lb.var(ddof=1) / len(lb)
    se = math.sqrt(va + vb)
    df = (va + vb) ** 2 / (va**2 / (len(la) - 1) + vb**2 / (len(lb) - 1))  # Welch-Satterthwaite
    assert 3 < df < 9 and df != round(df)  # a genuinely fractional df, not a pooled one
    # Everything here is a few floating-point operations from the formulas: 1e-12 relative.
    assert r["ratio"] == pytest.approx(math.exp(diff), rel=1e-12)
    assert r["ratio"] == pytest.approx(
        math.prod(a) ** (1 / len(a)) / math.prod(b) ** (1 / len(b)), rel=1e-12
    )
    assert r["df"] == pytest.approx(df, rel=1e-12)
    # The interval is symmetric in log space: exp(diff ± t_{0.975, df} se), with the quantile
    # and tail of Student's t at this fractional df from scipy.stats.t.
    half = scipy_stats.t.ppf(0.975, df) * se
    assert r["ci_low"] == pytest.approx(math.exp(diff - half), rel=1e-12)
    assert r["ci_high"] == pytest.approx(math.exp(diff + half), rel=1e-12)
    assert r["p_value"] == pytest.approx(2 * scipy_stats.t.sf(abs(diff) / se, df), rel=1e-12)
    assert (r["n_a"], r["n_b"]) == (6, 4)
    # 90 % is narrower, around the same ratio.
    r90 = st.ratio_of_geometric_means(a, b, confidence=0.90)
    assert r["ci_low"] < r90["ci_low"] < r90["ratio"] < r90["ci_high"] < r["ci_high"]


def test_ratio_of_geometric_means_equal_spreads():
    # log10 values (0, 1, 2) against (-1, 0, 1): gmeans 10 and 1, equal spreads, so the Welch df
    # is 2 (n - 1) = 4 and the log interval is ln 10 · (1 ± t_{0.975,4} sqrt(2/3)).
    r = st.ratio_of_geometric_means([1, 10, 100, float("nan")], [0.1, 1, 10])
    assert r["ratio"] == pytest.approx(10.0, rel=1e-13)
    assert r["df"] == pytest.approx(4.0, rel=1e-12)
    half = 2.776445 * math.sqrt(2 / 3)  # 6-decimal table value: rel 1e-5 on the bounds
    assert r["ci_low"] == pytest.approx(10 ** (1 - half), rel=1e-5)
    assert r["ci_high"] == pytest.approx(10 ** (1 + half), rel=1e-5)
    assert (r["n_a"], r["n_b"]) == (3, 3)  # the NaN was left out


@pytest.mark.filterwarnings("error")
def test_constant_samples_are_exact_and_silent():
    same = st.ratio_of_geometric_means([0.1] * 3, [0.1] * 4)
    assert same == {
        "ratio": 1.0,
        "ci_low": 1.0,
        "ci_high": 1.0,
        "df": math.inf,
        "p_value": 1.0,
        "n_a": 3,
        "n_b": 4,
    }
    apart = st.ratio_of_geometric_means([0.2] * 3, [0.1] * 3)
    assert apart["ratio"] == pytest.approx(2.0, rel=1e-15) and apart["p_value"] == 0.0
    assert apart["ci_low"] == apart["ratio"] == apart["ci_high"] and apart["df"] == math.inf
    w = st.welch([2.0, 2.0], [1.0, 1.0])
    assert (w["difference"], w["se"], w["df"], w["p_value"]) == (1.0, 0.0, math.inf, 0.0)
    # One constant sample: an ordinary Welch test, df = n_other - 1 (s_a = 0 in the formula).
    one = st.welch([1.0] * 3, [1.0, 2.0, 3.0, 4.0])
    assert one["df"] == pytest.approx(3.0, rel=1e-12) and one["se"] == pytest.approx(
        math.sqrt(5 / 3 / 4), rel=1e-15
    )


def test_geometric_mean():
    assert st.geometric_mean([2, 8]) == pytest.approx(4.0, rel=1e-15)
    assert st.geometric_mean([1, 10, 100]) == pytest.approx(10.0, rel=1e-15)
    assert st.geometric_mean([2.0, float("nan"), 8.0, float("inf")]) == pytest.approx(4.0)
    assert math.isnan(st.geometric_mean([float("nan")]))


@pytest.mark.parametrize(
    "call",
    [
        lambda: st.describe([1, 2], confidence=1.0),
        lambda: st.describe([1, 2], confidence=0.0),
        lambda: st.describe([1, 2], confidence=float("nan")),
        lambda: st.welch([1.0, 2.0], [1.0, 3.0], confidence=1.5),
        lambda: st.welch([1.0], [1.0, 2.0]),
        lambda: st.welch([1.0, float("nan")], [1.0, 2.0]),
        lambda: st.ratio_of_geometric_means([1.0, -1.0], [1.0, 2.0]),
        lambda: st.ratio_of_geometric_means([1.0, 2.0, 0.0], [1.0, 2.0]),
        lambda: st.ratio_of_geometric_means([1.0], [1.0, 2.0]),
        lambda: st.geometric_mean([1.0, 2.0, 0.0]),
    ],
)
def test_bad_arguments_raise(call):
    with pytest.raises(ValueError):
        call()


def test_geometric_interval_is_the_t_interval_of_the_logs():
    logs = np.array([0.0, 0.2, -0.1, 0.3])
    half = 3.182446 * logs.std(ddof=1) / 2  # t(0.975, 3) x s / sqrt(4), from a t table
    expected = (math.exp(0.1), math.exp(0.1 - half), math.exp(0.1 + half))
    assert st.geometric_interval(np.exp(logs)) == pytest.approx(expected, rel=1e-6)
    one = st.geometric_interval([2.0])
    assert one[0] == 2.0 and math.isnan(one[1]) and math.isnan(one[2])
    assert all(math.isnan(x) for x in st.geometric_interval([]))
    with pytest.raises(ValueError, match="positive"):
        st.geometric_interval([1.0, 0.0])


@pytest.mark.parametrize("k, n", [(0, 20), (1, 20), (13, 20), (20, 20), (3, 7), (1, 1)])
def test_wilson_interval_is_scipys(k, n):
    """Against scipy's own Wilson interval (``binomtest(...).proportion_ci``), and the
    tabulated 20 of 20 at 95 %: [0.8389, 1]."""
    from scipy.stats import binomtest

    from ffsat_drake.analysis.statistics import wilson_interval

    reference = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    low, high = wilson_interval(k, n)
    assert low == pytest.approx(reference.low, abs=1e-12)
    assert high == pytest.approx(reference.high, abs=1e-12)
    if (k, n) == (20, 20):
        assert low == pytest.approx(0.8389, abs=1e-4) and high == 1.0


def test_wilson_interval_refuses_impossible_counts():
    from ffsat_drake.analysis.statistics import wilson_interval

    for k, n in ((3, 2), (-1, 5), (0, 0), (1.5, 3)):
        with pytest.raises(ValueError, match="need 0 <= k <= n"):
            wilson_interval(k, n)
