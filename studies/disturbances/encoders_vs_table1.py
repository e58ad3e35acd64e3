"""The encoder study against the paper's own rate noise: the abstract's "computing angular
velocity from numerical differentiation introduces even greater disturbance", measured. For
each resolution of the encoder study (``encoders.yaml``: rates differentiated from quantised
angles, 12 to 20 bits per revolution), its steady RMS error divided by that of Table 1's
scenario 4 (δ0 = 1e-2 rad, δ1 = 1e-3 rad/s) and of scenario 1 (δ0 = 1e-4, δ1 = 1e-5), the
paper's law in the laws' comparison campaign (its ``io_decoupling`` rows): ratios of geometric
means with Welch's 95 % interval on the logs (``statistics.ratio_of_geometric_means``). The
encoder study also has scenario 7's torque noise (δu = 1e-3, so that its seeds differ), and so
it is divided by scenarios 5 and 2 too: the same two state noises with that torque noise.

Differentiation *matches* a scenario from the coarsest resolution at which, and at every finer
one, the ratio's interval reaches down to 1 or below (not significantly worse).

    python studies/disturbances/encoders_vs_table1.py ENCODERS_DIR LAWS_DIR [--figure F.png]

prints the table (markdown) and with ``--figure`` draws each resolution's geometric mean
against the references' (95 % intervals of the mean log).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from ffsat_drake.analysis.statistics import geometric_interval, ratio_of_geometric_means
from ffsat_drake.campaigns.store import CAMPAIGN_FILE, read_campaign
from ffsat_drake.config import load_scenarios
from ffsat_drake.util import save_figure

TICKS = "joint_sensor.ticks_per_revolution"
#: Table 1's scenarios the encoders are compared with: large and small measured noise, alone
#: (4, 1) and with the encoder study's torque noise δu = 1e-3 (5, 2).
REFERENCES = (4, 1, 5, 2)


def _rows(folder: Path) -> list[dict]:
    """The complete rows of ``folder``'s campaign.csv, whatever its varied columns."""
    return read_campaign(folder / CAMPAIGN_FILE, columns=None)


def reference_errors(laws: Path, scenario: int) -> list[float]:
    """The steady RMS errors [m] of the paper's law's successful runs of ``scenario``."""
    return [
        row["rms_e_steady"]
        for row in _rows(laws)
        if row["law"] == "io_decoupling" and row["scenario"] == scenario and row["status"] == "ok"
    ]


def encoder_errors(encoders: Path) -> dict[int, dict]:
    """Per ticks per revolution (ascending): {"runs", "ok", "errors" (the successful runs'
    steady RMS errors [m])}."""
    out: dict[int, dict] = {}
    for row in _rows(encoders):
        point = out.setdefault(int(row[TICKS]), {"runs": 0, "ok": 0, "errors": []})
        point["runs"] += 1
        if row["status"] == "ok":
            point["ok"] += 1
            point["errors"].append(row["rms_e_steady"])
    return dict(sorted(out.items()))


def comparison(encoders: dict[int, dict], references: dict[int, list[float]]) -> list[dict]:
    """Per resolution: {"ticks", "bits", "runs", "ok", "errors", and per reference scenario s,
    "to_s": the ratio dict, or None with fewer than two successful runs on a side}."""
    out = []
    for ticks, point in encoders.items():
        row = {"ticks": ticks, "bits": math.log2(ticks), **point}
        for s, ref in references.items():
            enough = len(point["errors"]) >= 2 and len(ref) >= 2
            row[f"to_{s}"] = ratio_of_geometric_means(point["errors"], ref) if enough else None
        out.append(row)
    return out


def first_match(rows: list[dict], scenario: int) -> dict | None:
    """The coarsest row from which on every row's ratio to ``scenario`` has an interval
    reaching 1 or below; None if the finest does not."""
    match = None
    for row in reversed(rows):
        ratio = row[f"to_{scenario}"]
        if ratio is None or ratio["ci_low"] > 1.0:
            break
        match = row
    return match


def markdown(rows: list[dict], references: dict[int, list[float]]) -> str:
    head = "| bits | ticks/rev | ok/runs |" + "".join(
        f" ÷ scenario {s} ({len(ref)} runs) |" for s, ref in references.items()
    )
    lines = [head, "|---|---|---|" + "---|" * len(references)]
    for row in rows:
        cells = [f"{row['bits']:g}", str(row["ticks"]), f"{row['ok']}/{row['runs']}"]
        for s in references:
            r = row[f"to_{s}"]
            cells.append(
                "-" if r is None else f"{r['ratio']:.3g} ({r['ci_low']:.3g}-{r['ci_high']:.3g})"
            )
        lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    for s in references:
        match, finest = first_match(rows, s), rows[-1]
        r = finest[f"to_{s}"]
        at_finest = (
            f"; at {finest['bits']:g} bits the ratio is {r['ratio']:.3g} "
            f"({r['ci_low']:.3g}-{r['ci_high']:.3g})"
            if r
            else ""
        )
        lines.append(
            f"- differentiated rates match scenario {s} from {match['bits']:g} bits per revolution"
            f" (not significantly worse){at_finest}"
            if match
            else f"- differentiated rates do not match scenario {s} at any resolution studied"
            f"{at_finest}"
        )
    return "\n".join(lines)


def plot(rows: list[dict], references: dict[int, list[float]], path: Path) -> Path:
    """The encoders' steady error against bits per revolution, each reference a band."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(6.4, 4.4))
    ax = fig.subplots()
    done = [r for r in rows if len(r["errors"]) >= 2]
    g = np.array([geometric_interval(r["errors"]) for r in done]).reshape(-1, 3)
    bits = [r["bits"] for r in done]
    label = "encoders, differentiated rates (scenario 60)"
    ax.errorbar(bits, g[:, 0], yerr=[g[:, 0] - g[:, 1], g[:, 2] - g[:, 0]], marker="o",
                capsize=3, color="k", label=label)  # fmt: skip
    table_1 = load_scenarios()
    for i, (s, ref) in enumerate(references.items()):
        color, n = f"C{i}", table_1[s].noise
        mean, low, high = geometric_interval(ref)
        noise = f"δ0 {n.delta_q:g}, δ1 {n.delta_v:g}" + (f", δu {n.delta_u:g}" if n.delta_u else "")
        ax.axhline(mean, color=color, lw=1, ls="--", label=f"Table 1 scenario {s} ({noise})")
        ax.axhspan(low, high, color=color, alpha=0.2)
    ax.set_yscale("log")
    ax.set(xlabel="encoder resolution [bits per revolution]",
           ylabel="steady RMS |e| [m] (geometric mean, 95 % CI)",
           title="Differentiated encoder rates against Table 1's rate noise")  # fmt: skip
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return save_figure(fig, path)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("encoders", type=Path, help="the encoder study's --out folder")
    parser.add_argument("laws", type=Path, help="the laws' comparison campaign's --out folder")
    parser.add_argument("--figure", type=Path, help="also draw the comparison as this PNG")
    args = parser.parse_args(argv)
    for folder in (args.encoders, args.laws):
        if not (folder / CAMPAIGN_FILE).is_file():
            parser.error(f"{folder}: no {CAMPAIGN_FILE} there")
    references = {s: reference_errors(args.laws, s) for s in REFERENCES}
    rows = comparison(encoder_errors(args.encoders), references)
    print(markdown(rows, references))
    if args.figure:
        plot(rows, references, args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
