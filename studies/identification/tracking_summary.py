"""The tracking campaign's table and figure (``tracking/campaign.csv``): per payload mass and
``payload.known``, the runs that tracked the 100 s and the steady error (mean with its 95 %
interval over the seeds) with the singularity margin, the runs that stopped and when (from
their error message), and the identified model's steady error over the known one's (each seed
against its twin: the same noise), for the identified and the unknown object.

    python studies/identification/tracking_summary.py studies/identification/tracking \\
        --figure studies/identification/tracking/fig_tracking.png
"""

from __future__ import annotations

import argparse
import csv
import math
import re
from pathlib import Path

import numpy as np
from scipy import stats

STOP = re.compile(r"at t = ([0-9.]+) s")


def interval(x) -> tuple[float, float]:
    """The mean and the half-width of its 95 % interval (Student's t, n − 1 degrees)."""
    x = np.asarray(x, dtype=float)
    if len(x) < 2:
        return (float(x.mean()) if len(x) else math.nan), math.nan
    return float(x.mean()), float(stats.t.ppf(0.975, len(x) - 1) * x.std(ddof=1) / np.sqrt(len(x)))


def _cell(x, fmt: str = ".3g") -> str:
    mean, half = interval(x)
    if math.isnan(mean):
        return ""
    return f"{mean:{fmt}}" + ("" if math.isnan(half) else f" ± {half:.2g}")


def read(folder: Path) -> list[dict]:
    with (folder / "campaign.csv").open(encoding="utf-8") as f:
        return list(csv.DictReader(f))


def table(rows: list[dict]) -> str:
    lines = ["| payload [kg] | known | runs | tracked 100 s | steady RMS \\|e\\| [m] | "
             "min σ_min(J*) [m/rad] | stopped at [s] | ÷ known (per seed) |",
             "|---|---|---|---|---|---|---|---|"]  # fmt: skip
    masses = sorted({float(r["payload.mass"]) for r in rows})
    for mass in masses:
        by_known = {}
        for known in ("True", "identified", "False"):
            chosen = [r for r in rows if float(r["payload.mass"]) == mass
                      and r["payload.known"] == known]  # fmt: skip
            by_known[known] = {int(r["seed"]): r for r in chosen}
            ok = [r for r in chosen if r["status"] == "ok"]
            stops = [float(m.group(1)) for r in chosen if (m := STOP.search(r["error"] or ""))]
            ratio = ""
            if known != "True":
                pairs = [(r, by_known["True"].get(seed)) for seed, r in by_known[known].items()]
                ratios = [float(a["rms_e_steady"]) / float(b["rms_e_steady"]) for a, b in pairs
                          if b and a["status"] == b["status"] == "ok"]  # fmt: skip
                ratio = _cell(ratios)
            lines.append(
                f"| {mass:g} | {known.lower()} | {len(chosen)} | {len(ok)} | "
                f"{_cell([float(r['rms_e_steady']) for r in ok], '.3e')} | "
                f"{_cell([float(r['min_gjm_sigma']) for r in ok])} | {_cell(stops, '.4g')} | "
                f"{ratio} |"
            )
    return "\n".join(lines)


def figure(rows: list[dict], out: Path) -> None:
    """Per seed: the steady error of the runs that tracked (known against identified), and
    the stop times of those that did not."""
    from matplotlib.figure import Figure

    from ffsat_drake.util import save_figure

    fig = Figure(figsize=(10, 3.8))
    left, right = fig.subplots(1, 2)
    for known, marker in (("True", "o"), ("identified", "x"), ("False", "s")):
        ok = [r for r in rows if r["payload.known"] == known and r["status"] == "ok"]
        left.plot([int(r["seed_index"]) for r in ok], [float(r["rms_e_steady"]) for r in ok],
                  marker, label=f"known: {known.lower()}")  # fmt: skip
        stopped = [r for r in rows if r["payload.known"] == known and STOP.search(r["error"] or "")]
        right.plot([int(r["seed_index"]) for r in stopped],
                   [float(STOP.search(r["error"]).group(1)) for r in stopped], marker,
                   label=f"known: {known.lower()}")  # fmt: skip
    left.set(xlabel="seed index", ylabel="steady RMS |e| [m]", title="runs that tracked (0.875 kg)")
    right.set(xlabel="seed index", ylabel="t [s]", title="where the others stopped (8.75 kg)")
    for ax in (left, right):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    save_figure(fig, out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path, help="the campaign's --out folder")
    parser.add_argument("--figure", type=Path, help="draw the figure here")
    args = parser.parse_args()
    rows = read(args.folder)
    print(table(rows))
    if args.figure:
        figure(rows, args.figure)


if __name__ == "__main__":
    main()
