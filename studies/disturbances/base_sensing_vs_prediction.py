"""The base-sensing studies against what the sampled loop's linear model predicts, level by level.

The controller computes the end effector's position from the measured base attitude, so a star
tracker's error δθ (σ per axis, a new draw every 1 ms period) moves the measured position by
δθ × p_BE, and a gyro's error δω the measured velocity by δω × p_BE: E|δθ × p_BE|² = 2 σ² r²,
with r the lever arm |p_BE| from the base's origin to the end effector. Input-output
decoupling makes each output's loop the sampled ë = v with v = -K_d ė_m - K_p e_m on the
measured error, whose white measurement noise reaches the true position with the RMS gains
g_y (position noise) and g_v (velocity noise) of that linear loop (:func:`noise_gains`, the
discrete Lyapunov equation; √(K_p h / 2 K_d) = 0.01 and √(K_d h / 2 K_p) = 0.05 s for the
paper's gains). So the steady RMS error is predicted as √(e₀² + 2 (g σ r)²), with e₀ the same
seed's error with the true base state (the study's torque noise), and r the RMS lever arm over
the steady window with the base at its start (its motion is left out: 1.3 % on r, simulated).

    python studies/disturbances/base_sensing_vs_prediction.py STUDY_DIR [--figure F.png]

for the base_attitude or the base_rate study's folder (the one its campaign.csv varies)

prints the table (markdown) and what it shows, and with ``--figure`` draws the measured error
(geometric means, 95 % intervals) over the prediction.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import scipy.linalg

from ffsat_drake.analysis.statistics import geometric_interval
from ffsat_drake.campaigns.store import CAMPAIGN_FILE, read_campaign
from ffsat_drake.config import load_scenarios
from ffsat_drake.trajectory import circle_basis
from ffsat_drake.util import save_figure

HERE = Path(__file__).parent
SCENARIO = 63
#: The two studies: their varied field, the noise's unit and which gain carries it.
STUDIES = {"attitude": ("base_sensor.attitude", "rad", 0), "rate": ("base_sensor.rate", "rad/s", 1)}


def noise_gains(*, kp: float, kd: float, period: float) -> tuple[float, float]:
    """(g_y, g_v): the RMS of one output's true error per unit RMS of white noise on its
    measured position, and on its measured velocity, in the sampled loop y_(n+1) = y_n + h ẏ_n
    + h²/2 v_n, ẏ_(n+1) = ẏ_n + h v_n, v_n = -K_p (y_n + n_y) - K_d (ẏ_n + n_v) (the stationary
    covariance, the discrete Lyapunov equation)."""
    h = period
    b = np.array([h * h / 2, h])
    A = np.eye(2) + np.outer(b, [-kp, -kd]) + np.array([[0.0, h], [0.0, 0.0]])
    gains = []
    for gain in (kp, kd):
        P = scipy.linalg.solve_discrete_lyapunov(A, np.outer(gain * b, gain * b))
        gains.append(math.sqrt(P[0, 0]))
    return gains[0], gains[1]


def loop(scenario_id: int = SCENARIO) -> dict:
    """Scenario ``scenario_id``'s noise gains (g_y, g_v) and its RMS lever arm r [m] over the
    steady window: |y_d(t) - p_WB(0)|, the circle against the base's start."""
    scenario = load_scenarios(HERE / "scenarios.yaml")[scenario_id]
    controller = scenario.controller
    circle = scenario.robot.end_effectors[0].trajectory
    t1, t2 = scenario.steady_fraction * scenario.duration, scenario.duration
    u, w = circle_basis(circle.normal)
    c, r, omega = np.asarray(circle.center, dtype=float), circle.radius, circle.omega
    mean_cos = (math.sin(omega * t2) - math.sin(omega * t1)) / (omega * (t2 - t1))
    mean_sin = (math.cos(omega * t1) - math.cos(omega * t2)) / (omega * (t2 - t1))
    # the mean of |c + r (cos ωt u + sin ωt w)|² over [t1, t2]; the base starts at the origin
    lever = math.sqrt(c @ c + r * r + 2 * r * (c @ u * mean_cos + c @ w * mean_sin))
    return {"gains": noise_gains(kp=float(controller.kp), kd=float(controller.kd),
                                  period=controller.period),
            "lever": lever}  # fmt: skip


def predicted_noise(level: float, study: str, model: dict) -> float:
    """The base sensor's part of the steady RMS |e| [m] at ``level`` (σ per axis)."""
    gain = model["gains"][STUDIES[study][2]]
    return math.sqrt(2.0) * gain * level * model["lever"]


def comparison(folder: Path, study: str, model: dict) -> list[dict]:
    """Per level of ``study`` ("attitude" or "rate") in ``folder``'s campaign.csv, ascending:
    {"level", "runs", "ok", "errors", "noise" (the predicted sensor part [m]), "predicted"
    (per seed with a run at level 0: √(e₀² + noise²); none at level 0 itself), "ratios"
    (measured / predicted, those seeds)}."""
    path = STUDIES[study][0]
    points: dict[float, dict] = {}
    for row in read_campaign(folder / CAMPAIGN_FILE, columns=None):
        point = points.setdefault(float(row[path]), {"runs": 0, "by_seed": {}})
        point["runs"] += 1
        if row["status"] == "ok":
            point["by_seed"][row["seed"]] = row["rms_e_steady"]
    exact = points.get(0.0, {"by_seed": {}})["by_seed"]
    out = []
    for level, point in sorted(points.items()):
        noise = predicted_noise(level, study, model)
        seeds = [s for s in point["by_seed"] if s in exact] if level else []
        predicted = {s: math.hypot(noise, exact[s]) for s in seeds}
        out.append({"level": level, "runs": point["runs"], "ok": len(point["by_seed"]),
                    "errors": list(point["by_seed"].values()), "noise": noise,
                    "predicted": list(predicted.values()),
                    "ratios": [point["by_seed"][s] / p for s, p in predicted.items()]})  # fmt: skip
    return out


def _interval(values: list[float]) -> str:
    if len(values) < 2:
        return "-"
    g, low, high = geometric_interval(values)
    return f"{g:.3g} ({low:.3g}-{high:.3g})"


def study_of(folder: Path) -> str:
    """Which study ``folder``'s campaign.csv is: the one whose field it varies (ValueError if
    neither or both)."""
    with open(folder / CAMPAIGN_FILE) as f:
        columns = f.readline().strip().split(",")
    found = [study for study, (path, _, _) in STUDIES.items() if path in columns]
    if len(found) != 1:
        raise ValueError(
            f"{folder}: varies {found or 'neither'} of {[p for p, *_ in STUDIES.values()]}"
        )
    return found[0]


def measured_part(rows: list[dict], row: dict) -> float:
    """The sensor's part of ``row``'s error, √(⟨e²⟩ - ⟨e₀²⟩) over the seeds (NaN if ≤ 0)."""
    exact = rows[0]["errors"] if rows and rows[0]["level"] == 0 else []
    if not exact or not row["errors"]:
        return math.nan
    excess = np.mean(np.square(row["errors"])) - np.mean(np.square(exact))
    return math.sqrt(excess) if excess > 0 else math.nan


def markdown(study: str, rows: list[dict], model: dict) -> str:
    path, unit, _ = STUDIES[study]
    g_y, g_v = model["gains"]
    lines = [f"`{path}` (scenario {SCENARIO}); noise gains of the sampled loop g_y = {g_y:.4g}, "
             f"g_v = {g_v:.4g} s; RMS lever arm r = {model['lever']:.3g} m.", "",
             f"| σ [{unit}] | ok/runs | steady RMS \\|e\\| [m] | ÷ true base state "
             "| sensor part √(⟨e²⟩ − ⟨e₀²⟩) [m] | predicted part √2 g σ r [m] "
             "| predicted √(e₀² + part²) [m] | measured ÷ predicted |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    exact = rows[0]["errors"] if rows and rows[0]["level"] == 0 else []
    for r in rows:
        to_exact = (
            f"{geometric_interval(r['errors'])[0] / geometric_interval(exact)[0]:.3g}"
            if r["errors"] and exact
            else "-"
        )
        part = measured_part(rows, r) if r["level"] else math.nan
        predicted = f"{np.mean(r['predicted']):.3g}" if r["predicted"] else "-"
        lines.append(f"| {r['level']:g} | {r['ok']}/{r['runs']} | {_interval(r['errors'])} "
                     f"| {to_exact} | {'-' if math.isnan(part) else f'{part:.3g}'} "
                     f"| {r['noise']:.3g} | {predicted} | {_interval(r['ratios'])} |")  # fmt: skip
    lines += ["", *statements(study, rows)]
    return "\n".join(lines) + "\n"


def statements(study: str, rows: list[dict]) -> list[str]:
    """What the table shows: the runs, the sensor part's growth, the prediction."""
    failed = sum(r["runs"] - r["ok"] for r in rows)
    out = [f"- {'every run tracked' if not failed else f'{failed} runs stopped'}"]
    top = [r for r in rows if r["level"] > 0][-2:]
    if len(top) == 2 and not any(math.isnan(measured_part(rows, r)) for r in top):
        grown = measured_part(rows, top[1]) / measured_part(rows, top[0])
        out.append(
            f"- the sensor part grows as σ: ×{grown:.3g} from σ = {top[0]['level']:g} to "
            f"{top[1]['level']:g} (×{top[1]['level'] / top[0]['level']:g})"
        )
    compared = [r for r in rows if len(r["ratios"]) >= 2]
    if compared:
        g = [geometric_interval(r["ratios"]) for r in compared]
        inside = sum(low <= 1 <= high for _, low, high in g)
        out.append(
            f"- measured ÷ predicted: geometric means {min(x[0] for x in g):.3g} to "
            f"{max(x[0] for x in g):.3g}, the 95 % interval containing 1 at {inside} of "
            f"{len(compared)} levels"
        )
    return out


def plot(study: str, rows: list[dict], path: Path) -> Path:
    """The steady error against σ (log-log): measured, predicted, the sensor part alone and
    the true base state's band."""
    from matplotlib.figure import Figure

    field, unit, _ = STUDIES[study]
    fig = Figure(figsize=(6.4, 4.4))
    ax = fig.subplots()
    done = [r for r in rows if r["level"] > 0 and len(r["errors"]) >= 2]
    g = np.array([geometric_interval(r["errors"]) for r in done]).reshape(-1, 3)
    x = [r["level"] for r in done]
    ax.errorbar(x, g[:, 0], yerr=[g[:, 0] - g[:, 1], g[:, 2] - g[:, 0]], marker="o", capsize=3,
                color="k", ls="none", label=f"measured (scenario {SCENARIO})")  # fmt: skip
    ax.plot(x, [geometric_interval(r["predicted"])[0] if r["predicted"] else math.nan
                for r in done], color="C0", label="predicted √(e₀² + 2 (g σ r)²)")  # fmt: skip
    ax.plot(x, [r["noise"] for r in done], color="C1", ls=":", label="sensor part alone")
    exact = [r for r in rows if r["level"] == 0 and len(r["errors"]) >= 2]
    if exact:
        mean, low, high = geometric_interval(exact[0]["errors"])
        ax.axhline(mean, color="C2", ls="--", lw=1, label="true base state (e₀)")
        ax.axhspan(low, high, color="C2", alpha=0.2)
    ax.set_xscale("log")
    ax.set_yscale("log")
    sensor = "star tracker" if study == "attitude" else "gyro"
    ax.set(xlabel=f"{field}: σ per axis [{unit}]", ylabel="steady RMS |e| [m]",
           title=f"Base sensing: {sensor} noise")  # fmt: skip
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return save_figure(fig, path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "study", type=Path, help="the base_attitude or base_rate study's --out folder"
    )
    parser.add_argument("--figure", type=Path, help="also draw the comparison as this PNG")
    args = parser.parse_args(argv)
    if not (args.study / CAMPAIGN_FILE).is_file():
        parser.error(f"{args.study}: no {CAMPAIGN_FILE} there")
    try:
        study = study_of(args.study)
    except ValueError as error:
        parser.error(str(error))
    model = loop()
    rows = comparison(args.study, study, model)
    print(markdown(study, rows, model), end="")
    if args.figure:
        plot(study, rows, args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
