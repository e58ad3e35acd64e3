"""``studies/disturbances/delay_vs_prediction.py``: the delay study against the loop's own
prediction, on a campaign file built here with a known answer (errors exactly √(D² + e₀²)
times a chosen factor, the runs past the margin failed), and on the shipped study itself."""

import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest

from ffsat_drake.campaigns.store import CAMPAIGN_FILE, CampaignWriter, run_columns

STUDY = Path(__file__).parents[1] / "studies/disturbances"
spec = importlib.util.spec_from_file_location(
    "delay_vs_prediction", STUDY / "delay_vs_prediction.py"
)
script = importlib.util.module_from_spec(spec)
spec.loader.exec_module(script)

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
    assert 30 * H < model["margin"] < 31 * H  # control.delay_margin, tested on its own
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
