"""``studies/free_flying``: the base held by reaction wheels under Table 1's noise. Its scripts on
campaign files built here with a known answer (``held_vs_free.py``), the closed form of its
prediction against a Monte Carlo of the same loop in numpy and its gain against Drake's forward
dynamics (``predict_base_noise.py``), and the shipped campaign against that prediction."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy.linalg import expm, solve_discrete_lyapunov
from scripts import load_script

from ffsat_drake.builders import make_robot_plant
from ffsat_drake.campaigns.plan import load_campaign
from ffsat_drake.campaigns.store import CAMPAIGN_FILE, CampaignWriter, run_columns
from ffsat_drake.config import load_scenarios
from ffsat_drake.plant import base_velocity_indices

held_vs_free = load_script("studies/free_flying/held_vs_free.py")
predict = load_script("studies/free_flying/predict_base_noise.py")
STUDY = Path(__file__).parents[1] / "studies" / "free_flying"
LAWS = Path(__file__).parents[1] / "studies" / "laws"


SEEDS = 20
SPREAD = 0.2  # σ of log(metric) across seeds


def _write(folder: Path, rows: list[dict], *, wheels: bool) -> None:
    folder.mkdir()
    columns = run_columns(wheels=wheels)
    writer = CampaignWriter(folder / CAMPAIGN_FILE, columns)
    for i, values in enumerate(rows):
        row = dict.fromkeys(columns, "")
        row.update(run_key=f"k{i}", seed_index=0, seed=i, scale=1.0, kp=10.0, kd=50.0,
                   delta_q=0.0, delta_v=0.0, delta_u=0.0, duration=100.0, error="",
                   wall_time=1.0, cpu_time=1.0, worker="w", status="ok")  # fmt: skip
        row.update(values)
        writer.write(row)
    writer.close()


def _lognormal(rng, gmean: float) -> np.ndarray:
    """SEEDS values whose sample geometric mean is exactly ``gmean``."""
    logs = rng.normal(0.0, SPREAD, SEEDS)
    return np.exp(math.log(gmean) + logs - logs.mean())


def test_held_against_free_on_known_rows(tmp_path):
    """Made-up campaigns: the held base's steady error is exactly 1.5x the free one's on
    scenario 4 and 1x on 7 (in geometric mean); the base's steady attitude error is a noiseless
    floor of 3e-7 (scenario 0) plus, in mean square, a noise part exactly 10x larger in 8 than
    in 7; a baseline's rows in the laws' campaign are left out; the wheels' peaks are the
    maxima of the rows; a failed run counts in ok/runs only."""
    rng = np.random.default_rng(30)
    floor, noise = 3e-7, _lognormal(rng, 1e-6)
    free, held = [], []
    for s, ratio in ((0, 1.0), (4, 1.5), (7, 1.0), (8, 1.0)):
        for law, scale in (("io_decoupling", 1.0), ("joint_pd", 9.0)):
            free += [{"scenario": s, "law": law, "max_base_attitude": 138.0 + 0.1 * k,
                      "rms_e_steady": e, "max_e_steady": 3 * e}
                     for k, e in enumerate(_lognormal(rng, scale * 1e-4))]  # fmt: skip
        errors = _lognormal(rng, ratio * 1e-4)
        part = {0: 0.0 * noise, 4: noise, 7: noise, 8: 10.0 * noise}[s]
        attitude = np.sqrt(part**2 + floor**2)
        for k in range(SEEDS):
            held.append({"scenario": s, "law": "io_decoupling", "rms_e_steady": errors[k],
                         "max_e_steady": 3 * errors[k], "max_base_attitude": 2 * attitude[k],
                         "rms_base_attitude_steady": attitude[k], "max_wheel_speed": 4.0 + k,
                         "max_wheel_torque": 11.0 + k / 100, "wheel_limit_time": 0.0})  # fmt: skip
    held.append({"scenario": 4, "law": "io_decoupling", "status": "failed"})
    _write(tmp_path / "laws", free, wheels=False)
    _write(tmp_path / "held", held, wheels=True)
    rows = {r["scenario"]: r for r in held_vs_free.comparison(tmp_path / "held", tmp_path / "laws")}
    assert (rows[4]["ok"], rows[4]["runs"], rows[7]["runs"]) == (20, 21, 20)
    for s, ratio in ((4, 1.5), (7, 1.0)):
        for metric in ("rms_e_steady", "max_e_steady"):
            r = rows[s][metric]
            assert r["ratio"] == pytest.approx(ratio, rel=1e-12)
            assert r["ci_low"] < ratio < r["ci_high"] < 1.5 * ratio
    assert rows[4]["rms_e_steady"]["ci_low"] > 1.0  # resolved with 20 + 20 runs at σ 0.2
    assert rows[7]["free_attitude"]["mean"] == pytest.approx(138.0 + 0.1 * 9.5)
    assert rows[7]["max_wheel_speed"] == 4.0 + SEEDS - 1 and rows[7]["wheel_limit_time"] == 0.0
    assert rows[0]["noise_part"][0] == 0.0
    expected = np.sqrt(np.mean(noise**2))
    assert rows[7]["noise_part"][0] == pytest.approx(expected, rel=1e-9)
    assert rows[7]["noise_part"][1] < expected < rows[7]["noise_part"][2]
    (scaled,) = held_vs_free.scalings(tmp_path / "held")  # 4 ÷ 1 has no scenario 1
    assert (scaled["a"], scaled["b"]) == (8, 7)
    assert scaled["ratio"] == pytest.approx(10.0, rel=1e-9)
    assert scaled["ci_low"] < 10.0 < scaled["ci_high"]
    text = held_vs_free.markdown(list(rows.values()), [scaled])
    assert "| 4 | 20/21 |" in text and "| 8 ÷ 7 |" in text


def test_independent_noises_add_in_mean_square_on_known_rows(tmp_path):
    """Made-up rows: scenario 2's base error has, seed by seed, the noise part
    sqrt(part(1)² + part(7)²) over the noiseless floor of scenario 0, so its measured noise part
    is exactly the one predicted from scenarios 1 and 7; scenario 3's is twice that, so
    measured / predicted is 2; a triple with a scenario missing (5: 4 did not run) is left
    out."""
    rng = np.random.default_rng(32)
    floor = 2e-7
    state, torque = _lognormal(rng, 5e-8), _lognormal(rng, 5e-5)
    parts = {0: np.zeros(SEEDS), 1: state, 7: torque, 8: 10 * torque,
             2: np.hypot(state, torque), 3: 2 * np.hypot(state, 10 * torque)}  # fmt: skip
    rows = [{"scenario": s, "law": "io_decoupling", "rms_e_steady": 1e-4, "max_e_steady": 3e-4,
             "max_base_attitude": 1e-3, "rms_base_attitude_steady": math.hypot(floor, p),
             "max_wheel_speed": 4.0, "max_wheel_torque": 11.0, "wheel_limit_time": 0.0}
            for s, values in parts.items() for p in values]  # fmt: skip
    _write(tmp_path / "held", rows, wheels=True)
    combined = {r["scenario"]: r for r in held_vs_free.combinations(tmp_path / "held")}
    assert sorted(combined) == [2, 3]
    for s, factor in ((2, 1.0), (3, 2.0)):
        measured, predicted = combined[s]["measured"], combined[s]["predicted"]
        assert measured[0] == pytest.approx(factor * predicted[0], rel=1e-9)
        assert predicted[1] < predicted[0] < predicted[2]
    text = held_vs_free.markdown([], [], list(combined.values()))
    assert "| 3 | 1 | 8 |" in text and text.rstrip().endswith("| 2 |")


def test_the_closed_form_variance_matches_a_monte_carlo_of_the_held_noise():
    """e'' + K_d e' + K_p e = w, w a uniform draw in [-δ, δ] held for h = 1 ms (the paper's
    gains): the stationary variance of e is (δ²/3) h / (2 K_p K_d) (the formula of
    predict_base_noise.predicted_rms, for ‖Ḡ_b‖ = 1). The loop is integrated exactly over each
    hold (the matrix exponential of the augmented system), 1000 seeded chains for 100 s after a
    30 s burn-in (6 time constants). The relative tolerance is 4 standard errors of the sample
    variance, sqrt(2 τ / (N T)) for N chains of T seconds whose correlation decays as e^(-t/τ),
    τ = 1 / 0.2 s (the slow pole, 98 % of the variance). The law sampled at the noise's ticks
    has the same variance (its discrete Lyapunov equation)."""
    kp, kd, h, delta = 10.0, 50.0, 1e-3, 1.0
    A = np.array([[0.0, 1.0, 0.0], [-kp, -kd, 1.0], [0.0, 0.0, 0.0]])
    Phi = expm(A * h)  # [e, e', w] over one hold, w constant
    rng = np.random.default_rng(5)
    chains, burn, steps = 1000, 30_000, 100_000
    x = np.zeros((2, chains))
    total, count = 0.0, 0
    for k in range(burn + steps):
        w = rng.uniform(-delta, delta, chains)
        x = Phi[:2, :2] @ x + Phi[:2, 2:3] * w
        if k >= burn and k % 100 == 0:
            total, count = total + float(np.sum(x[0] ** 2)), count + chains
    expected = delta**2 / 3.0 * h / (2.0 * kp * kd)
    tau = 2.0 / (kd - math.sqrt(kd * kd - 4.0 * kp))  # 1 / the slow pole
    standard_error = math.sqrt(2.0 * tau / (chains * steps * h))
    assert total / count == pytest.approx(expected, rel=4.0 * standard_error)
    # the law sampled at the same 1 ms ticks (e'' = u held, u = -K_p e - K_d e' + w): the
    # discrete Lyapunov equation's variance is the same to 1e-4 (K_d h = 0.05)
    Phi = expm(np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]) * h)
    closed = Phi[:2, :2] - Phi[:2, 2:3] @ np.array([[kp, kd]])
    sampled = solve_discrete_lyapunov(closed, Phi[:2, 2:3] @ Phi[:2, 2:3].T * delta**2 / 3.0)
    assert sampled[0, 0] == pytest.approx(expected, rel=1e-3)
    scenario = load_scenarios(robot="paper_wheels")[7]
    predicted = predict.predicted_rms(scenario, 1.0)
    assert math.radians(predicted) ** 2 == pytest.approx(
        scenario.noise.delta_u**2 / 3.0 * scenario.noise.period / (2.0 * kp * kd), rel=1e-12
    )


def test_the_base_gain_is_drakes_forward_dynamics():
    """‖Ḡ_b‖²_F of predict_base_noise is the sum of squares of the base's angular acceleration
    per unit actuator torque, from Drake's forward dynamics at rest (the plant's time
    derivatives with one actuator at 1 N m), at the start and at a turned arm."""
    scenario = load_scenarios(robot="paper_wheels")[7]
    plant = make_robot_plant(scenario)
    context = plant.CreateDefaultContext()
    q0 = plant.GetPositions(context).copy()
    turned = q0.copy()
    turned[7:10] += [0.8, -0.9, 0.1]  # the arm's joints (after the base's 7)
    rows = base_velocity_indices(plant)[:3]
    nq, nu = plant.num_positions(), plant.num_actuators()
    for q in (q0, turned):
        plant.SetPositions(context, q)
        total = 0.0
        for j in range(nu):
            plant.get_actuation_input_port().FixValue(context, np.eye(nu)[j])
            vdot = plant.EvalTimeDerivatives(context).CopyToVector()[nq:]
            total += float(np.sum(vdot[rows] ** 2))
        assert predict.base_gain(scenario, q[None])[0] == pytest.approx(total, rel=1e-10)
    assert total > 0.1  # the wheels do turn the base


@pytest.mark.slow  # one noiseless run of 100 s
def test_the_shipped_campaign_meets_the_prediction():
    """The held base's steady RMS attitude error under torque noise alone (scenarios 7 and 8,
    every seed of the shipped campaign): the prediction lies inside the campaign's 95 %
    interval."""
    rows = predict.compare(STUDY)
    assert [r["scenario"] for r in rows] == [7, 8]
    for r in rows:
        assert r["runs"] == load_campaign(STUDY / "campaign.yaml").seeds
        assert r["low"] <= r["predicted"] <= r["high"], r


def test_the_shipped_tables_are_the_scripts_output(capsys):
    """The record (vs_free_floating.md) is held_vs_free.py's output on the shipped folders, and
    the README shows its tables."""
    assert held_vs_free.main([str(STUDY), str(LAWS)]) == 0
    out = capsys.readouterr().out
    assert out == (STUDY / "vs_free_floating.md").read_text()
    readme = (STUDY / "README.md").read_text()
    for table in out.strip().split("\n\n"):
        rows = [line.strip() for line in table.splitlines()]
        assert all(row in readme for row in rows), table


def test_the_shipped_campaign_says_what_its_page_says():
    """The page's claims on the shipped rows: Table 1's nine scenarios; the base held under 0.01°
    in every run, where the free-floating one turns by over 100°; no wheel at a limit; holding
    the base never makes the end effector measurably worse (no held / free ratio's interval
    above 1; within 2 % of 1 without noise), the interval containing 1 in all but at most one
    of the eight noisy scenarios (one miss of eight at 95 %: chance alone, 34 % of the time);
    the base's error grows with the torque noise as the noise (8 ÷ 7: 10 inside its interval)
    and with the state noise as its square (4 ÷ 1: 10⁴ inside, 100 far below), and two noises
    add in mean square (each measured interval overlaps its √(a² + b²) prediction's)."""
    campaign = load_campaign(STUDY / "campaign.yaml")
    rows = held_vs_free.comparison(STUDY, LAWS)
    assert [r["scenario"] for r in rows] == campaign.scenarios == list(range(9))
    misses = set()
    for r in rows:
        assert r["ok"] == r["runs"] == campaign.seeds
        assert r["held_attitude_max"] < 0.01 and r["free_attitude"]["mean"] > 100.0
        assert r["wheel_limit_time"] == 0.0
        for metric in ("rms_e_steady", "max_e_steady"):
            ratio = r[metric]
            if r["scenario"] == 0:  # noiseless: one deterministic run per law, 1 % apart
                assert ratio["ratio"] == pytest.approx(1.0, abs=0.02), metric
            else:
                assert ratio["ci_low"] <= 1.0, (r["scenario"], metric)
                if ratio["ci_high"] < 1.0:
                    misses.add(r["scenario"])
    assert len(misses) <= 1, misses
    scaled = {(s["a"], s["b"]): s for s in held_vs_free.scalings(STUDY)}
    assert scaled[(8, 7)]["ci_low"] <= 10.0 <= scaled[(8, 7)]["ci_high"]
    assert 100.0 < scaled[(4, 1)]["ci_low"] <= 1e4 <= scaled[(4, 1)]["ci_high"]
    combined = held_vs_free.combinations(STUDY)
    assert [c["scenario"] for c in combined] == [2, 3, 5, 6]
    for c in combined:
        (_, low, high), (_, p_low, p_high) = c["measured"], c["predicted"]
        assert low <= p_high and p_low <= high, c
