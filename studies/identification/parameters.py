"""The identification study's parameter errors: the estimate at the window's end against the
true object, per window length and noise class, over seeds. Each run simulates the window only
(``simulate()`` of the scenario, its duration the window plus 20 ms; the model update is not
needed for the estimate, so ``payload.known`` is false here), one after the other, and its row
goes to ``parameters.csv`` as it ends (a re-run skips the rows it has: it resumes); a run that
stops at a dynamic singularity is reported and not written.

    python studies/identification/parameters.py --out studies/identification/parameters.csv
    python studies/identification/parameters.py --summary studies/identification/parameters.csv
    python studies/identification/parameters.py --figure studies/identification/parameters.csv \
        studies/identification/fig_parameter_errors.png

Errors, per run: the mass's relative error; the centre of mass's error as a fraction of the
arm's reach (``trajectory.arm_reach`` of the end effector, 3.0 m on the paper's robot); the
principal moments of inertia about the centre of mass (sorted) against the true ones, the
largest relative error. The summary gives each group's median and mean with a 95 % interval
(Student's t on the seeds) and the estimate against the truth.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
from pathlib import Path

import numpy as np
from scipy import stats

from ffsat_drake.builders import make_robot_plant
from ffsat_drake.campaigns.plan import seed_of
from ffsat_drake.config import Momentum, load_scenarios
from ffsat_drake.control import SingularityError
from ffsat_drake.identification import PARAMETER_NAMES, payload_parameters
from ffsat_drake.simulation import simulate
from ffsat_drake.trajectory import arm_reach

HERE = Path(__file__).parent
#: scenario id -> its noise class's name.
SCENARIOS = {90: "none (Table 1's 0)", 94: "Table 1's 4", 97: "Table 1's 7",
             98: "Table 1's 7 + star tracker and gyro"}  # fmt: skip
#: (scenario, window [s], excitation [rad], seeds) in the order measured: the noiseless one
#: once (every seed is the same run), scenario 4's noise at the issue's 10 s and 0.05 rad over
#: 20 seeds (the issue's criteria), then fewer seeds (machine time) for the shorter windows,
#: base sensing and torque noise alone.
PLAN = ((90, 2.0, 0.05, 1), (90, 5.0, 0.05, 1), (90, 10.0, 0.05, 1),
        (94, 10.0, 0.05, 20), (94, 2.0, 0.05, 20), (94, 5.0, 0.05, 20), (98, 10.0, 0.05, 5),
        (97, 10.0, 0.05, 3))  # fmt: skip
WINDOWS = (2.0, 5.0, 10.0)
COLUMNS = ["scenario", "window", "excitation", "seed", "mass_error", "com_error_of_reach",
           "inertia_error",
           *[f"estimate_{n}" for n in PARAMETER_NAMES],
           *[f"sigma_{n}" for n in PARAMETER_NAMES]]  # fmt: skip


def central(pi: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(m, c, sorted principal moments about the centre of mass) of π."""
    m, h = pi[0], pi[1:4]
    I_o = np.array([[pi[4], pi[7], pi[8]], [pi[7], pi[5], pi[9]], [pi[8], pi[9], pi[6]]])
    c = h / m
    I_cm = I_o - m * (np.dot(c, c) * np.eye(3) - np.outer(c, c))
    return float(m), c, np.sort(np.linalg.eigvalsh(I_cm))


def errors(estimate: np.ndarray, truth: np.ndarray, reach: float) -> dict[str, float]:
    if not np.all(np.isfinite(estimate)):
        return {"mass_error": math.nan, "com_error_of_reach": math.nan, "inertia_error": math.nan}
    (m, c, moments), (m0, c0, moments0) = central(estimate), central(truth)
    return {
        "mass_error": abs(m - m0) / m0,
        "com_error_of_reach": float(np.linalg.norm(c - c0)) / reach,
        "inertia_error": float(np.max(np.abs(moments - moments0) / moments0)),
    }


def run(scenario, window: float, seed: int, reach: float, excitation: float = 0.05) -> dict:
    s = dataclasses.replace(
        scenario,
        seed=seed,
        duration=window + 0.02,
        trajectory_start=window,
        identification=Momentum(start=0.0, duration=window, excitation=excitation),
        payload=dataclasses.replace(scenario.payload, known=False),
    )
    r = simulate(s)
    estimate, truth = r["payload_estimate"][-1], r["payload_parameters"]
    row = {"scenario": scenario.id, "window": window, "excitation": excitation, "seed": seed}
    row.update(errors(estimate, truth, reach))
    row.update({f"estimate_{n}": x for n, x in zip(PARAMETER_NAMES, estimate, strict=True)})
    sigma = np.sqrt(np.maximum(r["payload_variance"][-1], 0.0))
    row.update({f"sigma_{n}": x for n, x in zip(PARAMETER_NAMES, sigma, strict=True)})
    return row


def _group(row: dict) -> tuple[int, float, float]:
    return int(row["scenario"]), float(row["window"]), float(row["excitation"])


def measure(out: Path) -> None:
    scenarios = load_scenarios(HERE / "scenarios.yaml")
    done = set()
    if out.exists():
        with out.open(encoding="utf-8") as f:
            done = {(*_group(r), int(r["seed"])) for r in csv.DictReader(f)}
    new = not out.exists()
    with out.open("a", encoding="utf-8", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=COLUMNS)
        if new:
            writer.writeheader()
        for sid, window, excitation, seeds in PLAN:
            scenario = scenarios[sid]
            plant = make_robot_plant(scenario)
            frame = scenario.robot.end_effectors[0].frame
            reach = arm_reach(plant, plant.CreateDefaultContext(), frame)[1]
            for k in range(seeds):
                seed = seed_of(scenario, k)
                if (sid, window, excitation, seed) in done:
                    continue
                try:
                    writer.writerow(run(scenario, window, seed, reach, excitation))
                except SingularityError as e:  # not written: a re-run tries it again
                    print(f"scenario {sid}, {window:g} s, {excitation:g} rad, seed {seed}: {e}")
                    continue
                f.flush()
                print(f"scenario {sid}, {window:g} s, {excitation:g} rad, seed {seed}", flush=True)


def interval(x: np.ndarray) -> tuple[float, float]:
    """The mean and the half-width of its 95 % interval (Student's t, n − 1 degrees)."""
    x = x[np.isfinite(x)]
    if len(x) < 2:
        return float(x.mean()) if len(x) else math.nan, math.nan
    return float(x.mean()), float(stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x)))


def _cell(x: np.ndarray, digits: int = 2) -> str:
    mean, half = interval(x)
    return f"{mean:.{digits}e}" + ("" if math.isnan(half) else f" ± {half:.1e}")


def summary(path: Path) -> str:
    """The study's tables (Markdown), from parameters.csv: the errors per group (median; mean
    with its 95 % interval), then every group's mean estimate against the truth."""
    with path.open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    groups = sorted({_group(r) for r in rows})
    by_group = {g: [r for r in rows if _group(r) == g] for g in groups}
    lines = ["| noise | window [s] | excitation [rad] | runs | mass | centre of mass / reach | "
             "principal inertia |", "|---|---|---|---|---|---|---|"]  # fmt: skip
    for (sid, window, excitation), chosen in by_group.items():
        cells = []
        for key in ("mass_error", "com_error_of_reach", "inertia_error"):
            x = np.array([float(r[key]) for r in chosen])
            cells.append(f"{np.nanmedian(x):.2e} ({_cell(x)})")
        lines.append(f"| {SCENARIOS[sid]} | {window:g} | {excitation:g} | {len(chosen)} | "
                     + " | ".join(cells) + " |")  # fmt: skip
    scenarios = load_scenarios(HERE / "scenarios.yaml")
    p = scenarios[94].payload
    truth = payload_parameters(mass=p.mass, inertia=p.inertia, offset=p.offset)
    names = [f"{SCENARIOS[s]}, {w:g} s, {a:g} rad" for s, w, a in groups]
    lines += ["", "| parameter | truth | " + " | ".join(names) + " |",
              "|---|---|" + "---|" * len(groups)]  # fmt: skip
    for i, name in enumerate(PARAMETER_NAMES):
        cells = [_cell(np.array([float(r[f"estimate_{name}"]) for r in by_group[g]]), 3)
                 for g in groups]  # fmt: skip
        lines.append(f"| {name} | {truth[i]:.4g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figure(path: Path, out: Path) -> None:
    """The three errors against the window, per noise class at the issue's 0.05 rad (the mean
    with its 95 % interval; the noiseless run as it is), on log axes."""
    from matplotlib.figure import Figure

    from ffsat_drake.util import save_figure

    with path.open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    fig = Figure(figsize=(11, 3.6))
    axes = fig.subplots(1, 3)
    keys = (("mass_error", "mass, relative"), ("com_error_of_reach", "centre of mass / reach"),
            ("inertia_error", "principal inertia, relative"))  # fmt: skip
    for ax, (key, title) in zip(axes, keys, strict=True):
        for sid, name in SCENARIOS.items():
            points = sorted(
                {_group(r) for r in rows if _group(r)[0] == sid and _group(r)[2] == 0.05}
            )
            if not points:
                continue
            stats_ = [interval(np.array([float(r[key]) for r in rows if _group(r) == g]))
                      for g in points]  # fmt: skip
            windows = [g[1] for g in points]
            means = [m for m, _ in stats_]
            halves = [0.0 if math.isnan(h) else h for _, h in stats_]
            ax.errorbar(windows, means, yerr=halves, marker="o", capsize=3, label=name)
        ax.set_xscale("log")
        ax.set_xticks(WINDOWS, [f"{w:g}" for w in WINDOWS], minor=False)
        ax.set_xticks([], minor=True)
        ax.set_yscale("log")
        ax.set_xlabel("window [s]")
        ax.set_title(title)
        ax.grid(True, which="both", alpha=0.3)
    axes[0].legend(fontsize=8)
    save_figure(fig, out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, help="measure into this CSV (resumes)")
    parser.add_argument("--summary", type=Path, help="print the tables of this CSV")
    parser.add_argument("--figure", nargs=2, type=Path, metavar=("CSV", "PNG"),
                        help="draw the errors against the window")  # fmt: skip
    args = parser.parse_args()
    if args.out:
        measure(args.out)
    if args.summary:
        print(summary(args.summary))
    if args.figure:
        figure(*args.figure)


if __name__ == "__main__":
    main()
