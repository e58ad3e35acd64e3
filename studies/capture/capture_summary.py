"""The capture study's tables and figure from its campaign folder (``campaign.csv``, the
scenarios of ``scenarios.yaml`` beside it): per scenario (a tumble rate and a noise class),

- the success rate: the runs whose weld held (``captured``) of every run, with its Wilson 95 %
  interval (``statistics.wilson_interval``); a missed run counts as a failure, and so does a run
  that failed (a singularity, a crash: ``failed`` says how many);
- the capture time and the capture speed (|v_EH| at the switch) over the captured runs: mean and
  Student-t 95 % interval (``statistics.describe``);
- for the runs that missed, their error (how near they came).

A campaign's noise scales (``scale_noise``) are told apart: each (scenario, scale) is a row.

    python studies/capture/capture_summary.py FOLDER [--figure F.png]

prints the tables (markdown; ``summary.md`` in the shipped folder is this output) and with
``--figure`` draws the success rate and the capture time against the tumble rate per class (or
against the noise scale, for a folder of one rate).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from ffsat_drake.analysis.statistics import describe, wilson_interval
from ffsat_drake.campaigns.plan import load_campaign
from ffsat_drake.campaigns.store import CAMPAIGN_FILE, read_campaign
from ffsat_drake.capture import MISSED
from ffsat_drake.config import load_scenarios
from ffsat_drake.util import save_figure

SCENARIOS_FILE = "scenarios.yaml"


def _rate_and_class(scenario) -> tuple[float, str]:
    """(|ω| [deg/s], the noise class: the description after "<rate> deg/s, ")."""
    rate = float(np.degrees(np.linalg.norm(scenario.target.angular_velocity)))
    return round(rate, 6), scenario.description.split(" deg/s, ", 1)[1]


def summary(folder: Path) -> list[dict]:
    """One dict per scenario and noise scale of the folder's rows, in that order:
    ``scenario``, ``scale`` (``scale_noise``'s), ``rate``, ``noise`` (the class, and the scale
    if not 1), ``runs``, ``captured``, ``missed``, ``failed`` (neither ok nor missed),
    ``success`` (rate) with ``success_low``/``success_high`` (Wilson 95 %), ``capture_time`` and
    ``capture_speed`` (``describe`` of the captured runs) and ``errors`` (the missed runs')."""
    campaign = folder / "campaign.yaml"  # its scenarios file; scenarios.yaml beside it if none
    config = load_campaign(campaign).config if campaign.exists() else folder / SCENARIOS_FILE
    scenarios = load_scenarios(config)
    latest = {row["run_key"]: row for row in read_campaign(folder / CAMPAIGN_FILE, columns=None)}
    groups: dict[tuple[int, float], list[dict]] = {}
    for row in latest.values():
        groups.setdefault((int(row["scenario"]), float(row["scale"])), []).append(row)
    out = []
    for sid, scale in sorted(groups):
        rows = groups[sid, scale]
        held = [r for r in rows if r["status"] == "ok" and float(r["captured"]) == 1.0]
        missed = [r for r in rows if r["status"] == MISSED]
        rate, noise = _rate_and_class(scenarios[sid])
        if scale != 1.0:
            noise += f", the joints' noise ×{scale:g}"
        low, high = wilson_interval(len(held), len(rows))
        out.append({
            "scenario": sid,
            "scale": scale,
            "rate": rate,
            "noise": noise,
            "runs": len(rows),
            "captured": len(held),
            "missed": len(missed),
            "failed": sum(r["status"] not in ("ok", MISSED) for r in rows),
            "success": len(held) / len(rows),
            "success_low": low,
            "success_high": high,
            "capture_time": describe(float(r["capture_time"]) for r in held),
            "capture_speed": describe(float(r["capture_speed"]) for r in held),
            "errors": sorted(r["error"] for r in rows if r["status"] != "ok"),
        })  # fmt: skip
    return out


def _interval(d: dict, scale: float = 1.0, digits: int = 3) -> str:
    if d["count"] == 0:
        return "–"
    mean = f"{d['mean'] * scale:.{digits}g}"
    if not np.isfinite(d["ci_low"]):
        return mean
    return f"{mean} [{d['ci_low'] * scale:.{digits}g}, {d['ci_high'] * scale:.{digits}g}]"


def tables(rows: list[dict]) -> str:
    """The markdown the page shows: success by class and rate, then every scenario's row, then
    the misses' errors (if any)."""
    rates = sorted({r["rate"] for r in rows})
    classes = list(dict.fromkeys(r["noise"] for r in rows))
    cell = {(r["noise"], r["rate"]): r for r in rows}
    lines = ["| noise | " + " | ".join(f"{rate:g} °/s" for rate in rates) + " |"]
    lines.append("|---|" + "---|" * len(rates))
    for noise in classes:
        cells = []
        for rate in rates:
            r = cell.get((noise, rate))
            cells.append(
                "–"
                if r is None
                else f"{r['captured']}/{r['runs']} ({r['success_low']:.2f}–{r['success_high']:.2f})"
            )
        lines.append(f"| {noise} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "| scenario | tumble [°/s] | noise | runs | captured | missed | failed | capture time [s] "
        "| capture speed [mm/s] |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['rate']:g} | {r['noise']} | {r['runs']} | {r['captured']} "
            f"| {r['missed']} | {r['failed']} | {_interval(r['capture_time'])} "
            f"| {_interval(r['capture_speed'], 1e3)} |"
        )
    errors = [
        (r["scenario"] if r["scale"] == 1.0 else f"{r['scenario']} (×{r['scale']:g})", e)
        for r in rows
        for e in r["errors"]
    ]
    if errors:
        lines += ["", "Runs not captured:", ""]
        lines += [f"- scenario {label}: {error}" for label, error in errors]
    return "\n".join(lines) + "\n"


def figure(rows: list[dict], path: Path) -> None:
    """The success rate (Wilson 95 %) and the capture time (mean, 95 %) against the tumble
    rate per noise class, or against the noise scale if the rows have one rate only."""
    import matplotlib.pyplot as plt

    by_scale = len({r["rate"] for r in rows}) == 1
    key, label = ("scale", "the joints' noise × scenario 4's") if by_scale else ("rate", None)
    fig, (ax_rate, ax_time) = plt.subplots(1, 2, figsize=(10, 4))
    classes = [None] if by_scale else list(dict.fromkeys(r["noise"] for r in rows))
    for k, noise in enumerate(classes):
        mine = [r for r in rows if noise is None or r["noise"] == noise]
        x = np.array([r[key] for r in mine], dtype=float)
        x = x if by_scale else x + 0.12 * (k - (len(classes) - 1) / 2)
        p = np.array([r["success"] for r in mine])
        low = p - np.array([r["success_low"] for r in mine])
        high = np.array([r["success_high"] for r in mine]) - p
        ax_rate.errorbar(x, p, yerr=[low, high], marker="o", capsize=3, label=noise)
        t = [r["capture_time"] for r in mine]
        mean = np.array([d["mean"] for d in t])
        half = np.array([d["ci_high"] - d["mean"] if d["count"] > 1 else 0.0 for d in t])
        ax_time.errorbar(x, mean, yerr=half, marker="o", capsize=3, label=noise)
    xlabel = f"{label} (at {rows[0]['rate']:g} °/s)" if by_scale else "tumble rate [°/s]"
    ax_rate.set(xlabel=xlabel, ylabel="captured (Wilson 95 %)", ylim=(0, 1.05))
    ax_time.set(xlabel=xlabel, ylabel="capture time [s] (mean, 95 %)")
    if not by_scale:
        ax_rate.legend(fontsize=7, loc="lower left")
    for ax in (ax_rate, ax_time):
        ax.grid(alpha=0.3)
    save_figure(fig, path)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument("--figure", type=Path)
    args = parser.parse_args(argv)
    rows = summary(args.folder)
    print(tables(rows), end="")
    if args.figure:
        figure(rows, args.figure)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
