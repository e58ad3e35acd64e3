"""The figures of one run of the scenarios, from results arrays: the paper's (Figs. 2-12) and an
overview across scenarios."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from ffsat_drake.analysis.metrics import end_effector_columns
from ffsat_drake.results import scenario_of
from ffsat_drake.util import save_figure


def plot_xy_trajectory(results: Mapping[int, dict], path: Path) -> Path:
    """Fig. 2: the real and desired paths of every end effector in the XY plane."""
    fig = Figure(figsize=(6.4, 5.6))
    ax = fig.subplots()
    first = next(iter(results.values()))
    groups = end_effector_columns(first)
    for k, columns in enumerate(groups.values()):
        x, y = columns[0], columns[1]
        label = "desired $y_d$" if k == 0 else None
        ax.plot(first["y_d"][:, x], first["y_d"][:, y], "k--", lw=1.5, label=label, zorder=3)
    # Thick to thin, so runs that overlap (they do, once converged) all stay visible.
    widths = np.linspace(4.0, 1.0, len(results))
    for (scenario_id, r), width in zip(results.items(), widths, strict=True):
        color = None
        for k, (frame, columns) in enumerate(end_effector_columns(r).items()):
            x, y = columns[0], columns[1]
            label = f"real, scenario {scenario_id}" + (f" ({frame})" if len(groups) > 1 else "")
            (line,) = ax.plot(r["y"][:, x], r["y"][:, y], lw=width, label=label, color=color)
            ax.plot(r["y"][0, x], r["y"][0, y], "o", ms=5, color=line.get_color())
            color = line.get_color() if k == 0 else color  # one colour per scenario
    title = "End-effector path" + ("s" if len(groups) > 1 else "") + " in the XY plane (Fig. 2)"
    ax.set(title=title, xlabel="x [m]", ylabel="y [m]", aspect="equal")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return save_figure(fig, path)


def plot_euler_angles(results: Mapping[int, dict], path: Path) -> Path:
    """Fig. 3: the base's XYZ Euler angles (eq. 1) during the tracking task."""
    fig = Figure(figsize=(7, 6))
    axes = fig.subplots(3, 1, sharex=True)
    widths = np.linspace(4.0, 1.0, len(results))  # thick to thin: overlapping runs stay visible
    for (scenario_id, r), width in zip(results.items(), widths, strict=True):
        for i, ax in enumerate(axes):
            ax.plot(
                r["t"], np.degrees(r["euler_xyz"][:, i]), lw=width, label=f"scenario {scenario_id}"
            )
    for ax, name in zip(axes, ("α (about X)", "β (about Y)", "γ (about Z)"), strict=True):
        ax.set_ylabel(f"{name} [deg]")
        ax.grid(True, alpha=0.3)
    axes[0].set_title("Satellite base orientation, XYZ Euler angles (Fig. 3)")
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(fontsize=8, ncol=3, loc="best")
    return save_figure(fig, path)


def plot_errors(scenario_id: int, r: dict, path: Path, *, frame: str | None = None) -> Path:
    """Figs. 4-12: one end effector's position errors e_x, e_y, e_z over time (linear), and |e|
    on a log scale (``frame`` None: the first end effector)."""
    groups = end_effector_columns(r)
    frame = frame or next(iter(groups))
    e = r["e"][:, groups[frame][:3]]
    fig = Figure(figsize=(7, 6))
    ax, ax_log = fig.subplots(2, 1, sharex=True)
    for i, name in enumerate("xyz"):
        ax.plot(r["t"], e[:, i], lw=1, label=f"$e_{name}$")
    title = f"Tracking errors, scenario {scenario_id}"
    if len(groups) > 1:
        title += f", {frame}"
    if "meta" in r:
        s = scenario_of(r)["noise"]
        title += f" (δ0 = {s['delta_q']:g}, δ1 = {s['delta_v']:g}, δu = {s['delta_u']:g})"
    ax.set(ylabel="e [m]", title=title)
    ax.legend(loc="best")
    ax_log.semilogy(r["t"], np.linalg.norm(e, axis=1), "k", lw=1)
    ax_log.set(xlabel="t [s]", ylabel="|e| [m] (log)")
    for a in (ax, ax_log):
        a.grid(True, alpha=0.3)
    return save_figure(fig, path)


def plot_all_errors(scenario_id: int, r: dict, out: Path) -> list[Path]:
    """:func:`plot_errors` for every end effector: ``fig_errors_scenario_<id>.png`` for one,
    ``fig_errors_scenario_<id>_<frame>.png`` each for several."""
    frames = list(end_effector_columns(r))
    if len(frames) == 1:
        return [plot_errors(scenario_id, r, out / f"fig_errors_scenario_{scenario_id}.png")]
    return [
        plot_errors(scenario_id, r, out / f"fig_errors_scenario_{scenario_id}_{f}.png", frame=f)
        for f in frames
    ]


def plot_scenarios_overview(
    summary: Mapping[int, dict], path: Path, *, metric: str = "rms_e_steady"
) -> Path:
    """The steady-window error per scenario, log scale: the paper's comparison at a glance."""
    ids = sorted(summary)
    values = [summary[i].get(metric, np.nan) for i in ids]
    fig = Figure(figsize=(7, 4))
    ax = fig.subplots()
    ax.bar([str(i) for i in ids], values, color="tab:blue")
    ax.set_yscale("log")
    ax.set(
        title="Steady-window RMS tracking error per scenario",
        xlabel="scenario",
        ylabel="RMS |e| in the steady window [m] (log)",
    )
    ax.grid(True, axis="y", which="both", alpha=0.3)
    return save_figure(fig, path)
