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

    python studies/disturbances/encoders_vs_table1.py ENCODERS_DIR LAWS_DIR
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ffsat_drake.analysis.statistics import ratio_of_geometric_means
from ffsat_drake.campaigns.store import CAMPAIGN_FILE, read_campaign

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
        match = first_match(rows, s)
        lines.append(
            f"- differentiated rates match scenario {s} from {match['bits']:g} bits per revolution"
            if match
            else f"- differentiated rates do not match scenario {s} at any resolution studied"
        )
    return "\n".join(lines)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("encoders", type=Path, help="the encoder study's --out folder")
    parser.add_argument("laws", type=Path, help="the laws' comparison campaign's --out folder")
    args = parser.parse_args(argv)
    for folder in (args.encoders, args.laws):
        if not (folder / CAMPAIGN_FILE).is_file():
            parser.error(f"{folder}: no {CAMPAIGN_FILE} there")
    references = {s: reference_errors(args.laws, s) for s in REFERENCES}
    print(markdown(comparison(encoder_errors(args.encoders), references), references))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
