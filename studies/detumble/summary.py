"""The detumbling study's table and figure from its campaign (this folder's ``campaign.csv``):
per scenario, over its seeds, the detumble time (the time after the grasp from which the
stack's rate stays below ``capture.detumble_threshold``; NaN: not by the end), the stack's rate
at the end and at its peak, and the wheels' peaks.

    python studies/detumble/summary.py [FOLDER] [--figure F.png]

prints the table (markdown) and with ``--figure`` draws the final stack rate of every run
against the threshold.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from ffsat_drake.campaigns.store import CAMPAIGN_FILE, read_campaign
from ffsat_drake.config.capture import DEFAULT_DETUMBLE_THRESHOLD
from ffsat_drake.util import save_figure

COLUMNS = {
    "detumble_time": ("detumble time", "s", "{:.2f}"),
    "final_stack_rate": ("final stack rate", "deg/s", "{:.2g}"),
    "peak_base_rate": ("peak base rate", "deg/s", "{:.3g}"),
    "max_wheel_speed": ("peak wheel speed", "rad/s", "{:.3g}"),
    "max_wheel_torque": ("peak wheel torque", "N m", "{:.3g}"),
}


#: Table 1's noise class of each scenario (scenarios.yaml).
NOISE = {90: "none", 91: "small state", 94: "large state", 97: "small torque"}


def _number(cell) -> float:
    """A campaign.csv cell as a float (an empty cell is NaN)."""
    return math.nan if cell in ("", None) else float(cell)


def _cell(values: list[float], form: str) -> str:
    """The values' range ('a' or 'a–b'), and how many are NaN ('never': not detumbled)."""
    finite = [v for v in values if math.isfinite(v)]
    never = len(values) - len(finite)
    if not finite:
        return "never"
    low, high = form.format(min(finite)), form.format(max(finite))
    text = low if low == high else f"{low}–{high}"
    return text + (f" ({never} never)" if never else "")


def table(rows: list[dict]) -> str:
    scenarios = sorted({int(r["scenario"]) for r in rows})
    head = ["scenario", "noise", "runs", *(f"{n} [{u}]" for n, u, _ in COLUMNS.values())]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for s in scenarios:
        mine = [r for r in rows if int(r["scenario"]) == s and r["status"] == "ok"]
        cells = [_cell([_number(r[c]) for r in mine], form) for c, (_, _, form) in COLUMNS.items()]
        lines.append(f"| {s} | {NOISE.get(s, '')} | {len(mine)} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figure(rows: list[dict], path: Path) -> None:
    import matplotlib.pyplot as plt  # noqa: PLC0415 - only for the figure

    scenarios = sorted({int(r["scenario"]) for r in rows})
    fig, ax = plt.subplots(figsize=(6, 3.5))
    for i, s in enumerate(scenarios):
        rates = [_number(r["final_stack_rate"]) for r in rows if int(r["scenario"]) == s]
        ax.scatter(np.full(len(rates), i), rates, color="C0")
    ax.axhline(DEFAULT_DETUMBLE_THRESHOLD, color="C3", linestyle="--", label="threshold 0.01°/s")
    ax.set_xticks(range(len(scenarios)), [str(s) for s in scenarios])
    ax.set_yscale("log")
    ax.set_xlabel("scenario")
    ax.set_ylabel("stack rate at 8 s [deg/s]")
    ax.set_title("The box at 5°/s held, paper_wheels: the stack's rate at the end")
    ax.legend()
    save_figure(fig, path)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", nargs="?", type=Path, default=Path(__file__).parent)
    parser.add_argument("--figure", type=Path)
    args = parser.parse_args(argv)
    rows = read_campaign(args.folder / CAMPAIGN_FILE, columns=None)
    print(table(rows))
    if args.figure:
        figure(rows, args.figure)


if __name__ == "__main__":
    main()
