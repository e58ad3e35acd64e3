"""The paper's figures (Figs. 2-12) and an overview across scenarios, from results arrays."""

from __future__ import annotations

import json
from collections.abc import Mapping
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # files only; notebooks pick their own backend before importing this

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402


def _save(fig, path: Path) -> Path:
    fig.tight_layout()
    tmp = path.with_name(path.stem + ".tmp.png")
    fig.savefig(tmp, dpi=120)
    plt.close(fig)
    tmp.replace(path)
    return path


def plot_xy_trajectory(results: Mapping[int, dict], path: Path) -> Path:
    """Fig. 2: the real and desired end-effector paths in the XY plane."""
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    first = next(iter(results.values()))
    ax.plot(first["y_d"][:, 0], first["y_d"][:, 1], "k--", lw=2, label="desired $y_d$")
    for scenario_id, r in results.items():
        ax.plot(r["y"][:, 0], r["y"][:, 1], lw=1, label=f"real, scenario {scenario_id}")
        ax.plot(*r["y"][0, :2], "o", ms=4, color=ax.lines[-1].get_color())
    ax.set(
        title="End-effector path in the XY plane (Fig. 2)",
        xlabel="x [m]",
        ylabel="y [m]",
        aspect="equal",
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return _save(fig, path)


def plot_euler_angles(results: Mapping[int, dict], path: Path) -> Path:
    """Fig. 3: the base's XYZ Euler angles (eq. 1) during the tracking task."""
    fig, axes = plt.subplots(3, 1, sharex=True, figsize=(7, 6))
    for scenario_id, r in results.items():
        for i, ax in enumerate(axes):
            ax.plot(r["t"], np.degrees(r["euler_xyz"][:, i]), lw=1, label=f"scenario {scenario_id}")
    for ax, name in zip(axes, ("α (about X)", "β (about Y)", "γ (about Z)"), strict=True):
        ax.set_ylabel(f"{name} [deg]")
        ax.grid(True, alpha=0.3)
    axes[0].set_title("Satellite base orientation, XYZ Euler angles (Fig. 3)")
    axes[-1].set_xlabel("t [s]")
    axes[0].legend(fontsize=8, ncol=3, loc="best")
    return _save(fig, path)


def plot_errors(scenario_id: int, r: dict, path: Path) -> Path:
    """Figs. 4-12: e_x, e_y, e_z over time (linear), and |e| on a log scale."""
    fig, (ax, ax_log) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
    for i, name in enumerate("xyz"):
        ax.plot(r["t"], r["e"][:, i], lw=1, label=f"$e_{name}$")
    title = f"Tracking errors, scenario {scenario_id}"
    if "meta" in r:
        s = json.loads(str(r["meta"]))["scenario"]
        title += f" (δ0 = {s['delta_q']:g}, δ1 = {s['delta_v']:g}, δu = {s['delta_u']:g})"
    ax.set(ylabel="e [m]", title=title)
    ax.legend(loc="best")
    ax_log.semilogy(r["t"], np.linalg.norm(r["e"], axis=1), "k", lw=1)
    ax_log.set(xlabel="t [s]", ylabel="|e| [m] (log)")
    for a in (ax, ax_log):
        a.grid(True, alpha=0.3)
    return _save(fig, path)


def plot_scenarios_overview(
    summary: Mapping[int, dict], path: Path, *, metric: str = "rms_e_steady"
) -> Path:
    """The steady-window error per scenario, log scale: the paper's comparison at a glance."""
    ids = sorted(summary)
    values = [summary[i].get(metric, np.nan) for i in ids]
    fig, ax = plt.subplots(figsize=(7, 4))
    ax.bar([str(i) for i in ids], values, color="tab:blue")
    ax.set_yscale("log")
    ax.set(
        title="Steady-window RMS tracking error per scenario",
        xlabel="scenario",
        ylabel="RMS |e| in the steady window [m] (log)",
    )
    ax.grid(True, axis="y", which="both", alpha=0.3)
    return _save(fig, path)
