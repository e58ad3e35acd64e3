"""Comparing the noise compensations (``estimators``) over seeded runs: per scenario and
compensation, the deviation from the ideal noiseless run, its noise part and the torque noise,
as geometric means with paired ratios against no compensation.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from pathlib import Path

import numpy as np

from ffsat_drake.analysis import statistics
from ffsat_drake.analysis.metrics import deviation
from ffsat_drake.config import COMPENSATIONS
from ffsat_drake.results import scenario_of
from ffsat_drake.util import save_figure


def _compensation_name(data: dict) -> str:
    """The command-line name of a compensation in plain data (``config.scenario_to_dict``)."""
    tag = data.get("_tag", "!NoCompensation")[1:]
    return next(name for name, kind in COMPENSATIONS.items() if kind.__name__ == tag)


def run_record(results: Mapping[str, np.ndarray]) -> dict:
    """The parts of one run's results (``simulation.simulate``, or a saved ``.npz``) that a
    comparison needs: scenario id, seed, compensation, noise bounds, steady fraction (from
    ``meta``), t, e, u_cmd."""
    s = scenario_of(results)
    noise = s["noise"]
    return {
        "scenario": s["id"],
        "seed": s["seed"],
        "compensation": _compensation_name(s["compensation"]),
        "delta": (noise["delta_q"], noise["delta_v"], noise["delta_u"]),
        "steady_fraction": s["steady_fraction"],
        "t": results["t"],
        "e": results["e"],
        "u_cmd": results["u_cmd"],
    }


def _steady_rms(run: dict, reference: dict, key: str) -> float:
    try:
        return deviation(run, reference, steady_fraction=reference["steady_fraction"], key=key)
    except ValueError as e:
        raise ValueError(
            f"scenario {run['scenario']} seed {run['seed']} ({run['compensation']}): {e}"
        ) from None


def compare(runs: Iterable[dict], references: Mapping[str, dict]) -> list[dict]:
    """Per scenario and compensation, over the seeds (:func:`run_record` values):

    - ``deviation``: RMS over the steady window of e − e_ref, e_ref the noiseless run without
      compensation (``references["none"]``): the noise's effect plus the compensation's own
      distortion (lag), without the start-up transient every run shares;
    - ``noise_part``: the same against the noiseless run with the same compensation
      (``references[name]``): the noise's effect alone;
    - ``torque``: RMS of u_cmd − u_cmd of that same-compensation reference: the noise in the
      commanded torque (actuator chatter);
    - for each, the geometric mean over the seeds (``*_gmean``) and, against ``"none"`` on the
      same seeds (same noise streams: the compensations are not random), the geometric mean of
      the per-seed ratios with its Student-t 95 % interval (``*_ratio``, ``*_ratio_low``,
      ``*_ratio_high``).

    Rows sorted by scenario, then in the order of COMPENSATIONS."""
    values: dict[tuple[int, str], dict[int, dict]] = {}
    delta = {}
    for run in runs:
        name = run["compensation"]
        values.setdefault((run["scenario"], name), {})[run["seed"]] = {
            "deviation": _steady_rms(run, references["none"], "e"),
            "noise_part": _steady_rms(run, references[name], "e"),
            "torque": _steady_rms(run, references[name], "u_cmd"),
        }
        delta[run["scenario"]] = run["delta"]
    rows = []
    order = {name: i for i, name in enumerate(COMPENSATIONS)}
    for scenario, name in sorted(values, key=lambda k: (k[0], order.get(k[1], 99))):
        by_seed = values[(scenario, name)]
        baseline = values.get((scenario, "none"), {})
        row = {"scenario": scenario, "compensation": name, "seeds": len(by_seed)}
        row["delta_q"], row["delta_v"], row["delta_u"] = delta[scenario]
        for metric in ("deviation", "noise_part", "torque"):
            row[f"{metric}_gmean"] = statistics.geometric_mean(
                [v[metric] for v in by_seed.values()]
            )
            common = [seed for seed in by_seed if seed in baseline]
            ratios = [
                by_seed[seed][metric] / baseline[seed][metric]
                for seed in common
                if by_seed[seed][metric] > 0 and baseline[seed][metric] > 0
            ]
            (row[f"{metric}_ratio"], row[f"{metric}_ratio_low"],
             row[f"{metric}_ratio_high"]) = statistics.geometric_interval(ratios)  # fmt: skip
        rows.append(row)
    return rows


def comparison_markdown(rows: Iterable[dict]) -> str:
    """The :func:`compare` rows as a Markdown table: per scenario and compensation, the
    geometric means of the deviation, its noise part and the torque noise, with the ratios to
    no compensation (95 % interval, paired over the seeds)."""

    def ratio(row, metric):
        r = row[f"{metric}_ratio"]
        if row["compensation"] == "none" or not math.isfinite(r):
            return "–"
        low, high = row[f"{metric}_ratio_low"], row[f"{metric}_ratio_high"]
        interval = f" ({low:.3g}–{high:.3g})" if math.isfinite(low) else ""
        return f"{r:.3g}{interval}"

    lines = [
        "| scenario | δ0, δ1, δu | compensation | seeds | deviation [m] | × none | noise part [m] "
        "| × none | torque noise [N·m] | × none |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['delta_q']:g}, {r['delta_v']:g}, {r['delta_u']:g} "
            f"| {r['compensation']} | {r['seeds']} | {r['deviation_gmean']:.2e} "
            f"| {ratio(r, 'deviation')} | {r['noise_part_gmean']:.2e} | {ratio(r, 'noise_part')} "
            f"| {r['torque_gmean']:.2e} | {ratio(r, 'torque')} |"
        )
    return "\n".join(lines)


def plot_comparison(rows: Iterable[dict], path: str | Path, *, title: str = "") -> Path:
    """Bars of the :func:`compare` rows per scenario and compensation (geometric means, log
    scale): the steady-window deviation from the ideal noiseless run (left) and the noise in
    the commanded torque (right). Saved as PNG at ``path``."""
    from matplotlib.figure import Figure

    rows = list(rows)
    scenarios = sorted({r["scenario"] for r in rows})
    names = [n for n in COMPENSATIONS if any(r["compensation"] == n for r in rows)]
    fig = Figure(figsize=(12, 4.5))
    axes = fig.subplots(1, 2)
    width = 0.8 / max(len(names), 1)
    for ax, metric, label in (
        (axes[0], "deviation", "steady RMS |e − e_noiseless| [m]"),
        (axes[1], "torque", "steady RMS |u_cmd − u_cmd,noiseless| [N·m]"),
    ):
        for j, name in enumerate(names):
            by_id = {r["scenario"]: r for r in rows if r["compensation"] == name}
            x = [i + (j - (len(names) - 1) / 2) * width for i in range(len(scenarios))]
            heights = [by_id[s][f"{metric}_gmean"] if s in by_id else np.nan for s in scenarios]
            ax.bar(x, heights, width, label=name)
        ax.set_xticks(range(len(scenarios)), [str(s) for s in scenarios])
        ax.set_yscale("log")
        ax.set(xlabel="scenario (Table 1)", ylabel=label)
        ax.grid(True, which="both", axis="y", alpha=0.3)
    axes[0].legend(title="compensation")
    seeds = sorted({r["seeds"] for r in rows})
    fig.suptitle(title or f"Noise compensation, geometric means over {seeds[-1]} seed(s)")
    return save_figure(fig, Path(path))
