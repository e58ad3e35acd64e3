"""The campaign's report from its rows: ``statistics.csv`` (per scenario, grid point and metric:
count, mean, sample std, standard error and the Student-t 95 % interval of the mean),
``conclusion.md`` (the paper's conclusions, ``analysis.conclusions``) and the figures.

A ``vary`` grid's values are part of every group, so the tables and conclusions hold per varied
point (statistics.csv has a column per varied path), and conclusion.md says what the field does
(``campaigns.grid``). The report also draws ``fig_vary_<path>_<metric>.png`` for each of
:data:`VARY_METRICS`: the mean and its 95 % interval against the first varied path's value, a
line per value of the others.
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
from ffsat_drake.analysis.metrics import METRICS, metrics_of
from ffsat_drake.campaigns import comparison, grid
from ffsat_drake.campaigns.plan import Run, varied_paths
from ffsat_drake.campaigns.store import (
    GRID_COLUMNS,
    MEASURED_STATUSES,
    format_value,
    has_target,
    has_wheels,
    latest_rows,
    with_path_columns,
)
from ffsat_drake.util import is_integer, is_real, save_figure, write_atomically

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
#: The metrics drawn against a varied field (``fig_vary_<path>_<metric>.png``).
VARY_METRICS = ("rms_e_steady", "max_e_steady", "rms_u")
#: Of those, the ones on a log scale (they span decades).
_LOG = {"rms_e_steady", "max_e_steady", "rms_u"}


def statistics_columns(paths: Sequence[str] = ()) -> list[str]:
    """The columns of statistics.csv for a campaign varying ``paths``."""
    return with_path_columns(STATISTICS_COLUMNS, paths)


def vary_figure_name(path: str, metric: str) -> str:
    return f"fig_vary_{path}_{metric}.png"


def _groups(runs: Sequence[Run]) -> dict[tuple, list[Run]]:
    groups: dict[tuple, list[Run]] = {}
    for run in runs:
        groups.setdefault(run.group, []).append(run)
    return groups


def _ok_values(group_runs: Sequence[Run], latest: dict[str, dict], metric: str) -> list[float]:
    return [
        latest[r.key][metric]
        for r in group_runs
        if r.key in latest and latest[r.key]["status"] in MEASURED_STATUSES
    ]


def campaign_statistics(runs: Sequence[Run], rows: Iterable[dict]) -> list[dict]:
    """The statistics.csv rows: per group (scenario, law, scale, kp, kd, varied values) and
    metric, the :func:`statistics.describe` of the measured runs of this campaign (ok, or a
    missed grasp: ``store.MEASURED_STATUSES``; ``failed`` counts every run not ok)."""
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
            **{path: value for path, value in first.varied if path not in STATISTICS_COLUMNS},
            "runs": len(group_runs),
            "ok": statuses.count("ok"),
            "failed": len(statuses) - statuses.count("ok"),
        }
        for metric, (_, unit) in metrics_of(
            wheels=has_wheels(first), target=has_target(first)
        ).items():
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
    per law and grid point (scale, kp, kd, varied values), over the successful runs of each
    scenario; each result also has ``law``, ``scale``, ``kp``, ``kd`` and ``vary`` (path ->
    value)."""
    latest = latest_rows(runs, rows)
    paths = varied_paths(runs)
    by_point: dict[tuple, dict[int, list[Run]]] = {}
    for run in runs:
        by_point.setdefault(run.group[1:], {}).setdefault(run.scenario.id, []).append(run)
    found = []
    for point, by_id in by_point.items():
        values = {i: _ok_values(group, latest, metric) for i, group in by_id.items()}
        law, scale, kp, kd, *varied = point
        for c in compare(values, metric=metric):
            found.append({**c, "law": law, "scale": scale, "kp": kp, "kd": kd,
                          "vary": dict(zip(paths, varied, strict=True))})  # fmt: skip
    return found


def _vary_label(vary: dict) -> str:
    return ", ".join(f"{path} = {format_value(value)}" for path, value in vary.items())


def _by_vary_point(runs: Sequence[Run]) -> dict[str, list[Run]]:
    """The runs per point of the ``vary`` grid, by its label ("" without a grid)."""
    points: dict[str, list[Run]] = {}
    for run in runs:
        points.setdefault(_vary_label(dict(run.varied)), []).append(run)
    return points


def write_conclusion(out: Path, runs: Sequence[Run], rows: Iterable[dict]) -> str:
    """Writes conclusion.md; returns the statements (one per line)."""
    rows = list(rows)
    found = conclusions(runs, rows)
    durations = sorted({run.scenario.duration for run in runs})
    fractions = sorted({run.scenario.steady_fraction for run in runs})
    note = transient_note(durations[0] * fractions[0])
    paths = varied_paths(runs)
    lines = _statements(found, runs, paths)
    if paths:  # what the varied field does, before the paper's comparisons at each of its values
        section, statements = grid.grid_markdown(runs, rows)
        lines = statements + lines
    text = [
        "# Conclusion",
        "",
        *[f"- {line}" for line in lines],
        "",
        *_method(durations, fractions),
    ]
    if note:
        text += [note, ""]
        lines.append(note)
    if found:
        text += [*_comparison_table(found, paths), ""]
    if paths:
        text += [section, ""]
    laws_text, laws_lines = _laws_compared(runs, rows)
    text += laws_text
    lines += laws_lines
    write_atomically(out / CONCLUSION_FILE, lambda f: f.write("\n".join(text)), mode="w")
    return "\n".join(lines)


def _statements(found: list[dict], runs: Sequence[Run], paths: Sequence[str]) -> list[str]:
    """One statement per conclusion found (where it holds, when the runs have several points),
    or why there is none."""
    if found:
        several_points = len({run.group[1:] for run in runs}) > 1
        return [
            statement(
                c,
                where=", ".join(
                    [f"{c['law']}, scale {c['scale']:g}, Kp {c['kp']}, Kd {c['kd']}"]
                    + ([_vary_label(c["vary"])] if paths else [])
                )
                if several_points
                else "",
            )
            for c in found
        ]
    if paths:  # a study of one field: its own section says what it does
        return []
    return [
        "No conclusion: the paper's comparisons need scenarios 4-6 against 7-8 (or 8 against "
        "7, or 5-6 against 4) with at least one successful run per side."
    ]


def _method(durations: Sequence[float], fractions: Sequence[float]) -> list[str]:
    """The Method section: the metric, the statistics, and what the paper says."""
    return [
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


def _comparison_table(found: list[dict], paths: Sequence[str]) -> list[str]:
    """The comparisons found as a Markdown table, a column per varied path."""
    return [
        "| comparison | law | scale | Kp | Kd | "
        + "".join(f"{path} | " for path in paths)
        + "A | B | gmean A [m] | gmean B [m] | ratio | 95 % CI | p |",
        "|---|---|---|---|---|" + "---|" * len(paths) + "---|---|---|---|---|---|---|",
    ] + [
        f"| {c['name']} | {c['law']} | {c['scale']:g} | {c['kp']} | {c['kd']} | "
        + "".join(f"{format_value(value)} | " for value in c["vary"].values())
        + f"{ids_label(c['a'])} | "
        f"{ids_label(c['b'])} | {c['gmean_a']:.4g} | {c['gmean_b']:.4g} | {c['ratio']:.4g} | "
        f"{c['ci_low']:.4g}-{c['ci_high']:.4g} | {c.get('p_value', math.nan):.2g} |"
        for c in found
    ]


def _laws_compared(runs: Sequence[Run], rows: Sequence[dict]) -> tuple[list[str], list[str]]:
    """With several laws, per point of a vary grid (pooling its points would mix their errors):
    the laws' section and one statement per noise class (its best law)."""
    text, lines = [], []
    laws = comparison.laws_of(runs)
    if len(laws) <= 1:
        return text, lines
    for label, subset in _by_vary_point(runs).items():
        ranking = comparison.rank_by_noise_class(subset, rows)
        section = comparison.comparison_markdown(comparison.law_table(subset, rows), ranking, laws)
        if label:
            title = "## The control laws compared"
            section = section.replace(title, f"{title} at {label}", 1)
        text.append(section)
        lines += [
            f"{label + ': ' if label else ''}{r['noise_class']}: {r['best']} tracks best "
            f"({r['gmeans'][r['best']][0]:.3g} m steady RMS |e|)"
            for r in ranking
        ]
    return text, lines


def _group_label(run: Run, varying: Sequence[str]) -> str:
    parts = [f"{run.scenario.id}"]
    for name in varying:
        value = run.point[name]
        if name == "law":
            parts.append(value)
        elif name == "scale":
            parts.append(f"×{value:g}")
        elif name in ("kp", "kd"):
            parts.append(f"{name.capitalize()} {value}")
        else:
            parts.append(f"{name} {format_value(value)}")
    return "\n".join(parts)


def varying(runs: Sequence[Run]) -> list[str]:
    """The grid labels (``Run.point``'s keys: law, scale, kp, kd, varied paths) that take more
    than one value in ``runs``."""
    names = ["law", "scale", "kp", "kd", *varied_paths(runs)]
    return [name for name in names if len({r.point[name] for r in runs}) > 1]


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
    points_vary = len({r.varied for r in runs}) > 1
    lines: dict[tuple, dict[float, list[float]]] = {}
    for group, group_runs in _groups(runs).items():
        scenario_id, law, scale, kp, kd, *_ = group
        values = [v for v in _ok_values(group_runs, latest, "rms_e_steady") if v > 0]
        if values:
            line = (scenario_id, law, kp, kd, group_runs[0].varied)
            lines.setdefault(line, {})[scale] = values
    if not lines:
        return None
    fig = Figure(figsize=(6.4, 4.8))
    ax = fig.subplots()
    for (scenario_id, law, kp, kd, varied), points in lines.items():
        xs = sorted(x for x in points if x > 0)
        centre, low, high = [], [], []
        for x in xs:  # one value: a point without a bar
            g, g_low, g_high = statistics.geometric_interval(points[x])
            centre.append(g)
            low.append(g_low if len(points[x]) > 1 else g)
            high.append(g_high if len(points[x]) > 1 else g)
        centre, low, high = map(np.array, (centre, low, high))
        label = f"scenario {scenario_id}" + (f", {law}, Kp {kp}, Kd {kd}" if gains_vary else "")
        label += f", {_vary_label(dict(varied))}" if points_vary else ""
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


def statistics_table(
    table: Sequence[dict], metric: str = "rms_e_steady", *, paths: Sequence[str] = ()
) -> str:
    """The statistics of ``metric`` as a Markdown table (the sweep prints it), with a column
    per varied path."""
    rows = [r for r in table if r["metric"] == metric]
    lines = [
        "| scenario | law | scale | kp | kd | " + "".join(f"{p} | " for p in paths)
        + f"ok/runs | mean {metric} [m] | std | 95 % CI of the mean |",
        "|---|---|---|---|---|" + "---|" * len(paths) + "---|---|---|---|",
    ]  # fmt: skip
    for r in rows:
        ci = f"{r['ci_low']:.3e} - {r['ci_high']:.3e}" if r["count"] > 1 else "-"
        lines.append(
            f"| {r['scenario']} | {r['law']} | {r['scale']:g} | {r['kp']} | {r['kd']} | "
            + "".join(f"{format_value(r[p])} | " for p in paths)
            + f"{r['ok']}/{r['runs']} "
            f"| {r['mean']:.3e} | {r['std']:.2e} | {ci} |"
        )
    return "\n".join(lines)


def plot_vary_metric(
    table: Sequence[dict], paths: Sequence[str], metric: str, out: Path
) -> Path | None:
    """Mean and 95 % interval of ``metric`` (statistics.csv's, ``statistics.describe``) against
    the value of the first varied path, one line per scenario (and law, scale, Kp, Kd where the
    campaign has several) and value of every other varied path. A numeric field is on a
    numeric axis (log if its values are positive and span two decades), any other at its
    values in grid order. None if nothing succeeded."""
    from matplotlib.figure import Figure

    path, others = paths[0], list(paths[1:])
    values = list(dict.fromkeys(r[path] for r in table))  # the grid's order
    numeric = all(is_real(v) for v in values)
    at = {v: float(v) if numeric else i for i, v in enumerate(values)}
    rows = [r for r in table if r["metric"] == metric and r["count"] > 0]
    if not rows:
        return None
    keys = ("scenario", "law", "scale", "kp", "kd", *others)
    shown = [k for k in keys[1:] if len({r[k] for r in table}) > 1 or k in others]
    lines: dict[tuple, list[dict]] = {}
    for r in rows:
        lines.setdefault(tuple(r[k] for k in keys), []).append(r)
    fig = Figure(figsize=(6.4, 4.8))
    ax = fig.subplots()
    for key, points in lines.items():
        points.sort(key=lambda r: at[r[path]])
        mean = [r["mean"] for r in points]
        low = [r["mean"] - r["ci_low"] if r["count"] > 1 else 0.0 for r in points]
        high = [r["ci_high"] - r["mean"] if r["count"] > 1 else 0.0 for r in points]
        label = f"scenario {key[0]}" + "".join(f", {k} {format_value(points[0][k])}" for k in shown)
        xs = [at[r[path]] for r in points]
        ax.errorbar(xs, mean, yerr=[low, high], marker="o", capsize=3, label=label)
    if not numeric:
        ax.set_xticks(range(len(values)), [format_value(v) for v in values])
        ax.set_xlim(-0.5, len(values) - 0.5)
    elif min(at.values()) > 0 and max(at.values()) >= 100 * min(at.values()):
        ax.set_xscale("log")
    elif all(is_integer(v) for v in values):  # a delay, a resolution: ticks at the values
        ax.set_xticks(sorted(at.values()), [str(v) for v in sorted(values)])
    if metric in _LOG and all(r["mean"] > 0 for r in rows):
        ax.set_yscale("log")
    description, unit = METRICS[metric]
    ax.set(xlabel=path, ylabel=f"{metric} [{unit}] (mean, 95 % CI)",
           title=f"{description} against {path}")  # fmt: skip
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return save_figure(fig, out)


def write_outputs(out: Path, runs: Sequence[Run], rows: Sequence[dict], *, figures: bool) -> dict:
    """statistics.csv, conclusion.md and the figures from the rows so far. The laws' figures
    (``fig_laws_*``) pool each law's runs of a scenario, so a vary grid draws its own instead."""
    table = campaign_statistics(runs, rows)
    paths = varied_paths(runs)
    _write_csv(out / STATISTICS_FILE, statistics_columns(paths), table)
    conclusion = write_conclusion(out, runs, rows)
    if figures:
        plot_distribution(runs, rows, out / DISTRIBUTION_FIGURE)
        plot_error_vs_noise(runs, rows, out / NOISE_FIGURE)
        laws = comparison.laws_of(runs)
        if len(laws) > 1 and not paths:
            law_table = comparison.law_table(runs, rows)
            for metric in comparison.COMPARED:
                path = out / comparison.figure_name(metric)
                comparison.plot_law_metric(law_table, laws, metric, path)
        if paths:
            for metric in VARY_METRICS:
                plot_vary_metric(table, paths, metric, out / vary_figure_name(paths[0], metric))
    return {"statistics": table, "conclusion": conclusion}
