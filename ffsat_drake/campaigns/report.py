"""The campaign's report from its rows: ``statistics.csv`` (per scenario, grid point and metric:
count, mean, sample std, standard error and the Student-t 95 % interval of the mean),
``conclusion.md`` (the paper's conclusions, ``analysis.conclusions``) and the figures.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from ffsat_drake.analysis import statistics
from ffsat_drake.analysis.conclusions import (
    COMPARISONS,
    compare,
    ids_label,
    statement,
    transient_note,
)
from ffsat_drake.analysis.metrics import METRICS
from ffsat_drake.campaigns import comparison
from ffsat_drake.campaigns.plan import Run
from ffsat_drake.campaigns.store import GRID_COLUMNS, format_value, latest_rows
from ffsat_drake.util import save_figure, write_atomically

STATISTICS_FILE, CONCLUSION_FILE = "statistics.csv", "conclusion.md"
DISTRIBUTION_FIGURE, NOISE_FIGURE = "fig_rms_e_steady_distribution.png", "fig_error_vs_noise.png"

#: The columns of statistics.csv (one row per scenario, grid point and metric).
STATISTICS_COLUMNS = [
    "scenario",
    *GRID_COLUMNS,
    "runs",
    "ok",
    "failed",
    "metric",
    "unit",
    "count",
    "mean",
    "std",
    "sem",
    "ci_low",
    "ci_high",
]


def _groups(runs: Sequence[Run]) -> dict[tuple, list[Run]]:
    groups: dict[tuple, list[Run]] = {}
    for run in runs:
        groups.setdefault(run.group, []).append(run)
    return groups


def _ok_values(group_runs: Sequence[Run], latest: dict[str, dict], metric: str) -> list[float]:
    return [
        latest[r.key][metric]
        for r in group_runs
        if r.key in latest and latest[r.key]["status"] == "ok"
    ]


def campaign_statistics(runs: Sequence[Run], rows: Iterable[dict]) -> list[dict]:
    """The statistics.csv rows: per group (scenario, law, scale, kp, kd) and metric, the
    :func:`statistics.describe` of the successful runs of this campaign."""
    latest = latest_rows(runs, rows)
    table = []
    for group_runs in _groups(runs).values():
        first = group_runs[0]
        statuses = [latest[r.key]["status"] for r in group_runs if r.key in latest]
        head = {
            "scenario": first.scenario.id,
            "law": first.law,
            "scale": first.scale,
            "kp": first.kp,
            "kd": first.kd,
            "delta_q": first.scenario.noise.delta_q,
            "delta_v": first.scenario.noise.delta_v,
            "delta_u": first.scenario.noise.delta_u,
            "duration": first.scenario.duration,
            "runs": len(group_runs),
            "ok": statuses.count("ok"),
            "failed": len(statuses) - statuses.count("ok"),
        }
        for metric, (_, unit) in METRICS.items():
            stats = statistics.describe(_ok_values(group_runs, latest, metric))
            table.append({**head, "metric": metric, "unit": unit, **stats})
    return table


def _write_csv(path: Path, columns: Sequence[str], rows: Sequence[dict]) -> None:
    def write(f):
        writer = csv.DictWriter(f, fieldnames=list(columns))
        writer.writeheader()
        for row in rows:
            writer.writerow({key: format_value(row[key]) for key in columns})

    write_atomically(path, write, mode="w")


def conclusions(runs: Sequence[Run], rows: Iterable[dict], *, metric: str = "rms_e_steady"):
    """The paper's comparisons (``analysis.conclusions.compare``) that this campaign can make,
    per law and grid point (scale, kp, kd), over the successful runs of each scenario; each
    result also has ``law``, ``scale``, ``kp``, ``kd``."""
    latest = latest_rows(runs, rows)
    by_point: dict[tuple, dict[int, list[Run]]] = {}
    for run in runs:
        by_point.setdefault(run.group[1:], {}).setdefault(run.scenario.id, []).append(run)
    found = []
    for point, by_id in by_point.items():
        values = {i: _ok_values(group, latest, metric) for i, group in by_id.items()}
        for c in compare(values, metric=metric):
            found.append({**c, "law": point[0], "scale": point[1], "kp": point[2], "kd": point[3]})
    return found


def write_conclusion(out: Path, runs: Sequence[Run], rows: Iterable[dict]) -> str:
    """Writes conclusion.md; returns the statements (one per line)."""
    found = conclusions(runs, rows)
    grid = len({run.group[1:] for run in runs}) > 1
    durations = sorted({run.scenario.duration for run in runs})
    fractions = sorted({run.scenario.steady_fraction for run in runs})
    note = transient_note(durations[0] * fractions[0])
    if found:
        lines = [
            statement(
                c,
                where=f"{c['law']}, scale {c['scale']:g}, Kp {c['kp']}, Kd {c['kd']}"
                if grid
                else "",
            )
            for c in found
        ]
    else:
        lines = [
            "No conclusion: the paper's comparisons need scenarios 4-6 against 7-8 (or 8 against "
            "7, or 5-6 against 4) with at least one successful run per side."
        ]
    text = [
        "# Conclusion",
        "",
        *[f"- {line}" for line in lines],
        "",
        "## Method",
        "",
        f"Metric: `rms_e_steady`, the RMS of |e| in the steady window t >= "
        f"{', '.join(f'{f:g}' for f in fractions)} x duration, duration "
        f"{', '.join(f'{d:g}' for d in durations)} s. For each comparison the successful runs of "
        "the scenarios on each side are pooled; the ratio is that of their geometric means, "
        "exp(mean log a - mean log b), and its 95 % confidence interval is exp of Welch's "
        "unequal-variance t interval of the difference of the mean logs (Welch-Satterthwaite "
        "degrees of freedom). Pooling different scenarios mixes their spreads: the interval is "
        "then wider than a per-scenario comparison's. A scenario with a single successful run "
        "has no interval: its comparison is the point ratio (min A / max B for 'greater', "
        "max / min for 'similar') against a clear factor (3x, 2x).",
        "",
        "What the paper says:",
        "",
        *[f"- {c.source}" for c in COMPARISONS],
        "",
    ]
    if note:
        text += [note, ""]
        lines.append(note)
    if found:
        text += [
            "| comparison | law | scale | Kp | Kd | A | B | gmean A [m] | gmean B [m] | ratio | "
            "95 % CI | p |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        text += [
            f"| {c['name']} | {c['law']} | {c['scale']:g} | {c['kp']} | {c['kd']} | "
            f"{ids_label(c['a'])} | "
            f"{ids_label(c['b'])} | {c['gmean_a']:.4g} | {c['gmean_b']:.4g} | {c['ratio']:.4g} | "
            f"{c['ci_low']:.4g}-{c['ci_high']:.4g} | {c.get('p_value', math.nan):.2g} |"
            for c in found
        ]
        text.append("")
    laws = comparison.laws_of(runs)
    if len(laws) > 1:
        ranking = comparison.rank_by_noise_class(runs, rows)
        text.append(comparison.comparison_markdown(comparison.law_table(runs, rows), ranking, laws))
        lines += [
            f"{r['noise_class']}: {r['best']} tracks best "
            f"({r['gmeans'][r['best']][0]:.3g} m steady RMS |e|)"
            for r in ranking
        ]
    write_atomically(out / CONCLUSION_FILE, lambda f: f.write("\n".join(text)), mode="w")
    return "\n".join(lines)


def _group_label(run: Run, varying: Sequence[str]) -> str:
    parts = [f"{run.scenario.id}"]
    if "law" in varying:
        parts.append(run.law)
    if "scale" in varying:
        parts.append(f"×{run.scale:g}")
    if "kp" in varying:
        parts.append(f"Kp {run.kp}")
    if "kd" in varying:
        parts.append(f"Kd {run.kd}")
    return "\n".join(parts)


def varying(runs: Sequence[Run]) -> list[str]:
    return [
        name for name in ("law", "scale", "kp", "kd") if len({getattr(r, name) for r in runs}) > 1
    ]


def plot_distribution(runs: Sequence[Run], rows: Iterable[dict], path: Path) -> Path | None:
    """Box plot (with the runs as points) of rms_e_steady per scenario and grid point, log
    scale. None if no run succeeded."""
    from matplotlib.figure import Figure  # no pyplot: no global backend or figure state

    latest = latest_rows(runs, rows)
    groups = _groups(runs)
    names = varying(runs)
    data, labels = [], []
    for group_runs in groups.values():
        values = [v for v in _ok_values(group_runs, latest, "rms_e_steady") if v > 0]
        if values:
            data.append(values)
            labels.append(_group_label(group_runs[0], names))
    if not data:
        return None
    fig = Figure(figsize=(max(6.4, 0.55 * len(data) + 2), 4.8))
    ax = fig.subplots()
    ax.boxplot(data, whis=(0, 100), widths=0.6)  # whiskers at min and max: no "outliers"
    rng = np.random.default_rng(0)  # jitter only
    for i, values in enumerate(data, start=1):
        ax.plot(i + rng.uniform(-0.15, 0.15, len(values)), values, ".", color="C1", alpha=0.7)
    ax.set_xticks(range(1, len(data) + 1), labels)
    ax.set_yscale("log")
    durations = sorted({r.scenario.duration for r in runs})
    ax.set(
        xlabel="scenario" + (" / grid point" if names else ""),
        ylabel="steady-window RMS |e| [m]",
        title=f"Steady-window error over {max(len(v) for v in data)} seed(s) per point "
        f"({', '.join(f'{d:g}' for d in durations)} s runs)",
    )
    ax.grid(True, which="both", axis="y", alpha=0.3)
    return save_figure(fig, path)


def plot_error_vs_noise(runs: Sequence[Run], rows: Iterable[dict], path: Path) -> Path | None:
    """Geometric mean of rms_e_steady (95 % CI from the log values) against the noise scale,
    one line per scenario (and gain point), log-log. None without a noise grid."""
    scales = sorted({r.scale for r in runs})
    if len(scales) < 2:
        return None
    from matplotlib.figure import Figure

    latest = latest_rows(runs, rows)
    gains_vary = len({(r.law, r.kp, r.kd) for r in runs}) > 1
    lines: dict[tuple, dict[float, list[float]]] = {}
    for (scenario_id, law, scale, kp, kd), group_runs in _groups(runs).items():
        values = [v for v in _ok_values(group_runs, latest, "rms_e_steady") if v > 0]
        if values:
            lines.setdefault((scenario_id, law, kp, kd), {})[scale] = values
    if not lines:
        return None
    fig = Figure(figsize=(6.4, 4.8))
    ax = fig.subplots()
    for (scenario_id, law, kp, kd), points in lines.items():
        xs = sorted(x for x in points if x > 0)
        centre, low, high = [], [], []
        for x in xs:
            d = statistics.describe(np.log(points[x]))
            centre.append(math.exp(d["mean"]))
            low.append(math.exp(d["ci_low"]) if d["count"] > 1 else centre[-1])
            high.append(math.exp(d["ci_high"]) if d["count"] > 1 else centre[-1])
        centre, low, high = map(np.array, (centre, low, high))
        label = f"scenario {scenario_id}" + (f", {law}, Kp {kp}, Kd {kd}" if gains_vary else "")
        ax.errorbar(
            xs, centre, yerr=[centre - low, high - centre], marker="o", capsize=3, label=label
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set(
        xlabel="noise scale (x Table 1 amplitudes δ0, δ1, δu)",
        ylabel="steady-window RMS |e| [m] (geometric mean, 95 % CI)",
        title="Steady-window error against noise amplitude",
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return save_figure(fig, path)


def statistics_table(table: Sequence[dict], metric: str = "rms_e_steady") -> str:
    rows = [r for r in table if r["metric"] == metric]
    lines = [
        f"| scenario | law | scale | kp | kd | ok/runs | mean {metric} [m] | std | "
        "95 % CI of the mean |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ci = f"{r['ci_low']:.3e} - {r['ci_high']:.3e}" if r["count"] > 1 else "-"
        lines.append(
            f"| {r['scenario']} | {r['law']} | {r['scale']:g} | {r['kp']} | {r['kd']} | "
            f"{r['ok']}/{r['runs']} "
            f"| {r['mean']:.3e} | {r['std']:.2e} | {ci} |"
        )
    return "\n".join(lines)


def write_outputs(out: Path, runs: Sequence[Run], rows: Sequence[dict], *, figures: bool) -> dict:
    """statistics.csv, conclusion.md and the figures from the rows so far."""
    table = campaign_statistics(runs, rows)
    _write_csv(out / STATISTICS_FILE, STATISTICS_COLUMNS, table)
    conclusion = write_conclusion(out, runs, rows)
    if figures:
        plot_distribution(runs, rows, out / DISTRIBUTION_FIGURE)
        plot_error_vs_noise(runs, rows, out / NOISE_FIGURE)
        laws = comparison.laws_of(runs)
        if len(laws) > 1:
            law_table = comparison.law_table(runs, rows)
            for metric in comparison.COMPARED:
                path = out / comparison.figure_name(metric)
                comparison.plot_law_metric(law_table, laws, metric, path)
    return {"statistics": table, "conclusion": conclusion}
