"""The stack's momentum through the grasp in the capture study's runs, and why it changes: the
weld aligns the end effector's axes with the handle's, which the arm's 3R position task does
not track, so the weld closes an orientation gap as well as the position gap it was switched
on within.

For each scenario (and seed) asked, the run of ``scenarios.yaml`` simulated again with every
plant step logged (``log_period`` = ``capture.time_step``; the campaign's runs log every 10 ms,
so these are the same physics, not the campaign's rows), and from its logs:

- ``angle``: the rotation between the end-effector frame E and the grapple frame H at the
  switch [deg] (the logged state of the step before it, on the capture plant);
- ``gap``, ``speed``: |p_EH| [mm] and |v_EH| [mm/s] at the switch (``capture_event``);
- ``dL_abs``: the change |ΔL| of the stack's angular momentum (logged ``momentum``, about the
  stack's centre of mass) from the state at the switch to the run's end (one log period after
  the hold) [N m s]; ``dL``: the same over the object's own angular momentum (|L| at t = 0:
  the robot starts at rest), the measure of the issue's "5 mm at 1 ms: about 4e-4";
- ``dL_peak``: the largest |ΔL| on the way, at the first step with the weld on: the weld
  closes the gap and the angle within a few steps at relative speeds of 0.1-1 m/s, and the
  momentum of the logged state jumps, then falls about fourfold a step;
- ``dL_approach``: the same over the approach (t = 0 to the switch): the discrete plant's own
  drift while the arm moves, against which ``dL`` is read.

    python studies/capture/grasp_momentum.py [--scenarios ID ...] [--seed N]

prints the table (markdown; ``grasp_momentum.md`` is this output with the defaults).
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np
from pydrake.systems.framework import DiagramBuilder

from ffsat_drake.capture import add_capture_plant
from ffsat_drake.config import load_scenarios
from ffsat_drake.simulation import simulate

HERE = Path(__file__).parent
#: The noiseless runs at each tumble rate, and scenario 4's noise at each (one seed).
DEFAULT_SCENARIOS = (100, 101, 102, 103, 104, 105, 140, 141, 142, 143, 144, 145)


def grasp_row(scenario) -> dict:
    """The table's row of one run (module docstring)."""
    h = scenario.capture.time_step
    results = simulate(dataclasses.replace(scenario, log_period=h))
    t_grasp, gap, speed = results["capture_event"]
    built = add_capture_plant(DiagramBuilder())
    plant, grasp = built.plant, built.grasp
    context = plant.CreateDefaultContext()
    # The sample at the switch's time holds the state the monitor saw (checked below).
    k = int(np.searchsorted(results["t"], t_grasp - h / 2))
    plant.SetPositions(context, results["q"][k])
    plant.SetVelocities(context, results["v"][k])
    errors = grasp.errors(context)
    if not np.allclose(errors, (gap, speed), rtol=0, atol=1e-12):  # the alignment's check
        raise RuntimeError(f"the logged state at the switch gives {errors}, not {gap, speed}")
    R_EH = grasp.grapple.CalcPose(context, grasp.end_effector).rotation()
    L = results["momentum"][:, :3]
    L_object = np.linalg.norm(L[0])
    before = k  # the state at the switch, the last one without the weld
    change = np.linalg.norm(L[before:] - L[before], axis=1)
    return {
        "scenario": scenario.id,
        "seed": scenario.seed,
        "rate": float(np.degrees(np.linalg.norm(scenario.target.angular_velocity))),
        "t_grasp": float(t_grasp),
        "angle": float(np.degrees(R_EH.ToAngleAxis().angle())),
        "gap": float(gap),
        "speed": float(speed),
        "dL_peak": float(change.max()),
        "dL_abs": float(change[-1]),
        "dL": float(change[-1] / L_object) if L_object else np.nan,
        "dL_approach": float(np.linalg.norm(L[: before + 1] - L[0], axis=1).max() / L_object)
        if L_object
        else np.nan,
        "L_object": float(L_object),
    }


def table(rows: list[dict]) -> str:
    lines = [
        "| scenario | seed | tumble [°/s] | switch [s] | angle E–H [°] | gap [mm] | speed [mm/s] "
        "| \\|ΔL\\| first step [N m s] | \\|ΔL\\| held [N m s] | held / L_object "
        "| approach / L_object |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['seed']} | {r['rate']:g} | {r['t_grasp']:.3f} "
            f"| {r['angle']:.2f} | {r['gap'] * 1e3:.2f} | {r['speed'] * 1e3:.2f} "
            f"| {r['dL_peak']:.2e} | {r['dL_abs']:.2e} | {r['dL']:.2e} | {r['dL_approach']:.2e} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenarios", type=int, nargs="+", default=list(DEFAULT_SCENARIOS))
    parser.add_argument("--seed", type=int, help="the noise seed (default: each scenario's)")
    args = parser.parse_args(argv)
    scenarios = load_scenarios(HERE / "scenarios.yaml")
    rows = []
    for sid in args.scenarios:
        scenario = scenarios[sid]
        if args.seed is not None:
            scenario = dataclasses.replace(scenario, seed=args.seed)
        rows.append(grasp_row(scenario))
    print(table(rows), end="")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
