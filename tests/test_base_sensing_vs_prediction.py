"""``studies/disturbances/base_sensing_vs_prediction.py``: the base-sensing studies against the
sampled loop's linear model, on campaign files built here with a known answer (errors exactly
the prediction times chosen factors), its noise gains against their continuous-time limits."""

import math
from pathlib import Path

import numpy as np
import pytest
from scripts import load_script

from ffsat_drake.campaigns.store import CAMPAIGN_FILE, CampaignWriter, run_columns

STUDY = Path(__file__).parents[1] / "studies/disturbances"
script = load_script("studies/disturbances/base_sensing_vs_prediction.py")

SEEDS = 4
SPREAD = [0.9, 1.1, 1.0, 1.0]  # geometric mean 0.9975, its 95 % interval 0.87-1.15


@pytest.mark.parametrize("kp, kd, h", [(10.0, 50.0, 1e-3), (4.0, 8.0, 1e-3), (10.0, 50.0, 1e-4)])
def test_the_noise_gains_are_the_continuous_loops_at_short_periods(kp, kd, h):
    """The continuous loop ë = -K_p (e + n_y) - K_d (ė + n_v): e = -(K_p n_y + K_d n_v)/(s² +
    K_d s + K_p). White noise of variance σ² held over periods h has the density σ² h, and
    ∫|b/(s² + a₁ s + a₀)|² dω/2π = b²/(2 a₁ a₀) (the table integral), so g_y = √(K_p h/2K_d)
    and g_v = √(K_d h/2K_p), up to the sampling's O(K_d h)² (< 1e-3 here)."""
    g_y, g_v = script.noise_gains(kp=kp, kd=kd, period=h)
    assert g_y == pytest.approx(math.sqrt(kp * h / (2 * kd)), rel=1e-3)
    assert g_v == pytest.approx(math.sqrt(kd * h / (2 * kp)), rel=1e-3)


def test_the_model_is_scenario_63s():
    model = script.loop()
    assert model["gains"] == script.noise_gains(kp=10.0, kd=50.0, period=1e-3)
    t = np.linspace(60.0, 100.0, 100_001)  # the steady window of 100 s; circle (2.3, 0.1, 0)
    w = 0.03 * math.pi
    x, y = 2.3 + 0.5 * np.cos(w * t), 0.1 + 0.5 * np.sin(w * t)
    assert model["lever"] == pytest.approx(math.sqrt(np.mean(x**2 + y**2)), rel=1e-6)
    part = script.predicted_noise(1e-4, "attitude", model)
    assert part == pytest.approx(math.sqrt(2) * 0.01 * 1e-4 * model["lever"], rel=1e-4)
    assert script.predicted_noise(1e-4, "rate", model) == pytest.approx(5 * part, rel=1e-4)


def _campaign(folder: Path, path: str, levels, factors) -> Path:
    """A study's campaign.csv: at level 0 the seeds' errors e₀ = 1..4 x 1e-5 m, at each other
    level √(e₀² + part²) times ``factors[level]`` (one per seed)."""
    folder.mkdir()
    model, study = script.loop(), "attitude" if path.endswith("attitude") else "rate"
    columns = run_columns([path])
    writer = CampaignWriter(folder / CAMPAIGN_FILE, columns)
    for level in levels:
        for s in range(SEEDS):
            row = dict.fromkeys(columns, "")
            row.update(run_key=f"{level}-{s}", scenario=63, seed_index=s, seed=s, scale=1.0,
                       law="io_decoupling", kp="-", kd="-", delta_q=0.0, delta_v=0.0,
                       delta_u=1e-3, duration=100.0, wall_time=1.0, cpu_time=1.0, worker="w",
                       status="ok")  # fmt: skip
            e0 = (s + 1) * 1e-5
            part = script.predicted_noise(level, study, model)
            row[path] = level
            row["rms_e_steady"] = factors.get(level, [1.0] * SEEDS)[s] * math.hypot(e0, part)
            writer.write(row)
    writer.close()
    return folder


@pytest.fixture
def folders(tmp_path):
    attitude = _campaign(tmp_path / "attitude", "base_sensor.attitude", [0.0, 1e-4, 5e-4],
                         {5e-4: [1.2] * SEEDS})  # fmt: skip
    rate = _campaign(tmp_path / "rate", "base_sensor.rate", [0.0, 1e-4, 1e-3], {1e-3: SPREAD})
    return attitude, rate


def test_comparison_with_a_known_answer(folders):
    model = script.loop()
    assert [script.study_of(f) for f in folders] == ["attitude", "rate"]
    attitude = script.comparison(folders[0], "attitude", model)
    rate = script.comparison(folders[1], "rate", model)
    assert [r["level"] for r in attitude] == [0.0, 1e-4, 5e-4]
    assert attitude[0]["ratios"] == []  # its own prediction
    assert attitude[1]["ratios"] == pytest.approx([1.0] * SEEDS, rel=1e-12)
    assert attitude[2]["ratios"] == pytest.approx([1.2] * SEEDS, rel=1e-12)
    assert rate[2]["ratios"] == pytest.approx(SPREAD, rel=1e-12)
    # ⟨e²⟩ - ⟨e₀²⟩ at 1e-4: exactly the predicted part², the e₀² cancelling
    part = script.predicted_noise(1e-4, "attitude", model)
    assert script.measured_part(attitude, attitude[1]) == pytest.approx(part, rel=1e-9)
    text = script.markdown("attitude", attitude, model)
    assert "g_y = 0.01, g_v = 0.05 s; RMS lever arm r = 2.44 m." in text
    assert "| 0.0005 | 4/4 |" in text and "- every run tracked" in text
    assert "geometric means 1 to 1.2, the 95 % interval containing 1 at 1 of 2 levels" in text
    text = script.markdown("rate", rate, model)
    assert "geometric means 0.997 to 1, the 95 % interval containing 1 at 2 of 2 levels" in text
    assert "the sensor part grows as σ: ×" in text and "(×10)" in text


def test_a_folder_must_vary_one_of_the_two(tmp_path, capsys):
    folder = tmp_path / "other"
    _campaign(folder, "base_sensor.rate", [0.0], {})
    (folder / CAMPAIGN_FILE).write_text("run_key,seed\n")
    with pytest.raises(SystemExit) as exit_info:
        script.main([str(folder)])
    assert exit_info.value.code == 2
    assert "varies neither of" in capsys.readouterr().err


def test_command_line(folders, capsys, tmp_path):
    figure = tmp_path / "figure.png"
    assert script.main([str(folders[0]), "--figure", str(figure)]) == 0
    assert "`base_sensor.attitude` (scenario 63)" in capsys.readouterr().out
    assert figure.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    with pytest.raises(SystemExit) as exit_info:
        script.main([str(tmp_path / "nowhere")])
    assert exit_info.value.code == 2
    assert "no campaign.csv there" in capsys.readouterr().err


@pytest.mark.parametrize("study, size", [("base_attitude", 5 * 20), ("base_rate", 4 * 20)])
def test_the_shipped_studies_meet_the_prediction(study, size):
    """The measured studies (scenario 63, 20 seeds of 100 s, every run ok: test_sweep): where
    the sensor's part is at least e₀, it grows in proportion to σ (the loop is linear in the
    noise; within 10 %, the sampling error of two RMS over 20 runs each) and measured ÷
    predicted has a 95 % interval containing 1, family-wise over these levels (Bonferroni)."""
    folder = STUDY / study
    name = script.study_of(folder)
    model = script.loop()
    rows = script.comparison(folder, name, model)
    assert sum(r["runs"] for r in rows) == size
    exact = script.geometric_interval(rows[0]["errors"])[0]
    strong = [r for r in rows if r["noise"] >= exact]
    assert len(strong) >= 2
    first = strong[0]
    for r in strong[1:]:
        grown = script.measured_part(rows, r) / script.measured_part(rows, first)
        assert grown == pytest.approx(r["level"] / first["level"], rel=0.10)
    for r in strong:
        _, low, high = script.geometric_interval(r["ratios"], confidence=1 - 0.05 / len(strong))
        assert low <= 1.0 <= high, r["level"]
    assert (folder / "vs_prediction.md").read_text() == script.markdown(name, rows, model)
