"""Helpers for the notebooks (``notebooks/``): the model drawn, the diagram rendered, Table 1 and
result tables, runs of scenario variants compared side by side, and the paper's conclusions
checked against the numbers of a run.

The noise's own effect. Every scenario starts from the same state and tracks the same circle, so
the difference e_i(t) − e_0(t) between scenario i and the noiseless scenario 0 removes the
common convergence transient and leaves what the noise did; its RMS over the steady window is
:func:`noise_induced_error`. On a full-length run (100 s) the transient has died out and this is
close to the plain steady-window RMS |e| of the summary table; on a short run only this
difference shows the noise.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
from collections.abc import Callable, Hashable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ffsat_drake.metrics import steady_mask, summarize
from ffsat_drake.scenarios import Scenario, gain_matrix, validate

#: The paper's "large" state noise (scenarios 4-6): δ0 = 1e-2 rad.
LARGE_STATE_NOISE = 1e-2
#: "Clearly larger": the factor between two noise-induced errors for a "dominates" or "grows"
#: verdict. The noise response lives mostly in the slow closed-loop mode (τ = 5 s with the paper's
#: gains), so RMS values over a window of a few τ move by up to ~2x from window to window.
CLEAR_FACTOR = 3.0
#: "Limited impact": adding torque noise changes the noise-induced error by less than this factor.
LIMITED_FACTOR = 2.0
#: "Converges": the final |e| is below this fraction of the initial |e|.
CONVERGED_FRACTION = 1e-3
#: "Bounded" is judged on halves of the run after the noise response's start-up (2 slow time
#: constants τ = 1/λ): only when the first of them spans at least this many τ (runs >= 12 τ).
BOUNDED_MIN_TIME_CONSTANTS = 4.0
#: "Does not grow": the RMS of e − e_0 over the second half of the run is at most this factor
#: times that over the first (after the start-up). Stationary noise gives 0.8-1.0 on the 100 s
#: run; an error growing linearly in time gives ~2.4, one growing like √t (a random walk) ~1.6.
BOUNDED_GROWTH = 1.5
#: Below this |e| [m] the integrator's accuracy (1e-8 relative), not the control law, sets the
#: error: samples under it are left out of the decay-rate fit.
NUMERICAL_FLOOR = 1e-6

CONFIRMED, NOT_CONFIRMED, PARTLY, INCONCLUSIVE = (
    "confirmed",
    "not confirmed",
    "partly confirmed",
    "inconclusive",
)


class GraphvizNotFoundError(RuntimeError):
    """Graphviz's ``dot`` is not on PATH (Debian: ``apt-get install graphviz``)."""


# ---------------------------------------------------------------------------------------------
# The model and the diagram.


def _save_figure(fig, path: Path) -> Path:
    """Saves ``fig`` as PNG at ``path`` (through a temporary name, then a rename) and closes it."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    tmp = path.with_name(f".{path.stem}.tmp.png")
    try:
        fig.savefig(tmp, dpi=120)
        tmp.replace(path)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)
    return path


def draw_model(path: Path, *, scenario: Scenario | None = None) -> Path:
    """A matplotlib 3D picture of the satellite at ``scenario``'s initial pose (default: the
    paper's), drawn from the model's illustration geometry (boxes, cylinders and spheres, in their
    colours), with the desired circle dashed; saved as PNG at ``path``."""
    import matplotlib.pyplot as plt
    from pydrake.geometry import Box, Cylinder, Role, Sphere
    from pydrake.systems.framework import DiagramBuilder

    from ffsat_drake.animation import desired_path_points
    from ffsat_drake.plant import JOINT_NAMES, add_satellite

    scenario = scenario or Scenario()
    plant, scene_graph = add_satellite(DiagramBuilder(), model_file=scenario.model_file or None)
    context = plant.CreateDefaultContext()
    for name, angle in zip(JOINT_NAMES, scenario.initial_joint_positions, strict=True):
        plant.GetJointByName(name).set_angle(context, angle)
    inspector = scene_graph.model_inspector()
    fig = plt.figure(figsize=(7.5, 5.5))
    ax = fig.add_subplot(projection="3d")
    for geometry_id in inspector.GetAllGeometryIds(Role.kIllustration):
        body = plant.GetBodyFromFrameId(inspector.GetFrameId(geometry_id))
        X_WG = plant.EvalBodyPoseInWorld(context, body) @ inspector.GetPoseInFrame(geometry_id)
        properties = inspector.GetIllustrationProperties(geometry_id)
        rgba = properties.GetPropertyOrDefault("phong", "diffuse", None)
        color = (rgba.r(), rgba.g(), rgba.b()) if rgba is not None else (0.6, 0.6, 0.6)
        shape = inspector.GetShape(geometry_id)
        if isinstance(shape, Box):
            half = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
            corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
            p = (X_WG.rotation().matrix() @ (corners * half).T).T + X_WG.translation()
            for a in range(8):
                for b in range(a + 1, 8):
                    if np.sum(corners[a] != corners[b]) == 1:  # an edge
                        ax.plot(*p[[a, b]].T, color=color, lw=1.5)
        elif isinstance(shape, Cylinder):
            ends = X_WG.multiply(np.array([[0, 0], [0, 0], [-0.5, 0.5]]) * shape.length())
            ax.plot(*ends, color=color, lw=5, solid_capstyle="round")
        elif isinstance(shape, Sphere):
            ax.scatter(*X_WG.translation(), color=color, s=40, depthshade=False)
    circle = desired_path_points(scenario)
    ax.plot(*circle, "r--", lw=1, label="desired path $y_d$")
    p_WE = plant.GetFrameByName("end_effector").CalcPoseInWorld(context).translation()
    ax.scatter(*p_WE, color="k", s=10, label="end effector at t = 0")
    points = np.hstack([circle, np.array([[-0.3, -0.3, -0.3], [0.3, 0.3, 0.3]]).T])
    low, high = points.min(axis=1), points.max(axis=1)
    ax.set_box_aspect(high - low)
    ax.set(xlim=(low[0], high[0]), ylim=(low[1], high[1]), zlim=(low[2], high[2]))
    ax.set(xlabel="x [m]", ylabel="y [m]", zlabel="z [m]", title="The satellite at t = 0")
    ax.view_init(elev=30, azim=-65)
    ax.legend(loc="upper left", fontsize=8)
    return _save_figure(fig, Path(path))


def diagram_svg(diagram, *, max_depth: int = 1) -> str:
    """The system diagram (``diagram.GetGraphvizString``) rendered as SVG by Graphviz ``dot``.
    Raises GraphvizNotFoundError when ``dot`` is not installed."""
    dot = shutil.which("dot")
    if dot is None:
        raise GraphvizNotFoundError(
            "Graphviz 'dot' is not installed (Debian: apt-get install graphviz); the diagram's "
            "Graphviz source is diagram.GetGraphvizString()"
        )
    source = diagram.GetGraphvizString(max_depth=max_depth)
    done = subprocess.run(
        [dot, "-Tsvg"], input=source, capture_output=True, text=True, timeout=60, check=False
    )
    if done.returncode != 0:
        raise RuntimeError(f"dot failed (exit code {done.returncode}): {done.stderr.strip()}")
    return done.stdout


# ---------------------------------------------------------------------------------------------
# Tables.


def _markdown(header: list[str], rows: Iterable[list]) -> str:
    def cell(value):
        if isinstance(value, float):
            return f"{value:.3g}"
        return str(value)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def scenario_table(scenarios: Iterable[Scenario]) -> str:
    """Table 1 (and any other scenarios) as Markdown: id, δ0, δ1, δu, seed, duration, gains,
    controller."""
    rows = [
        [
            s.id,
            f"{s.delta_q:g}",
            f"{s.delta_v:g}",
            f"{s.delta_u:g}",
            s.seed,
            s.duration,
            np.asarray(s.kp).tolist(),
            np.asarray(s.kd).tolist(),
            s.controller,
        ]
        for s in scenarios
    ]
    header = ["scenario", "δ0 [rad]", "δ1 [rad/s]", "δu [N·m]", "seed", "duration [s]"]
    return _markdown(header + ["Kp", "Kd", "controller"], rows)


def model_table(scenario: Scenario | None = None) -> str:
    """Masses and geometry as the plant reads them from the model file (Table 2): each body's
    mass and each joint's position in its parent body frame, and the end-effector frame."""
    from ffsat_drake.plant import (
        BASE_BODY,
        END_EFFECTOR_FRAME,
        JOINT_NAMES,
        LINK_BODIES,
        make_satellite_plant,
    )

    scenario = scenario or Scenario()
    plant = make_satellite_plant(model_file=scenario.model_file or None)
    context = plant.CreateDefaultContext()
    rows = []
    for name in (BASE_BODY, *LINK_BODIES):
        body = plant.GetBodyByName(name)
        rows.append([f"body `{name}`", f"mass {body.get_mass(context):g} kg", ""])

    def rounded(x):
        return (np.round(x, 4) + 0.0).tolist()  # + 0.0: no "-0.0"

    for name in JOINT_NAMES:
        joint = plant.GetJointByName(name)
        X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame()
        parent = joint.parent_body().name()
        rows.append(
            [
                f"joint `{name}`",
                f"at {rounded(X_PF.translation())} m in `{parent}`",
                f"axis {rounded(X_PF.rotation().matrix() @ joint.revolute_axis())} in `{parent}`",
            ]
        )
    frame = plant.GetFrameByName(END_EFFECTOR_FRAME)
    p = frame.GetFixedPoseInBodyFrame().translation()
    rows.append(
        [f"frame `{END_EFFECTOR_FRAME}`", f"at {rounded(p)} m in `{frame.body().name()}`", ""]
    )
    return _markdown(["item", "value", "axis"], rows)


def scenario_of(results: Mapping[str, np.ndarray]) -> dict:
    """The scenario (plain data) recorded in a results dict's ``meta``."""
    return json.loads(str(results["meta"]))["scenario"]


def comparison_table(runs: Mapping[str, Mapping[str, np.ndarray]]) -> str:
    """One Markdown row per labelled run: the summary metrics (``metrics.summarize``) that
    matter for a comparison."""
    keys = ["rms_e", "rms_e_steady", "max_e_steady", "final_e", "rms_u", "max_cond_G"]
    rows = []
    for label, r in runs.items():
        m = summarize(r, steady_fraction=scenario_of(r)["steady_fraction"])
        rows.append([label, *(m[k] for k in keys)])
    header = ["run", "RMS |e| [m]", "steady RMS |e| [m]", "steady max |e| [m]", "final |e| [m]"]
    return _markdown(header + ["RMS |u| [N·m]", "max cond Ḡ"], rows)


# ---------------------------------------------------------------------------------------------
# Runs and comparisons.


def load_run(out: Path, *, ids: Iterable[int] | None = None) -> dict[int, dict[str, np.ndarray]]:
    """The ``scenario_<id>.npz`` files in ``out`` (those of ``ids`` only, if given), by id."""
    from ffsat_drake.run import load_results

    wanted = None if ids is None else set(ids)
    found = {}
    for path in Path(out).glob("scenario_*.npz"):
        suffix = path.stem.removeprefix("scenario_")
        if suffix.isdigit() and (wanted is None or int(suffix) in wanted):
            found[int(suffix)] = load_results(path)
    return dict(sorted(found.items()))


def run_variants(
    variants: Mapping[str, Scenario],
    *,
    out: Path,
    jobs: int = 2,
    progress: Callable[[str], None] = print,
) -> dict[str, dict[str, np.ndarray]]:
    """Runs labelled scenario variants (e.g. ``dataclasses.replace(paper[4], kp=20.0)``) with
    ``run.run`` into ``out`` and returns their results by label, in order.

    Each variant gets the id of its position (0, 1, ...) for the files; its seed and everything
    else are kept. Before anything runs, an invalid variant raises ConfigError and an
    unreachable path UnreachableTrajectoryError (``simulation.check_scenario``); a variant whose
    simulation fails (e.g. a singularity) is reported through ``progress`` and left out.
    """
    import dataclasses

    from ffsat_drake.run import load_results, run
    from ffsat_drake.simulation import check_scenario

    labels = list(variants)
    scenarios = [
        validate(dataclasses.replace(variants[label], id=k)) for k, label in enumerate(labels)
    ]
    for scenario in scenarios:
        check_scenario(scenario)
    rows, _ = run(scenarios=scenarios, out=Path(out), jobs=jobs, figures=False, progress=progress)
    runs = {}
    for row in rows:
        label = labels[row["scenario"]]
        if row["status"] in ("ok", "resumed"):
            runs[label] = load_results(Path(out) / f"scenario_{row['scenario']}.npz")
        else:
            progress(f"variant {label!r} failed: {row['error']}")
    return {label: runs[label] for label in labels if label in runs}


def plot_comparison(
    runs: Mapping[str, Mapping[str, np.ndarray]], path: Path, *, title: str = ""
) -> Path:
    """Labelled runs side by side: |e|(t) on a log scale (left) and the end-effector paths in the
    XY plane with the desired circle of the first run (right); saved as PNG at ``path``."""
    import matplotlib.pyplot as plt

    fig, (ax_e, ax_xy) = plt.subplots(1, 2, figsize=(12, 4.8))
    for label, r in runs.items():
        (line,) = ax_e.semilogy(r["t"], np.linalg.norm(r["e"], axis=1), lw=1, label=label)
        ax_xy.plot(r["y"][:, 0], r["y"][:, 1], lw=1, color=line.get_color(), label=label)
        if not np.allclose(r["y_d"], next(iter(runs.values()))["y_d"]):
            ax_xy.plot(r["y_d"][:, 0], r["y_d"][:, 1], "--", lw=1, color=line.get_color())
    first = next(iter(runs.values()))
    ax_xy.plot(first["y_d"][:, 0], first["y_d"][:, 1], "k--", lw=1.5, label="desired (first run)")
    ax_e.set(xlabel="t [s]", ylabel="|e| [m] (log)", title="Tracking error")
    ax_xy.set(xlabel="x [m]", ylabel="y [m]", title="End-effector path (XY)", aspect="equal")
    for ax in (ax_e, ax_xy):
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    if title:
        fig.suptitle(title)
    return _save_figure(fig, Path(path))


# ---------------------------------------------------------------------------------------------
# The paper's conclusions.


def slowest_decay_rate(kp, kd) -> float:
    """λ [1/s]: the slowest decay rate of the error dynamics ë + Kd ė + Kp e = 0 (eq. 39), the
    smallest −Re of the eigenvalues of [[0, I], [−Kp, −Kd]] (0.2008 1/s for the paper's
    Kp = 10, Kd = 50)."""
    Kp, Kd = gain_matrix(kp, key="kp"), gain_matrix(kd, key="kd")
    n = Kp.shape[0]
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Kp, -Kd]])
    return float(np.min(-np.linalg.eigvals(A).real))


def noise_induced_error(
    results: Mapping[Hashable, Mapping[str, np.ndarray]], *, reference: Hashable = 0
) -> dict[Hashable, float]:
    """RMS over the steady window of |e_i(t) − e_ref(t)| for every run i (module docstring),
    keyed like ``results`` (scenario ids, or a comparison's labels). ValueError if the reference
    is missing or a run's time samples differ from its."""
    if reference not in results:
        raise ValueError(f"the reference run {reference!r} is not among {list(results)}")
    ref = results[reference]
    steady = steady_mask(ref["t"], scenario_of(ref)["steady_fraction"])
    out = {}
    for i, r in results.items():
        if r["t"].shape != ref["t"].shape or not np.allclose(r["t"], ref["t"]):
            raise ValueError(
                f"run {i!r} was logged at other times than run {reference!r} "
                f"({len(r['t'])} samples to {r['t'][-1]:g} s against {len(ref['t'])} to "
                f"{ref['t'][-1]:g} s): run them with the same duration and log period"
            )
        d = (r["e"] - ref["e"])[steady]
        out[i] = float(np.sqrt(np.mean(np.sum(d * d, axis=1))))
    return out


def noise_effect_table(
    results: Mapping[Hashable, Mapping[str, np.ndarray]], *, reference: Hashable = 0
) -> str:
    """Markdown: per run, its amplitudes, the plain steady-window RMS |e| and the noise-induced
    error (:func:`noise_induced_error`) against ``reference``."""
    dev = noise_induced_error(results, reference=reference)
    rows = []
    for i, r in results.items():
        s = scenario_of(r)
        m = summarize(r, steady_fraction=s["steady_fraction"])
        amplitudes = (f"{s[k]:g}" for k in ("delta_q", "delta_v", "delta_u"))
        rows.append([i, *amplitudes, m["rms_e_steady"], dev[i]])
    header = ["run", "δ0", "δ1", "δu", "steady RMS |e| [m]", f"steady RMS |e − e_{reference}| [m]"]
    return _markdown(header, rows)


@dataclass
class Finding:
    """One of the paper's conclusions, and what a run says about it."""

    claim: str
    where: str
    verdict: str  # CONFIRMED, NOT_CONFIRMED, PARTLY or INCONCLUSIVE
    evidence: str


def _ids(ids) -> str:
    ids = list(ids)
    return ", ".join(str(i) for i in ids) if len(ids) != 1 else str(ids[0])


def _range(values) -> str:
    lo, hi = min(values), max(values)
    return f"{lo:.2g}" if f"{lo:.2g}" == f"{hi:.2g}" else f"{lo:.2g}–{hi:.2g}"


def paper_conclusions(results: Mapping[int, Mapping[str, np.ndarray]]) -> list[Finding]:
    """The paper's conclusions (sections 7-8) checked against the results of one run of its
    scenarios (``load_run(out)``), from the numbers alone. Scenarios are grouped by their
    recorded noise amplitudes: reference (no noise), δ0 >= 1e-2, δ0 < 1e-2 with noise, torque
    noise only.

    1. Scenario 0 converges: |e(T)| <= 1e-3 |e(0)|; also the measured decay rate of |e| against
       the slowest closed-loop rate λ of eq. (39). Inconclusive if T is too short for e^(−λT) to
       reach 1e-3.
    2. State noise of 1e-2 dominates: every δ0 = 1e-2 scenario's noise-induced error exceeds
       3x (``CLEAR_FACTOR``) every other noisy scenario's.
    3. Torque-only noise grows with the amplitude: each larger δu at least 3x the
       noise-induced error of the smaller.
    4. Torque-only noise is bounded: it does not vanish (the noise-induced error stays above 3x
       the noiseless final |e|) and does not grow within the run (RMS |e − e_0| over the second
       half of the run at most 1.5x that over the first half after a start-up of 2τ, τ = 1/λ);
       judged only on runs of >= 12τ (60 s with the paper's gains). A check of the run, not a
       proof: the proof is that eq. (39) is exponentially stable, so a bounded disturbance gives
       a bounded error.
    5. Torque noise has limited impact on top of state noise (section 7.2): at each state-noise
       level, adding torque noise changes the noise-induced error by less than 2x.
    """
    scen = {i: scenario_of(r) for i, r in results.items()}

    def amplitudes(i):
        return scen[i]["delta_q"], scen[i]["delta_v"], scen[i]["delta_u"]

    references = sorted(i for i in results if not any(amplitudes(i)))
    findings: list[Finding] = []
    if not references:
        missing = "no noiseless scenario (δ0 = δ1 = δu = 0, the paper's 0) in this run"
        return [
            Finding(claim, where, INCONCLUSIVE, missing)
            for claim, where in (
                ("Scenario 0 (no noise) converges to the path", "§7.1"),
                ("State noise of 1e-2 dominates the control quality", "§7.2, §8"),
                ("Torque-noise errors grow with the noise amplitude", "§7.3"),
                ("Torque-noise errors are bounded: they neither vanish nor grow", "§7.3"),
                ("Torque noise has limited impact on top of state noise", "§7.2"),
            )
        ]
    ref = 0 if 0 in references else references[0]
    r0, s0 = results[ref], scen[ref]
    t, T = r0["t"], float(r0["t"][-1])
    rate = slowest_decay_rate(s0["kp"], s0["kd"])
    tau = 1.0 / rate

    # 1. Convergence of the noiseless run.
    e0 = np.linalg.norm(r0["e"], axis=1)
    ratio = e0[-1] / e0[0]
    needed = math.log(1.0 / CONVERGED_FRACTION) / rate
    fit = (t >= min(1.0, 0.5 * T)) & (e0 > NUMERICAL_FLOOR)
    measured = -np.polyfit(t[fit], np.log(e0[fit]), 1)[0] if fit.sum() >= 10 else float("nan")
    evidence = (
        f"scenario {ref}: |e| from {e0[0]:.3g} m at t = 0 to {e0[-1]:.3g} m at t = {T:g} s "
        f"(ratio {ratio:.2g}); it decays at {measured:.3f} 1/s, the slowest closed-loop rate of "
        f"eq. (39) being λ = {rate:.4f} 1/s"
    )
    if ratio <= CONVERGED_FRACTION:
        verdict = CONFIRMED
    elif T < needed:
        verdict = INCONCLUSIVE
        evidence += f"; this run is too short to tell: e^(−λT) reaches 1e-3 at T = {needed:.0f} s"
    else:
        verdict = NOT_CONFIRMED
    findings.append(
        Finding("Scenario 0 (no noise) converges to the path", "§7.1", verdict, evidence)
    )

    # The noise-induced errors.
    try:
        dev = noise_induced_error(results, reference=ref)
    except ValueError as e:
        return findings + [
            Finding(claim, where, INCONCLUSIVE, str(e))
            for claim, where in (
                ("State noise of 1e-2 dominates the control quality", "§7.2, §8"),
                ("Torque-noise errors grow with the noise amplitude", "§7.3"),
                ("Torque-noise errors are bounded: they neither vanish nor grow", "§7.3"),
                ("Torque noise has limited impact on top of state noise", "§7.2"),
            )
        ]
    noisy = [i for i in results if i not in references]
    large = sorted(i for i in noisy if scen[i]["delta_q"] >= LARGE_STATE_NOISE)
    others = sorted(i for i in noisy if scen[i]["delta_q"] < LARGE_STATE_NOISE)
    window = f"steady window t >= {scen[ref]['steady_fraction'] * T:g} s"

    # 2. Large state noise dominates.
    claim = "State noise of 1e-2 dominates the control quality"
    if not large or not others:
        findings.append(
            Finding(claim, "§7.2, §8", INCONCLUSIVE, "needs δ0 = 1e-2 scenarios and others")
        )
    else:
        lo, hi = min(dev[i] for i in large), max(dev[i] for i in others)
        worst_other = max(others, key=dev.get)
        evidence = (
            f"RMS |e − e_{ref}| over the {window}: scenarios {_ids(large)} (δ0 = 1e-2) "
            f"{_range([dev[i] for i in large])} m; the others ({_ids(others)}) at most "
            f"{hi:.2g} m (scenario {worst_other}): {lo / hi:.1f}x"
        )
        verdict = CONFIRMED if lo >= CLEAR_FACTOR * hi else NOT_CONFIRMED
        findings.append(Finding(claim, "§7.2, §8", verdict, evidence))

    # 3. Torque noise alone: growing with the amplitude, and bounded.
    grow_claim = "Torque-noise errors grow with the noise amplitude"
    bound_claim = "Torque-noise errors are bounded: they neither vanish nor grow"
    torque = sorted(
        (i for i in noisy if not scen[i]["delta_q"] and not scen[i]["delta_v"]),
        key=lambda i: scen[i]["delta_u"],
    )
    if len(torque) < 2:
        findings.append(Finding(grow_claim, "§7.3", INCONCLUSIVE, "needs two torque-only runs"))
    else:
        amps = ", ".join(
            f"{dev[i]:.2g} m (scenario {i}, δu = {scen[i]['delta_u']:g})" for i in torque
        )
        ratios = [dev[b] / dev[a] for a, b in zip(torque[:-1], torque[1:], strict=True)]
        verdict = CONFIRMED if min(ratios) >= CLEAR_FACTOR else NOT_CONFIRMED
        evidence = (
            f"RMS |e − e_{ref}| over the {window}: {amps}; each step up in δu multiplies it by "
            + ", ".join(f"{x:.1f}" for x in ratios)
        )
        findings.append(Finding(grow_claim, "§7.3", verdict, evidence))
    if not torque:
        findings.append(Finding(bound_claim, "§7.3", INCONCLUSIVE, "needs a torque-only run"))
    else:
        # e_i − e_0 has no transient of its own beyond the noise response's start-up (~2τ).
        early = (t >= 2 * tau) & (t < 0.5 * T)
        late = t >= 0.5 * T
        growth = {}
        for i in torque:
            d = np.sum((results[i]["e"] - r0["e"]) ** 2, axis=1)
            growth[i] = math.sqrt(d[late].mean() / d[early].mean()) if early.any() else math.nan
        evidence = (
            f"RMS |e − e_{ref}| over t >= {0.5 * T:g} s against {2 * tau:.0f} s <= t < "
            f"{0.5 * T:g} s: "
            + ", ".join(f"{growth[i]:.2f}x (scenario {i})" for i in torque)
            + f"; over the {window} it stays at "
            + ", ".join(f"{dev[i]:.2g} m" for i in torque)
            + f" while scenario {ref}'s |e| ends at {e0[-1]:.2g} m"
        )
        if 0.5 * T - 2 * tau < BOUNDED_MIN_TIME_CONSTANTS * tau:
            verdict = INCONCLUSIVE
            evidence += (
                f"; judging growth needs runs of at least "
                f"{2 * (2 + BOUNDED_MIN_TIME_CONSTANTS) * tau:.0f} s (12 slow time constants 1/λ)"
            )
        else:
            ok = all(g <= BOUNDED_GROWTH for g in growth.values()) and all(
                dev[i] > CLEAR_FACTOR * e0[-1] for i in torque
            )
            verdict = CONFIRMED if ok else NOT_CONFIRMED
        findings.append(Finding(bound_claim, "§7.3", verdict, evidence))

    # 5. Torque noise on top of state noise.
    claim = "Torque noise has limited impact on top of state noise"
    levels: dict[tuple, list[int]] = {}
    for i in noisy:
        if scen[i]["delta_q"] or scen[i]["delta_v"]:
            levels.setdefault((scen[i]["delta_q"], scen[i]["delta_v"]), []).append(i)
    parts, verdicts = [], []
    for (dq, _), ids in sorted(levels.items()):
        if len(ids) < 2 or not any(not scen[i]["delta_u"] for i in ids):
            continue
        values = [dev[i] for i in ids]
        spread = max(values) / min(values)
        verdicts.append(spread < LIMITED_FACTOR)
        parts.append(
            f"δ0 = {dq:g} (scenarios {_ids(sorted(ids))}): {_range(values)} m, {spread:.1f}x"
        )
    if not verdicts:
        findings.append(Finding(claim, "§7.2", INCONCLUSIVE, "needs state-noise scenarios"))
    else:
        verdict = CONFIRMED if all(verdicts) else PARTLY if any(verdicts) else NOT_CONFIRMED
        evidence = f"RMS |e − e_{ref}| at each state-noise level as δu grows: " + "; ".join(parts)
        findings.append(Finding(claim, "§7.2", verdict, evidence))
    return findings


def findings_markdown(findings: Iterable[Finding]) -> str:
    """The findings as a Markdown list: verdict in bold, the claim, where, and the numbers."""
    return (
        "\n".join(f"- **{f.verdict}** — {f.claim} ({f.where}). {f.evidence}." for f in findings)
        + "\n"
    )
