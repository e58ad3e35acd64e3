"""The comparison of control laws in one campaign (``sweep --laws ...``): per law and scenario the
metrics that tell the laws apart, with 95 % intervals; per noise class of Table 1, which law
tracks best and by how much; a figure per metric. ``report.write_outputs`` adds it to
``conclusion.md`` when the campaign has more than one law.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path

import numpy as np

from ffsat_drake.analysis import statistics
from ffsat_drake.analysis.metrics import METRICS
from ffsat_drake.campaigns.plan import Run
from ffsat_drake.campaigns.store import latest_rows
from ffsat_drake.util import save_figure

#: Table 1's noise classes (scenario ids): what "robust to a noise class" is judged over.
NOISE_CLASSES = {
    "no noise": (0,),
    "small state noise (δ0 = 1e-4, δ1 = 1e-5; δu 0-1e-2)": (1, 2, 3),
    "large state noise (δ0 = 1e-2, δ1 = 1e-3; δu 0-1e-2)": (4, 5, 6),
    "torque noise only (δu = 1e-3, 1e-2)": (7, 8),
}
#: The metrics compared, in the order of the tables and figures.
COMPARED = (
    "rms_e_steady",
    "max_e_steady",
    "rms_u",
    "max_base_attitude",
    "min_gjm_sigma",
    "tick_time",
)
#: Metrics shown on a log scale (they span decades between laws and noise levels).
_LOG = {"rms_e_steady", "max_e_steady", "rms_u", "tick_time"}


def _values(runs: Sequence[Run], latest: dict, metric: str) -> dict[tuple[str, int], list[float]]:
    """(law, scenario id) -> the metric of its successful runs."""
    out: dict[tuple[str, int], list[float]] = {}
    for run in runs:
        row = latest.get(run.key)
        if row is not None and row["status"] == "ok" and math.isfinite(row[metric]):
            out.setdefault((run.law, run.scenario.id), []).append(row[metric])
    return out


def laws_of(runs: Sequence[Run]) -> list[str]:
    """The campaign's laws, in plan order."""
    return list(dict.fromkeys(run.law for run in runs))


def law_table(runs: Sequence[Run], rows: Iterable[dict]) -> list[dict]:
    """Per metric of :data:`COMPARED`, law and scenario: ``statistics.describe`` of the
    successful runs (mean, 95 % interval of the mean)."""
    latest = latest_rows(runs, rows)
    table = []
    for metric in COMPARED:
        for (law, scenario), values in _values(runs, latest, metric).items():
            table.append({"metric": metric, "law": law, "scenario": scenario,
                          **statistics.describe(values)})  # fmt: skip
    return table


def _gmean_interval(values: Sequence[float]) -> tuple[float, float, float]:
    """The geometric interval, one value's a single point (the table shows it so)."""
    centre, low, high = statistics.geometric_interval(values)
    return (centre, centre, centre) if len(values) < 2 else (centre, low, high)


def rank_by_noise_class(
    runs: Sequence[Run], rows: Iterable[dict], *, metric: str = "rms_e_steady"
) -> list[dict]:
    """Per noise class (:data:`NOISE_CLASSES`) present in the campaign: every law's geometric
    mean of ``metric`` over the class's successful runs (pooled over its scenarios) with its
    95 % interval, the best (smallest) law, each other law's ratio to the best with Welch's
    interval on the log values (``statistics.ratio_of_geometric_means``), and ``growth``: each
    law's geometric mean over that of its own noiseless runs (scenario 0), how much the noise
    class degrades it."""
    values = _values(runs, latest_rows(runs, rows), metric)
    laws = laws_of(runs)
    ranking = []
    for name, ids in NOISE_CLASSES.items():
        pooled = {law: [v for i in ids for v in values.get((law, i), []) if v > 0] for law in laws}
        pooled = {law: v for law, v in pooled.items() if v}
        if not pooled:
            continue
        gmeans = {law: _gmean_interval(v) for law, v in pooled.items()}
        best = min(gmeans, key=lambda law: gmeans[law][0])
        ratios = {}
        for law, v in pooled.items():
            if law == best:
                continue
            if len(v) >= 2 and len(pooled[best]) >= 2:
                ratios[law] = statistics.ratio_of_geometric_means(v, pooled[best])
            else:
                ratio = gmeans[law][0] / gmeans[best][0]
                ratios[law] = {"ratio": ratio, "ci_low": math.nan, "ci_high": math.nan,
                               "p_value": math.nan}  # fmt: skip
        # Robustness proper: how much the class's noise raises each law's own noiseless error.
        growth = {
            law: gmeans[law][0] / statistics.geometric_mean(values[(law, 0)])
            for law in pooled
            if values.get((law, 0)) and ids != (0,)
        }
        ranking.append({"noise_class": name, "scenarios": ids, "metric": metric, "best": best,
                        "gmeans": gmeans, "ratios": ratios, "growth": growth,
                        "counts": {law: len(v) for law, v in pooled.items()}})  # fmt: skip
    return ranking


def _cost(table: Sequence[dict], law: str, metric: str, how=np.mean) -> float:
    """``how`` (mean, max, min) of ``metric``'s means over the scenarios of ``law``."""
    means = [r["mean"] for r in table if r["law"] == law and r["metric"] == metric]
    return float(how(means)) if means else math.nan


def comparison_markdown(table: Sequence[dict], ranking: Sequence[dict], laws: Sequence[str]) -> str:
    """The laws compared, as conclusion.md's section: a statement per noise class, then a table
    per metric (mean and 95 % interval per scenario and law)."""
    lines = ["## The control laws compared", ""]
    for r in ranking:
        best = r["best"]
        g, low, high = r["gmeans"][best]
        others = "; ".join(
            f"{law} {x['ratio']:.3g}x"
            + (
                f" (95 % CI {x['ci_low']:.3g}-{x['ci_high']:.3g}, p = {x['p_value']:.2g})"
                if math.isfinite(x["ci_low"])
                else ""
            )  # fmt: skip
            for law, x in sorted(r["ratios"].items(), key=lambda item: item[1]["ratio"])
        )
        lines.append(
            f"- **{r['noise_class']}** (scenarios {', '.join(map(str, r['scenarios']))}): "
            f"**{best}** has the smallest steady RMS |e|, geometric mean {g:.3g} m (95 % CI "
            f"{low:.3g}-{high:.3g}, {r['counts'][best]} runs); the others' error is {others} "
            "that."
            + (
                " The noise raises each law's own noiseless error by "
                + ", ".join(f"{law} {g:.3g}x" for law, g in r["growth"].items())
                + "."
                if r["growth"]
                else ""
            )
        )
    costs = [
        f"{law}: RMS torque {_cost(table, law, 'rms_u'):.3g} N·m, "
        f"{1e6 * _cost(table, law, 'tick_time'):.0f} µs per control tick, base attitude "
        f"{_cost(table, law, 'max_base_attitude', max):.3g}° at most, σ_min(J*) down to "
        f"{_cost(table, law, 'min_gjm_sigma', min):.3g}"
        for law in laws
    ]
    lines += [
        "",
        "Cost over the scenarios (mean; the attitude's max, σ's min): " + "; ".join(costs) + ".",
        "",
    ]
    lines += [
        "Method: each noise class pools the successful runs of its scenarios; the geometric "
        "mean's interval is the Student-t interval of the mean log value; a ratio's interval is "
        "Welch's on the log values. The compute time is wall time on the machine that ran the "
        "campaign (compare laws within one campaign, not across machines).",
        "",
    ]
    scenarios = sorted({r["scenario"] for r in table})
    for metric in COMPARED:
        description, unit = METRICS[metric]
        lines += [f"### `{metric}`: {description} [{unit}]", "",
                  "| scenario | " + " | ".join(laws) + " |",
                  "|---|" + "---|" * len(laws)]  # fmt: skip
        for i in scenarios:
            cells = []
            for law in laws:
                r = next((x for x in table if x["metric"] == metric and x["law"] == law
                          and x["scenario"] == i), None)  # fmt: skip
                if r is None:
                    cells.append("-")
                elif r["count"] > 1:
                    cells.append(f"{r['mean']:.3g} [{r['ci_low']:.3g}, {r['ci_high']:.3g}]")
                else:
                    cells.append(f"{r['mean']:.3g}")
            lines.append(f"| {i} | " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def figure_name(metric: str) -> str:
    return f"fig_laws_{metric}.png"


def plot_law_metric(table: Sequence[dict], laws: Sequence[str], metric: str, path: Path):
    """Mean and 95 % interval of ``metric`` per scenario, one marker series per law. None if
    the metric has no values."""
    from matplotlib.figure import Figure

    rows = [r for r in table if r["metric"] == metric]
    if not rows:
        return None
    description, unit = METRICS[metric]
    scenarios = sorted({r["scenario"] for r in rows})
    fig = Figure(figsize=(max(6.4, 0.8 * len(scenarios) + 2), 4.8))
    ax = fig.subplots()
    width = 0.7 / max(len(laws), 1)
    for j, law in enumerate(laws):
        xs, mean, low, high = [], [], [], []
        for k, i in enumerate(scenarios):
            r = next((x for x in rows if x["law"] == law and x["scenario"] == i), None)
            if r is None:
                continue
            xs.append(k + (j - (len(laws) - 1) / 2) * width)
            mean.append(r["mean"])
            low.append(r["mean"] - r["ci_low"] if r["count"] > 1 else 0.0)
            high.append(r["ci_high"] - r["mean"] if r["count"] > 1 else 0.0)
        ax.errorbar(xs, mean, yerr=[low, high], fmt="o", capsize=3, label=law)
    ax.set_xticks(range(len(scenarios)), [str(i) for i in scenarios])
    if metric in _LOG and all(r["mean"] > 0 for r in rows):
        ax.set_yscale("log")
    ax.set(xlabel="scenario (Table 1)", ylabel=f"{metric} [{unit}]",
           title=f"{description}: mean and 95 % CI per law")  # fmt: skip
    ax.grid(True, which="both", axis="y", alpha=0.3)
    ax.legend(fontsize="small")
    return save_figure(fig, path)
