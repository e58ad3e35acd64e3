"""The held base's steady attitude error under torque noise alone (Table 1's scenarios 7 and 8
on ``--robot paper_wheels``), predicted from the closed loop and set against the campaign.

With the base an output of the paper's law, its error obeys ë + K_d ė + K_p e = Ḡ_b δu: the
law cancels the model exactly (no state noise), and what it does not command is the torque
noise δu, each of the six actuators' an independent uniform draw in [-δu, δu] (variance δu²/3)
held for ``noise.period`` h, through the base's rows of Ḡ = J M⁻¹ B (the base's angular
acceleration per actuator torque: the wheels' and the arm's reaction). The loop's poles (0.2
and 49.8 /s) are far below 1/h, so the held draws act as white noise of intensity
(δu²/3) h, and the stationary variance of e per unit intensity is 1 / (2 K_p K_d) (the law
sampled at the noise's ticks gives the same to 1e-4: tests/test_free_flying_study.py):

    E|e_base|² = (δu²/3) · h / (2 K_p K_d) · mean_t ‖Ḡ_b(q(t))‖²_F,

the mean over the steady window of the noiseless run's configurations (the arm goes round the
circle and Ḡ_b with it). M and B are Drake's (``CalcMassMatrix``, ``MakeActuationMatrix``), not
the law's code. The base's Euler angles from its start are its rotation vector to first order
(the start is the identity), so the prediction is of ``rms_base_attitude_steady``; the
campaign's side is sqrt(mean over the runs of its square), with the Student-t 95 % interval of
that mean.

    python studies/free_flying/predict_base_noise.py HELD_DIR [--duration S]

prints the table (markdown); ``--duration`` shortens the noiseless run (default: the
scenarios', 100 s).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
from pathlib import Path

import numpy as np

from ffsat_drake.analysis.statistics import describe
from ffsat_drake.builders import make_robot_plant
from ffsat_drake.campaigns.store import CAMPAIGN_FILE, read_campaign
from ffsat_drake.config import Scenario, load_scenarios
from ffsat_drake.plant import base_velocity_indices

ROBOT = "paper_wheels"
TORQUE_ONLY = (7, 8)


def base_gain(scenario: Scenario, q: np.ndarray) -> np.ndarray:
    """‖Ḡ_b‖²_F per configuration (rows of ``q``: the plant's positions), Ḡ_b = the base's
    angular-velocity rows of M⁻¹ B."""
    plant = make_robot_plant(scenario)
    context = plant.CreateDefaultContext()
    B = plant.MakeActuationMatrix()
    rows = base_velocity_indices(plant)[:3]
    out = np.empty(len(q))
    for k, qk in enumerate(q):
        plant.SetPositions(context, qk)
        G_b = np.linalg.solve(plant.CalcMassMatrix(context), B)[rows]
        out[k] = float(np.sum(G_b * G_b))
    return out


def steady_configurations(scenario: Scenario, duration: float) -> np.ndarray:
    """The plant's positions in the steady window of ``scenario`` run noiseless for
    ``duration`` s."""
    from ffsat_drake.simulation import simulate  # here: the script's --help loads no simulation

    quiet = dataclasses.replace(scenario.noise, delta_q=0.0, delta_v=0.0, delta_u=0.0)
    r = simulate(dataclasses.replace(scenario, noise=quiet, duration=duration))
    return r["q"][r["t"] >= scenario.steady_fraction * r["t"][-1]]


def predicted_rms(scenario: Scenario, gain: float) -> float:
    """The predicted steady RMS of the base's attitude error [deg] for the mean ‖Ḡ_b‖²_F
    ``gain``."""
    c, n = scenario.controller, scenario.noise
    kp, kd = float(np.max(c.kp)), float(np.max(c.kd))
    assert np.all(c.kp == kp) and np.all(c.kd == kd), "one gain for every output"
    variance = n.delta_u**2 / 3.0 * n.period / (2.0 * kp * kd) * gain
    return math.degrees(math.sqrt(variance))


def measured(folder: Path, scenario: int) -> dict | None:
    """sqrt of the mean of rms_base_attitude_steady² over the successful runs, with the square
    root of the mean's 95 % interval (None with fewer than two runs)."""
    values = [
        row["rms_base_attitude_steady"] ** 2
        for row in read_campaign(folder / CAMPAIGN_FILE, columns=None)
        if row["scenario"] == scenario and row["status"] == "ok"
    ]
    if len(values) < 2:
        return None
    d = describe(values)
    return {"runs": d["count"], "rms": math.sqrt(d["mean"]),
            "low": math.sqrt(max(d["ci_low"], 0.0)), "high": math.sqrt(d["ci_high"])}  # fmt: skip


def compare(folder: Path, duration: float | None = None) -> list[dict]:
    scenarios = load_scenarios(robot=ROBOT)
    found = {s: measured(folder, s) for s in TORQUE_ONLY}
    if not any(found.values()):
        return []
    first = scenarios[TORQUE_ONLY[0]]
    gain = base_gain(first, steady_configurations(first, duration or first.duration))
    out = []
    for s, m in found.items():
        if m is not None:
            p = predicted_rms(scenarios[s], float(gain.mean()))
            out.append({"scenario": s, "delta_u": scenarios[s].noise.delta_u, "predicted": p,
                        "gain": float(gain.mean()), "gain_range": (gain.min(), gain.max()),
                        **m})  # fmt: skip
    return out


def markdown(rows: list[dict]) -> str:
    lines = [
        "| scenario | δu [N m] | predicted RMS [deg] | measured RMS [deg] (95 % CI) | runs |"
        " measured / predicted |",
        "|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['delta_u']:g} | {r['predicted']:.3g} | {r['rms']:.3g} "
            f"({r['low']:.3g}-{r['high']:.3g}) | {r['runs']} | {r['rms'] / r['predicted']:.3f} |"
        )
    if rows:
        low, high = rows[0]["gain_range"]
        lines += ["", f"mean ‖Ḡ_b‖²_F over the steady window: {rows[0]['gain']:.4g} "
                  f"(from {low:.4g} to {high:.4g}) 1/(kg m²)²"]  # fmt: skip
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("held", type=Path, help="the held base's campaign --out folder")
    parser.add_argument("--duration", type=float, help="the noiseless run's duration [s]")
    args = parser.parse_args(argv)
    if not (args.held / CAMPAIGN_FILE).is_file():
        parser.error(f"{args.held}: no {CAMPAIGN_FILE} there")
    if args.duration is not None and not args.duration > 0:
        parser.error(f"--duration {args.duration}: must be > 0")
    print(markdown(compare(args.held, args.duration)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
