"""How well scenario 4's noise lets the excitation observe the payload: the logged standard
deviations of the parameters (the estimator's sandwich covariance, which the seeds' scatter
confirms in ``parameters.csv``) at the window's end, against the excitation's amplitude and
the window's length, one seed each (the σ of one run is the σ of every seed: the noise's
level, not its draw, sets it). A run that stops at a dynamic singularity during the window is
a row with its time. Resumes as ``parameters.py`` does.

    cd studies/identification
    python observability.py --out observability.csv
    python observability.py --summary observability.csv

The principal moments' σ is read as the diagonal of I_o's: the shift to the centre of mass,
m(|c|²1 − c cᵀ), moves them by less than a tenth of it (σ of m and m c: ``parameters.csv``).
"""

from __future__ import annotations

import argparse
import csv
import re
from pathlib import Path

from ffsat_drake.builders import make_robot_plant
from ffsat_drake.campaigns.plan import seed_of
from ffsat_drake.config import load_scenarios
from ffsat_drake.control import SingularityError
from ffsat_drake.identification import PARAMETER_NAMES
from ffsat_drake.trajectory import arm_reach

HERE = Path(__file__).parent
WINDOWS = (5.0, 10.0, 20.0)
AMPLITUDES = (0.05, 0.1, 0.2, 0.3)
COLUMNS = ["window", "excitation", "seed", "stopped_at", "inertia_error",
           *[f"sigma_{n}" for n in PARAMETER_NAMES]]  # fmt: skip


def measure(out: Path) -> None:
    import importlib.util

    spec = importlib.util.spec_from_file_location("parameters", HERE / "parameters.py")
    study = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(study)
    scenario = load_scenarios(HERE / "scenarios.yaml")[94]
    plant = make_robot_plant(scenario)
    reach = arm_reach(plant, plant.CreateDefaultContext(), scenario.robot.end_effectors[0].frame)[1]
    seed = seed_of(scenario, 0)
    done = set()
    if out.exists():
        with out.open(encoding="utf-8") as f:
            done = {(float(r["window"]), float(r["excitation"])) for r in csv.DictReader(f)}
    new = not out.exists()
    with out.open("a", encoding="utf-8", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        if new:
            writer.writeheader()
        for window in WINDOWS:
            for a in AMPLITUDES:
                if (window, a) in done:
                    continue
                row = {"window": window, "excitation": a, "seed": seed, "stopped_at": ""}
                try:
                    r = study.run(scenario, window, seed, reach, a)
                    row["inertia_error"] = r["inertia_error"]
                    row.update({f"sigma_{n}": r[f"sigma_{n}"] for n in PARAMETER_NAMES})
                except SingularityError as e:
                    row["stopped_at"] = re.search(r"at t = (\S+) s", str(e)).group(1)
                writer.writerow(row)
                f.flush()
                print(window, a, row.get("sigma_I_yy"), row["stopped_at"], flush=True)


def summary(path: Path) -> str:
    """Per window and amplitude: σ of the mass and of I_o's diagonal, relative to the mass and
    to the true principal moments about the centre of mass (0.05 kg m² each), or where the run
    stopped."""
    with path.open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    lines = ["| window [s] | excitation [rad] | σ_m / m | σ_Ixx | σ_Iyy | σ_Izz | error |",
             "|---|---|---|---|---|---|---|"]  # fmt: skip
    for r in rows:
        if r["stopped_at"]:
            cells = [f"stopped at {float(r['stopped_at']):.1f} s (singular)", "", "", "", ""]
        else:
            cells = [f"{float(r['sigma_m']) / 8.75:.1e}"]
            cells += [f"{float(r[f'sigma_{k}']) / 0.05:.1%}" for k in ("I_xx", "I_yy", "I_zz")]
            cells.append(f"{float(r['inertia_error']):.1%}")
        window, a = float(r["window"]), float(r["excitation"])
        lines.append(f"| {window:g} | {a:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="measure into this CSV (resumes)")
    parser.add_argument("--summary", type=Path, help="print the table of this CSV")
    args = parser.parse_args()
    if args.out:
        measure(args.out)
    if args.summary:
        print(summary(args.summary))


if __name__ == "__main__":
    main()
