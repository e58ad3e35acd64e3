"""Are the results of a change bit-identical to the code before it? (a script, not a test)

    python benchmarks/identical_runs.py save DIR      # on the code before the change
    python benchmarks/identical_runs.py compare DIR   # after it: "identical", or what differs

Runs ``simulate()`` for 2 s of scenario 4 (the large state noise) for every shipped robot and
law that ``simulation.check_scenario`` accepts, and the variants no default scenario reaches:
the baselines on ``paper_wheels`` without its base task (they refuse one), the redundant arm's
``base_rate`` null space, the integral term (ki = 5) on the paper's robot and with the wheels,
and the continuous law (0.5 s) on the paper's robot, the wheels and the dual arm. ``save``
writes every results array of each run to ``DIR/<name>.npz``; ``compare`` reruns and checks
each array with ``np.array_equal`` (NaN equal to NaN) and the metadata's scenario and
controller evaluations (not the wall times, nor the model file's folder). Exit 1 if any differs.
For a speed change that must not move a number: save from an unmodified checkout first.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np

from ffsat_drake.config import load_scenarios, validate, with_changes
from ffsat_drake.config.controllers import LAWS
from ffsat_drake.config.files import ROBOTS
from ffsat_drake.simulation import check_scenario, simulate

SCENARIO, DURATION = 4, 2.0


def runs() -> dict:
    """{name: scenario, or the reason it is not run}."""

    def scenario(robot: str, law: str = "io_decoupling", duration: float = DURATION, **changes):
        s = with_changes(load_scenarios(robot=robot)[SCENARIO], law=law, duration=duration)
        controller = {k: changes.pop(k) for k in list(changes) if k in ("mode", "ki", "null_space")}
        return dataclasses.replace(
            s, controller=dataclasses.replace(s.controller, **controller), **changes
        )

    out = {f"{robot}__{law}": scenario(robot, law) for robot in ROBOTS for law in LAWS}
    for law in LAWS:
        if law != "io_decoupling":
            out[f"paper_wheels_no_base_task__{law}"] = scenario(
                "paper_wheels", law, base_task="none"
            )
    out["redundant_7dof__base_rate"] = scenario("redundant_7dof", null_space="base_rate")
    out["paper__ki"] = scenario("paper", ki=5.0)
    out["paper_wheels__ki"] = scenario("paper_wheels", ki=5.0)
    for robot in ("paper", "paper_wheels", "dual_arm"):
        out[f"{robot}__continuous"] = scenario(robot, duration=0.5, mode="continuous")
    for name, s in out.items():
        try:
            out[name] = validate(s)
            check_scenario(out[name])
        except ValueError as error:
            out[name] = f"not run: {str(error)[:100]}"
    return out


def _meta(results: dict) -> dict:
    meta = json.loads(str(results["meta"]))
    meta["scenario"]["robot"].pop("model_file")  # the checkout's folder
    return {"scenario": meta["scenario"], "evaluations": meta["controller"]["evaluations"]}


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("action", choices=("save", "compare"))
    parser.add_argument("folder", type=Path)
    parser.add_argument("--only", nargs="+", metavar="NAME", help="these runs only")
    args = parser.parse_args(argv)
    args.folder.mkdir(parents=True, exist_ok=True)
    differ = False
    for name, scenario in runs().items():
        if args.only and name not in args.only:
            continue
        if isinstance(scenario, str):
            print(f"{name}: {scenario}", flush=True)
            continue
        results = simulate(scenario)
        arrays = {k: np.asarray(v) for k, v in results.items()}
        path = args.folder / f"{name}.npz"
        if args.action == "save":
            np.savez(path, **arrays)
            print(f"{name}: saved {len(arrays)} arrays", flush=True)
            continue
        saved = dict(np.load(path))
        bad = sorted(set(saved) ^ set(arrays))
        bad += [
            k
            for k in sorted(set(saved) & set(arrays) - {"meta"})
            if not np.array_equal(saved[k], arrays[k], equal_nan=saved[k].dtype.kind in "fc")
        ]
        if _meta(saved) != _meta(arrays):
            bad.append("meta")
        differ |= bool(bad)
        print(f"{name}: {'identical' if not bad else 'DIFFERS in ' + ', '.join(bad)}", flush=True)
    return int(differ)


if __name__ == "__main__":
    sys.exit(main())
