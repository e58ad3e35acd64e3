"""``studies/disturbances/delay_vs_prediction.py``: the delay study against the loop's own
prediction, on a campaign file built here with a known answer (errors exactly √(D² + e₀²)
times a chosen factor, the runs past the margin failed), and on the shipped study itself."""

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scripts import load_script

from ffsat_drake.campaigns.store import CAMPAIGN_FILE, CampaignWriter, read_campaign, run_columns

STUDY = Path(__file__).parents[1] / "studies/disturbances"
script = load_script("studies/disturbances/delay_vs_prediction.py")

R, W, H = 0.5, 0.03 * math.pi, 1e-3  # scenario 61's circle and period (models/, scenarios.yaml)
SEEDS = 5
SPREAD = [0.9, 1.05, 1.0, 1.1, 0.95]  # geometric mean 0.9975, its 95 % interval 0.90-1.10


def _chord(tau: float) -> float:
    """|y_d(t + τ) - y_d(t)| of the circle c + r (cos ωt, sin ωt, 0), at t = 1.3 s (any t)."""
    y_d = lambda t: R * np.array([math.cos(W * t), math.sin(W * t), 0.0])  # noqa: E731
    return float(np.linalg.norm(y_d(1.3 + tau) - y_d(1.3)))


def test_the_model_is_scenario_61s():
    model = script.loop()
    assert (model["period"], model["radius"], model["omega"]) == (H, R, pytest.approx(W, 1e-15))
    assert 30 * H < model["margin"] < 31 * H  # loop_analysis.delay_margin, tested on its own
    for tau in (0.0, 1e-3, 0.01, 0.03, 2.0):
        assert script.chord(tau, radius=R, omega=W) == pytest.approx(_chord(tau), rel=1e-12)


@pytest.fixture
def folder(tmp_path):
    """Seeds with e₀ = 1, 2, ... x 1e-4 m; at 10 ms every error is exactly 1.1 √(D² + e₀²),
    at 30 ms √(D² + e₀²) times factors around 1 (:data:`SPREAD`), and 31 ms fails (at
    t = 40 + seed s)."""
    columns = run_columns([script.DELAY])
    writer = CampaignWriter(tmp_path / CAMPAIGN_FILE, columns)
    for k, factors in ((0, [1.0] * SEEDS), (10, [1.1] * SEEDS), (30, SPREAD), (31, None)):
        for s in range(SEEDS):
            e0 = (s + 1) * 1e-4
            row = dict.fromkeys(columns, "")
            row.update(run_key=f"{k}-{s}", scenario=61, seed_index=s, seed=s, law="io_decoupling",
                       scale=1.0, kp="-", kd="-", delta_q=0.01, delta_v=1e-3, delta_u=1e-3,
                       duration=100.0, wall_time=1.0, cpu_time=1.0, worker="w")  # fmt: skip
            row[script.DELAY] = k
            if factors is None:
                row.update(status="failed", rms_e_steady=math.nan,
                           error=f"X at t = {40 + s} s: dynamic singularity")  # fmt: skip
            else:
                e = factors[s] * math.hypot(_chord(k * H), e0)
                row.update(status="ok", rms_e_steady=e)
            writer.write(row)
    writer.close()
    return tmp_path


def test_comparison_with_a_known_answer(folder):
    model = script.loop()
    rows = script.comparison(folder, model)
    assert [r["k"] for r in rows] == [0, 10, 30, 31]
    assert [r["stable"] for r in rows] == [True, True, True, False]
    assert [(r["ok"], r["runs"]) for r in rows] == [(5, 5), (5, 5), (5, 5), (0, 5)]
    assert rows[0]["ratios"] == []  # its own prediction
    assert rows[1]["ratios"] == pytest.approx([1.1] * SEEDS, rel=1e-12)
    assert rows[2]["ratios"] == pytest.approx(SPREAD, rel=1e-12)
    assert rows[3]["stops"] == [40.0, 41.0, 42.0, 43.0, 44.0]
    text = script.markdown(rows, model)
    assert "| 10 | 5/5 |" in text and "| 31 | 0/5 | - |" in text and "| 42 (40-44) |" in text
    assert "the loop stops tracking between 30 and 31 ms" in text
    assert (
        "geometric means 0.997 to 1.1 over the stable delays, the 95 % interval containing 1 at "
        "1 of 2; single runs 0.9 to 1.1" in text
    )
    # From 0 to 10 ms: the geometric mean of e over that of e0 (1..5 x 1e-4 m).
    g = lambda xs: math.exp(np.mean(np.log(xs)))  # noqa: E731
    e0 = [(s + 1) * 1e-4 for s in range(SEEDS)]
    grown = g([1.1 * math.hypot(_chord(0.01), x) for x in e0]) / g(e0)
    assert f"({grown:.3g}×)" in text


def test_one_delay_gives_n_t_over_its_seeds(folder):
    """With a single delay the statement is n̄_t's mean over the seeds: here the errors are
    exactly 1.1 √(D² + e₀²) at 10 ms, so n̄_t = ((1.21 - 1) (D² + e₀²))/(2 D) per seed."""
    model = script.loop()
    rows = [r for r in script.comparison(folder, model) if r["k"] in (0, 10)]
    text = "\n".join(script.statements(rows, model))
    assert "every delay studied is inside it, and every run tracked" in text
    d = _chord(0.010)
    expected = [0.21 * (d * d + ((s + 1) * 1e-4) ** 2) / (2 * d) for s in range(SEEDS)]
    assert rows[1]["offsets"] == pytest.approx(dict(enumerate(expected)), rel=1e-9)
    assert f"n̄_t at 10 ms over 5 seeds: {np.mean(expected):.2g} ± " in text


def test_a_run_that_disagrees_with_the_margin_is_said(folder):
    rows = script.comparison(folder, script.loop())
    rows[-1]["stable"] = True  # as if the margin were beyond 31 ms
    assert "do not all agree with it" in script.markdown(rows, script.loop())


def test_command_line(folder, capsys, tmp_path):
    figure = tmp_path / "figure.png"
    assert script.main([str(folder), "--figure", str(figure)]) == 0
    assert "| 30 | 5/5 |" in capsys.readouterr().out
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(SystemExit) as exit_info:
        script.main([str(tmp_path / "nowhere")])
    assert exit_info.value.code == 2
    assert "no campaign.csv there" in capsys.readouterr().err


SHIPPED = STUDY / "delay"  # the measured study (README, "Measured: the delay")


def _noise_amplification(k: int, kp: float = 10.0, kd: float = 50.0, h: float = H) -> float:
    """The RMS of one output's error under white measurement noise (on y and on ẏ alike) with
    the measurement k periods late, over that with none: the sampled loop ÿ = v held, v_n =
    -K_p m_y,(n-k) - K_d m_v,(n-k), its stationary covariance (the test's own numpy model)."""
    import scipy.linalg

    def variance(k):
        n = 2 + 2 * k  # y, ẏ, then the k measured y and the k measured ẏ in the delay line
        A, B = np.zeros((n, n)), np.zeros((n, 2))
        read_y, read_v = (0, 1) if k == 0 else (1 + k, 1 + 2 * k)
        hold = np.array([h * h / 2, h])
        A[:2, :2] = [[1.0, h], [0.0, 1.0]]
        A[:2, read_y] -= kp * hold
        A[:2, read_v] -= kd * hold
        if k == 0:
            B[:2] = -np.outer(hold, [kp, kd])
        else:
            A[2, 0] = A[2 + k, 1] = 1.0  # this period's measurement enters the line
            B[2, 0] = B[2 + k, 1] = 1.0
            for j in range(1, k):
                A[2 + j, 1 + j] = A[2 + k + j, 1 + k + j] = 1.0
        return scipy.linalg.solve_discrete_lyapunov(A, B @ B.T)[0, 0]

    return math.sqrt(variance(k) / variance(0))


def test_the_noise_is_as_without_delay_up_to_20_ms():
    """STEADY_NOISE's claim, on the linear model: the delay changes the noise's error by less
    than 1 % up to 20 ms (0.5 %), and amplifies it nearer the margin (9 % at 30 ms)."""
    assert script.STEADY_NOISE == 0.020
    assert all(1.0 <= _noise_amplification(k) < 1.01 for k in (1, 4, 10, 20))
    assert _noise_amplification(30) > 1.05


@pytest.mark.slow
def test_without_noise_the_delay_costs_its_chord():
    """A noiseless pair of runs, 30 s, without delay and 30 ms late: their errors differ by the
    chord vector y_d(t + τ) - y_d(t), within 0.5 % of D from t = 25 s (the start-up transient,
    shifted by τ, decays as e^(-K_p t/K_d): 2 % at 15 s, 0.3 % at 25 s; in the study's steady
    window of 100 s, 0.06 %)."""
    from ffsat_drake.config import load_scenarios, validate
    from ffsat_drake.simulation import simulate

    base = load_scenarios(STUDY / "scenarios.yaml")[61]
    quiet = dataclasses.replace(base, duration=30.0, noise=dataclasses.replace(
        base.noise, delta_q=0.0, delta_v=0.0, delta_u=0.0))  # fmt: skip
    plain, late = (simulate(validate(dataclasses.replace(quiet, measurement_delay=k)))
                   for k in (0, 30))  # fmt: skip
    t, tau = plain["t"], 30 * H
    chord = R * np.c_[np.cos(W * (t + tau)) - np.cos(W * t), np.sin(W * (t + tau)) - np.sin(W * t),
                      0 * t]  # fmt: skip
    m = t >= 25.0
    miss = np.linalg.norm(late["e"][m] - plain["e"][m] - chord[m], axis=1)
    assert miss.max() < 0.005 * _chord(tau)


def test_the_shipped_study_meets_the_prediction():
    """The measured delay study (scenario 61, 20 seeds of 100 s). Inside the margin every run
    tracked. Each run's e² - e₀² - D² = 2 D n̄_t + (what the delay changes in the noise): n̄_t,
    the run's mean error along the motion, is the same at every delay up to 20 ms within
    1e-6 m, 2 % of the seeds' own spread of n̄_t, so the delay adds its chord to the same
    noise. Past the margin every run stopped (the shipped-campaign test in test_sweep)."""
    rows = script.comparison(SHIPPED, script.loop())
    delayed = [r for r in rows if r["stable"] and r["k"] > 0]
    assert [r["k"] for r in delayed] == [1, 2, 4, 6, 8, 10, 15, 20, 25, 28, 30]
    assert all(r["ok"] == r["runs"] == len(r["offsets"]) == 20 for r in delayed)
    early = [r for r in delayed if r["delay"] <= script.STEADY_NOISE + 1e-12]
    seeds = list(early[0]["offsets"])
    spread = np.std([np.mean([r["offsets"][s] for r in early]) for s in seeds], ddof=1)
    assert spread > 2e-5  # the seeds do differ (the check below is not of nothing)
    for s in seeds:
        assert np.ptp([r["offsets"][s] for r in early]) < min(1e-6, 0.02 * spread), s


def test_the_shipped_comparison_is_this_scripts_output(capsys):
    assert script.main([str(SHIPPED)]) == 0
    assert (SHIPPED / "vs_prediction.md").read_text() == capsys.readouterr().out


def test_the_more_seeds_study_extends_the_delay_study(capsys):
    """studies/disturbances/delay_seeds: 60 seeds at 0 and 20 ms, the first 20 the delay
    study's own runs (same keys, same numbers), and its vs_prediction.md the script's output."""
    more = STUDY / "delay_seeds"
    rows = {r["run_key"]: r for r in read_campaign(more / CAMPAIGN_FILE, columns=None)}
    shipped = [r for r in read_campaign(SHIPPED / CAMPAIGN_FILE, columns=None)
               if r[script.DELAY] in (0, 20, "0", "20")]  # fmt: skip
    assert len(shipped) == 40 and len(rows) == 120
    assert all(rows[r["run_key"]]["rms_e_steady"] == r["rms_e_steady"] for r in shipped)
    assert script.main([str(more)]) == 0
    assert (more / "vs_prediction.md").read_text() == capsys.readouterr().out
