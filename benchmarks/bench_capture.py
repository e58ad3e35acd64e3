"""The cost of a run with a tumbling target against the paper's run (a script, not a test).

    python benchmarks/bench_capture.py                 # 2 s of each, 3 repeats
    python benchmarks/bench_capture.py --profile       # and where a target run's time goes

Times ``simulation.simulate`` in this process's CPU time (``time.process_time``: time spent
waiting for a core is not counted), the least of ``--repeat`` rounds, the two runs interleaved
within each round, each over ``--duration`` simulated seconds after one short warm-up run:

- the paper's scenario 0 (continuous plant, the sampled law at 1 ms);
- the capture study's geometry (``studies/capture/scenarios.yaml``: the box's handle 5 cm from
  the end effector, tumbling at 5 deg/s, the law at kp = 100, kd = 20), built in Python from
  the fields every version with a target has, so the same script times older code
  (``PYTHONPATH`` at an exported commit) for a before/after; the handle out of tolerance
  (1 um) so that the run stays in its approach and the grasp's aftermath does not enter.

It prints CPU seconds per simulated second and their ratio, the figure that does not depend
on the machine's speed. The machine's speed varies from run to run: compare ratios.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import io
import pstats
import time

import numpy as np

from ffsat_drake.builders import make_robot_plant
from ffsat_drake.config import Capture, IoDecoupling, Scenario, Target, Weld, load_scenarios
from ffsat_drake.simulation import simulate
from ffsat_drake.target import default_target_file


def capture_scenario(duration: float) -> Scenario:
    """The capture study's 5 deg/s box (no noise), never within the grasp's tolerance."""
    scenario = Scenario()
    plant = make_robot_plant(scenario)
    X_WE = plant.GetFrameByName("end_effector").CalcPoseInWorld(plant.CreateDefaultContext())
    R_WE = X_WE.rotation()
    p_WT = X_WE.translation() + R_WE.matrix() @ [0.25, 0.0, 0.0] + [0.0, 0.05, 0.0]
    axis = np.array([0.02, 0.0, 0.05]) / np.linalg.norm([0.02, 0.0, 0.05])
    return dataclasses.replace(
        scenario,
        id=80,
        duration=duration,
        controller=IoDecoupling(kp=100.0, kd=20.0),
        capture=Capture(grasp=Weld(position_tolerance=1e-6, velocity_tolerance=1e-6)),
        target=Target(
            model_file=str(default_target_file()),
            position=p_WT.tolist(),
            rpy=R_WE.ToRollPitchYaw().vector().tolist(),
            angular_velocity=(np.radians(5.0) * axis).tolist(),
        ),
    )


def cpu_per_simulated_second(scenario: Scenario) -> float:
    start = time.process_time()
    simulate(scenario)
    return (time.process_time() - start) / scenario.duration


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--duration", type=float, default=2.0, help="simulated seconds [s]")
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--profile", action="store_true", help="profile one target run")
    args = parser.parse_args()
    paper = dataclasses.replace(load_scenarios()[0], duration=args.duration)
    target = capture_scenario(args.duration)
    for scenario in (paper, target):  # warm-up: numba's cache, the parsers
        simulate(dataclasses.replace(scenario, duration=0.05))
    times = {"paper": [], "target": []}
    for _ in range(args.repeat):
        times["paper"].append(cpu_per_simulated_second(paper))
        times["target"].append(cpu_per_simulated_second(target))
    best = {name: min(values) for name, values in times.items()}
    print(f"CPU s per simulated s (least of {args.repeat}, {args.duration:g} s runs):")
    print(f"  paper scenario 0: {best['paper']:.3f}")
    print(f"  target run:       {best['target']:.3f}")
    print(f"  ratio target / paper: {best['target'] / best['paper']:.2f}")
    if args.profile:
        profile = cProfile.Profile()
        profile.runcall(simulate, target)
        text = io.StringIO()
        pstats.Stats(profile, stream=text).sort_stats("tottime").print_stats(15)
        print(text.getvalue())


if __name__ == "__main__":
    main()
