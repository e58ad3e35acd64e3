"""Does a smaller, slower or nearer circle let the known 8.75 kg object complete the run? The
issue's object held and known to the controller from the start (``payload.known: true``),
without noise (scenario 90: the runs are deterministic, one each), the reference held for the
10 s window and then the circle for 100 s, as in the tracking campaign; the circle changed one
stated way at a time, and the paper's circle once more with the controller's singularity
threshold (``max_condition_number``, 1e4) raised to 1e7, to tell a threshold from a
singularity. Prints a Markdown table (a few minutes).

    python studies/identification/paths.py
"""

from __future__ import annotations

import copy
import math
from pathlib import Path

import numpy as np

from ffsat_drake.config import load_scenarios
from ffsat_drake.control import SingularityError
from ffsat_drake.simulation import simulate

HERE = Path(__file__).parent
#: (radius [m], ω over the paper's 0.03π, the centre's x [m], max_condition_number).
CASES = ((0.5, 1.0, 2.3, 1e4), (0.25, 1.0, 2.3, 1e4), (0.5, 0.5, 2.3, 1e4),
         (0.25, 0.5, 2.3, 1e4), (0.5, 1.0, 2.0, 1e4), (0.5, 1.0, 1.8, 1e4),
         (0.25, 1.0, 2.0, 1e4), (0.5, 1.0, 2.3, 1e7))  # fmt: skip


def run(radius: float, omega: float, center_x: float, max_condition: float) -> str:
    """One case's table row."""
    s = copy.deepcopy(load_scenarios(HERE / "scenarios.yaml")[90])
    s.payload.known = True
    s.controller.max_condition_number = max_condition
    trajectory = s.robot.end_effectors[0].trajectory
    trajectory.radius, trajectory.omega = radius, 0.03 * math.pi * omega
    trajectory.center = [center_x, *trajectory.center[1:]]
    cells = f"| {radius:g} | {omega:g} | {center_x:g} | {max_condition:g} |"
    try:
        r = simulate(s)
    except SingularityError as e:
        return f"{cells} stopped: {str(e).split(':')[0].split(' at ')[1]} |  |  |"
    e = np.linalg.norm(r["e"], axis=1)
    steady = r["t"] >= s.trajectory_start + 56.0  # the last 44 s, as the tracking campaign
    rms = float(np.sqrt(np.mean(e[steady] ** 2)))
    return f"{cells} completed | {rms:.3g} | {np.nanmin(r['gjm_min_singular_value']):.2g} |"


def main() -> None:
    print("| radius [m] | ω / 0.03π | centre x [m] | max cond(Ḡ) | run | steady RMS \\|e\\| [m] "
          "| min σ_min(J*) [m/rad] |\n|---|---|---|---|---|---|---|")  # fmt: skip
    for case in CASES:
        print(run(*case), flush=True)


if __name__ == "__main__":
    main()
