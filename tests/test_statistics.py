"""ffsat_drake.statistics: Student's t against tabulated values and closed forms, and the sample
statistics of the campaigns against hand-computed samples."""

import math

import numpy as np
import pytest

from ffsat_drake import statistics as st

# t_{p, df} from standard tables (6-7 significant digits).
T_TABLE = [
    (0.975, 1, 12.706205),
    (0.975, 2, 4.302653),
    (0.975, 4, 2.776445),
    (0.975, 9, 2.262157),
    (0.975, 19, 2.093024),
    (0.975, 99, 1.984217),
    (0.95, 10, 1.812461),
    (0.995, 30, 2.749996),
    (0.975, math.inf, 1.959964),
]


@pytest.mark.parametrize("p, df, expected", T_TABLE)
def test_t_quantiles_match_the_tables(p, df, expected):
    assert st.t_ppf(p, df) == pytest.approx(expected, abs=6e-7)
    assert st.t_ppf(1 - p, df) == pytest.approx(-expected, abs=6e-7)  # symmetry


def test_t_distribution_closed_forms():
    assert st.t_ppf(0.5, 7) == 0.0
    for t in (-3.0, -0.2, 0.0, 0.7, 5.0):
        # df = 1 is the Cauchy distribution; df = 2 has cdf 1/2 + t / (2 sqrt(2 + t^2)).
        assert st.t_cdf(t, 1) == pytest.approx(0.5 + math.atan(t) / math.pi, rel=1e-13)
        assert st.t_cdf(t, 2) == pytest.approx(0.5 + t / (2 * math.sqrt(2 + t * t)), rel=1e-13)
    assert st.t_cdf(1.0, 1) == pytest.approx(0.75, rel=1e-14)
    # df = 3 and 5, non-closed-form paths, against tabulated cdf values.
    assert st.t_cdf(2.0, 5) == pytest.approx(0.9490302606, abs=1e-10)
    assert st.t_sf(-1.5, 3.5) == pytest.approx(1 - 0.1089090935, abs=1e-10)
    # Far tail: no cancellation (1 - p would lose every digit).
    assert st.t_ppf(1e-12, 9) == pytest.approx(-st.t_ppf(1 - 1e-12, 9), rel=1e-3)
    assert st.t_sf(st.t_ppf(1 - 1e-12, 9), 9) == pytest.approx(1e-12, rel=1e-6)


@pytest.mark.parametrize("df", [0.7, 1, 2, 3, 4.959, 10, 57.3, 1000])
def test_t_ppf_inverts_the_cdf(df):
    for p in (0.001, 0.025, 0.3, 0.5001, 0.9, 0.975, 0.999):
        t = st.t_ppf(p, df)
        assert st.t_cdf(t, df) == pytest.approx(p, rel=1e-11)
    quantiles = [st.t_ppf(p, df) for p in (0.6, 0.9, 0.99)]
    assert quantiles == sorted(quantiles)
    if df > 1:
        assert st.t_ppf(0.975, df) > st.t_ppf(0.975, df + 1)  # heavier tails at lower df


def test_incomplete_beta_identities():
    for x in (0.01, 0.3, 0.5, 0.77, 0.999):
        assert st.betainc(1, 1, x) == pytest.approx(x, rel=1e-14)
        assert st.betainc(2.5, 1, x) == pytest.approx(x**2.5, rel=1e-12)
        assert st.betainc(1, 3.0, x) == pytest.approx(1 - (1 - x) ** 3, rel=1e-12)
        assert st.betainc(2.2, 7.5, x) == pytest.approx(1 - st.betainc(7.5, 2.2, 1 - x), abs=1e-14)


def test_scipy_agreement_when_available():
    stats = pytest.importorskip("scipy.stats")
    for df in (1.5, 3, 6.2, 12, 40, 250):
        for p in (0.01, 0.2, 0.8, 0.975, 0.9999):
            assert st.t_ppf(p, df) == pytest.approx(stats.t.ppf(p, df), rel=1e-10)


@pytest.mark.parametrize(
    "call",
    [
        lambda: st.t_ppf(0.0, 3),
        lambda: st.t_ppf(1.0, 3),
        lambda: st.t_ppf(0.5, 0),
        lambda: st.t_ppf(0.5, float("nan")),
        lambda: st.describe([1, 2], confidence=1.0),
        lambda: st.welch([1.0], [1.0, 2.0]),
        lambda: st.ratio_of_geometric_means([1.0, -1.0], [1.0, 2.0]),
    ],
)
def test_bad_arguments_raise(call):
    with pytest.raises(ValueError):
        call()


def test_describe_a_known_sample():
    d = st.describe([1, 2, 3, 4, 5])
    # mean 3, s^2 = 10 / 4, sem = sqrt(2.5 / 5); t_{0.975, 4} = 2.776445.
    assert d["count"] == 5 and d["mean"] == 3.0
    assert d["std"] == pytest.approx(math.sqrt(2.5), rel=1e-15)
    assert d["sem"] == pytest.approx(math.sqrt(0.5), rel=1e-15)
    assert d["ci_low"] == pytest.approx(3 - 2.776445 * math.sqrt(0.5), abs=1e-6)
    assert d["ci_high"] == pytest.approx(3 + 2.776445 * math.sqrt(0.5), abs=1e-6)
    # 90 % interval: t_{0.95, 4} = 2.131847.
    d90 = st.describe([1, 2, 3, 4, 5], confidence=0.90)
    assert d90["ci_high"] == pytest.approx(3 + 2.131847 * math.sqrt(0.5), abs=1e-6)


def test_describe_skips_failed_runs_and_small_samples():
    d = st.describe([2.0, float("nan"), 4.0, float("inf")])
    assert d["count"] == 2 and d["mean"] == 3.0 and d["std"] == pytest.approx(math.sqrt(2))
    assert d["ci_high"] - d["mean"] == pytest.approx(12.706205 * 1.0, abs=1e-5)  # sem = 1
    one = st.describe([7.0])
    assert one["count"] == 1 and one["mean"] == 7.0 and math.isnan(one["std"])
    assert math.isnan(one["ci_low"]) and math.isnan(one["ci_high"])
    none = st.describe([])
    assert none["count"] == 0 and math.isnan(none["mean"])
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


def test_welch_known_values():
    w = st.welch([1, 2, 3], [4, 5, 6, 7])
    # s_a^2 = 1, s_b^2 = 5/3: se^2 = 1/3 + 5/12 = 3/4; df = (3/4)^2 / ((1/3)^2/2 + (5/12)^2/3)
    # = 243/49.
    assert w["difference"] == -3.5
    assert w["se"] == pytest.approx(math.sqrt(0.75), rel=1e-15)
    assert w["df"] == pytest.approx(243 / 49, rel=1e-14)
    assert w["ci_low"] == pytest.approx(-5.731711481, abs=1e-8)
    assert w["ci_high"] == pytest.approx(-1.268288519, abs=1e-8)
    assert w["p_value"] == pytest.approx(0.0100769433, abs=1e-9)
    same = st.welch([1, 2, 3], [1, 2, 3])
    assert same["difference"] == 0.0 and same["p_value"] == pytest.approx(1.0)


def test_ratio_of_geometric_means_known_values():
    # log10 values (0, 1, 2) against (-1, 0, 1): gmeans 10 and 1, equal spreads, so the Welch df
    # is 2 (n - 1) = 4 and the log interval is ln 10 · (1 ± t_{0.975,4} sqrt(2/3)).
    r = st.ratio_of_geometric_means([1, 10, 100], [0.1, 1, 10])
    assert r["ratio"] == pytest.approx(10.0, rel=1e-13)
    assert r["df"] == pytest.approx(4.0, rel=1e-12)
    half = 2.776445 * math.sqrt(2 / 3)
    assert r["ci_low"] == pytest.approx(10 ** (1 - half), rel=1e-5)
    assert r["ci_high"] == pytest.approx(10 ** (1 + half), rel=1e-5)
    assert (r["n_a"], r["n_b"]) == (3, 3)
    assert st.geometric_mean([2, 8]) == pytest.approx(4.0)
