"""How exactly each shipped robot's closed loop follows ë + Kd ė + Kp e = 0 (a script, not a test;
``tests/test_robots.py`` asserts the same within 1e-6 m):

    python benchmarks/robots_accuracy.py [--duration 20] [--robots paper dual_arm ...]

For each robot: scenario 0 (no noise) in continuous mode for ``--duration`` s; prints the largest
deviation of every position component of the true error from the closed form (from e(0), ė(0)),
the momentum and COM drift, the largest cond(Ḡ), the smallest σ_min(Ḡ) and the base's largest
Euler-angle excursion.
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np

from ffsat_drake.config import ROBOTS, load_scenarios
from ffsat_drake.simulation import simulate


def closed_form(kp: float, kd: float, e0: np.ndarray, edot0: np.ndarray, t: np.ndarray):
    """e(t) of ë + kd ė + kp e = 0 for scalar gains with distinct real roots."""
    l1, l2 = np.roots([1.0, kd, kp])
    c1 = (edot0 - l2 * e0) / (l1 - l2)
    c2 = (l1 * e0 - edot0) / (l1 - l2)
    return np.outer(np.exp(l1 * t), c1) + np.outer(np.exp(l2 * t), c2)


def measure(robot: str, duration: float) -> dict:
    s = load_scenarios(robot=robot)[0]
    s = dataclasses.replace(
        s, duration=duration, controller=dataclasses.replace(s.controller, mode="continuous")
    )
    r = simulate(s)
    columns = [i for i, n in enumerate(r["task_names"]) if str(n).rsplit("/", 1)[1] in "xyz"]
    e, e_dot = r["e"][:, columns], r["e_dot"][:, columns]
    exact = closed_form(float(s.controller.kp), float(s.controller.kd), e[0], e_dot[0], r["t"])
    return {
        "robot": robot,
        "closed_form_deviation_m": float(np.abs(e - exact).max()),
        "initial_error_m": float(np.linalg.norm(e[0])),
        "momentum_drift": float(np.abs(r["momentum"] - r["momentum"][0]).max()),
        "com_drift_m": float(np.abs(r["com"] - r["com"][0]).max()),
        "max_cond_G": float(r["cond_G"].max()),
        "min_sigma_min_G": float(r["sigma_min_G"].min()),
        "max_base_euler_deg": float(np.degrees(np.abs(r["euler_xyz"]).max())),
        "wall_time_s": float(__import__("json").loads(str(r["meta"]))["wall_time"]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--robots", nargs="+", default=list(ROBOTS), choices=list(ROBOTS))
    args = parser.parse_args()
    rows = [measure(robot, args.duration) for robot in args.robots]
    keys = list(rows[0])
    print("| " + " | ".join(keys) + " |")
    print("|" + "---|" * len(keys))
    for row in rows:
        print(
            "| " + " | ".join(v if isinstance(v, str) else f"{v:.3g}" for v in row.values()) + " |"
        )


if __name__ == "__main__":
    main()
