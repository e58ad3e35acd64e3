"""The simulation layer (``docs/architecture.md``): builds the closed-loop diagram of one
Scenario from its parts (``parts``: the data flow is drawn there), simulates it, and returns
the results arrays.

A worker process builds everything from the plain Scenario value: nothing here pickles pydrake.
"""

from __future__ import annotations

import functools
import json
import platform
import sys
import time
from collections.abc import Callable, MutableMapping, Sequence

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import Context, DiagramBuilder, EventStatus, System

from ffsat_drake.builders import apply_payload, circle_source, make_robot_plant, payload_frame
from ffsat_drake.capture import MISSED
from ffsat_drake.capture_parts import check_target_reach, for_target, missed_grasp
from ffsat_drake.config import Scenario, is_validated, scenario_to_dict, thrust_rows, validate
from ffsat_drake.control import check_task_count
from ffsat_drake.gjm import GeneralizedJacobian, manipulability
from ffsat_drake.identification_parts import check_identification
from ffsat_drake.noise import seed_context
from ffsat_drake.parts import (
    PARTS,
    Part,
    ScenarioDiagram,
    check_joint_rate_filter,
    check_joint_servo,
    with_controller,
)
from ffsat_drake.plant import (
    ModelError,
    base_body_of,
    com_and_momentum,
    euler_xyz,
    joint_names,
)
from ffsat_drake.tasks import (
    desired_starts,
    num_outputs,
    output_names,
    rotation_error,
    rotation_vector,
)
from ffsat_drake.trajectory import check_reachable
from ffsat_drake.util import package_version

#: The reach check's margin [m]: the path must stay this far inside the arm's reach.
REACH_MARGIN = 0.05


def build_diagram(
    scenario: Scenario,
    *,
    controller: System | None = None,
    add_extras: Callable[[DiagramBuilder, ScenarioDiagram], None] | None = None,
    parts: Sequence[Part] = PARTS,
) -> ScenarioDiagram:
    """The scenario's diagram: each of ``parts`` (``parts.PARTS``: robot and payload,
    controller, joint sensor, actuation, trajectory, base sensor, delay, compensation, the
    loop's closing, loggers) adds and wires its systems, in order.
    ``controller`` replaces the scenario's control law (another law, or a stand-in as in
    ``benchmarks/bench_speed.py``): any system with the input ports ``estimated_state``,
    ``desired_trajectory`` and the output ports ``actuation``, ``tracking_error``,
    ``condition_number``. ``add_extras(builder, handles)`` is called before the build, to add
    more (a visualiser, a logger) to the same diagram; a part of one's own (a sensor) goes in
    ``parts``."""
    if controller is not None:
        parts = with_controller(parts, controller)
    parts = for_target(scenario, parts)
    builder, built = DiagramBuilder(), ScenarioDiagram()
    for part in parts:
        part(scenario, builder=builder, wiring=built)
    if add_extras is not None:
        add_extras(builder, built)
    built.diagram = builder.Build()
    built.diagram.set_name(f"scenario_{scenario.id}")
    return built


def make_simulator(built: ScenarioDiagram, scenario: Scenario) -> Simulator:
    """A Simulator for the built diagram with the scenario's integrator settings and noise seed
    (the one place both are applied), then the parts' own settings of the seeded context
    (``ScenarioDiagram.initializers``). Not yet initialised."""
    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    root = simulator.get_mutable_context()
    seed_context(built.diagram, root, scenario.seed)
    for initialize in built.initializers:
        initialize(root)
    return simulator


def check_scenario(scenario: Scenario) -> None:
    """The checks done before any simulation: the model loads and is a free-floating robot with
    the named joints and frames, it has as many actuated joints (and base wrench rows the
    thrusters make, ``config.thrust_rows``) as the tasks have outputs, every end effector's
    path is reachable from the initial pose, and a target comes within reach in the run
    (``capture_parts.check_target_reach``). Raises ModelError, ValueError or
    UnreachableTrajectoryError."""
    plant = make_robot_plant(scenario)
    inputs = plant.num_actuators() + len(thrust_rows(scenario))
    check_task_count(num_outputs(scenario.tasks()), inputs)
    if not plant.HasFrameNamed(payload_frame(scenario)):
        raise ModelError(f"payload.frame = {scenario.payload.frame!r}: the model has no such frame")
    context = plant.CreateDefaultContext()
    for e in scenario.robot.end_effectors:
        check_reachable(
            plant, context, circle_source(e.trajectory), margin=REACH_MARGIN, frame_name=e.frame
        )
    check_joint_rate_filter(scenario, plant, context)
    check_joint_servo(scenario, plant, context)
    check_target_reach(scenario, margin=REACH_MARGIN)
    check_identification(scenario, plant, context)


#: How often ``simulate``'s ``report`` hears of the simulated time: this fraction of the run.
REPORT_FRACTION = 0.005


#: After this wall time [s] a run checks whether it crawls (:func:`crawl_note`), and says so
#: once.
CRAWL_NOTE_AFTER = 10.0
#: A run crawls when its integrator's mean step is below this fraction of the control period
#: (a sampled run's steps are the period, the ticks end them; the continuous law's about a
#: quarter of it; the audit's diverging 10-bit encoder run's 2.5 % by t = 0.4 s, and falling).
CRAWL_STEP_FRACTION = 0.05


def crawl_note(scenario: Scenario, t: float, steps: int, wall: float) -> str | None:
    """What a run that crawls says early (None if it does not): its integrator's steps
    average under :data:`CRAWL_STEP_FRACTION` of the control period (the ticks cap them at
    the period), the mark of fast or diverging motion, which a wall-time budget bounds."""
    period = scenario.controller.period
    if steps == 0 or t / steps >= CRAWL_STEP_FRACTION * period:
        return None
    return (
        f"scenario {scenario.id} seed {scenario.seed} crawls: t = {t:.3g} s of "
        f"{scenario.duration:g} s after {wall:.0f} s of wall time, {steps} integrator steps of "
        f"{t / steps:.2g} s on average against {period:g} s ticks (fast or diverging motion); "
        "bound it with --max-wall-time S"
    )


class WallTimeLimit(RuntimeError):
    """A run stopped by its wall-clock budget (``simulate``'s ``max_wall_time``)."""


def simulate(
    scenario: Scenario,
    *,
    report: Callable[[float], None] | None = None,
    parts: Sequence[Part] = PARTS,
    max_wall_time: float = 0.0,
    note: Callable[[str], None] | None = None,
) -> dict[str, np.ndarray]:
    """Runs ``scenario`` and returns the results arrays (the README lists them), ``meta``
    included. ``report(t)``, if given, hears of the simulated time t every
    :data:`REPORT_FRACTION` of the duration. ``max_wall_time`` [s] > 0 bounds the run's wall
    time (0: none): a run still going then raises WallTimeLimit, which says how far it got.
    ``note(text)``, if given, hears once, early, of a run that crawls (:func:`crawl_note`).
    All three are a Simulator monitor: it changes no step. The parts' own monitors
    (``ScenarioDiagram.monitors``: a target's weld switch, which does change the run) run
    first, after every step; Drake takes one monitor, so one calls them all. A part's monitor
    may end the run early (``capture.end: grasp``): the results then end there. ``parts``: the
    diagram's parts (``build_diagram``).

    Validation: a scenario made from a file, ``--vary`` paths or the command line was validated
    there (``config.validate``, once); one built or changed in Python since is validated here
    (``config.is_validated``: a Scenario is mutable, so what passed is compared with what it
    holds), so a bad field is a ConfigError before anything is built.

    Raises SingularityError (from the controller) if the arm reaches a dynamic singularity.
    """
    start = time.perf_counter()
    if not is_validated(scenario):
        validate(scenario)
    built = build_diagram(scenario, parts=parts)
    simulator = make_simulator(built, scenario)
    context = simulator.get_context()
    monitors = list(built.monitors)  # the parts' (a grasp's switch), then the run's own
    out_of_time = [False]  # a part's monitor may end the run too (capture.end: grasp)
    if report is not None or max_wall_time > 0 or note is not None:
        step = REPORT_FRACTION * scenario.duration
        due, noted = [0.0], [note is None]

        def monitor(monitored: Context) -> EventStatus:
            t = monitored.get_time()
            if report is not None and t >= due[0]:
                due[0] = t + step
                report(t)
            wall = time.perf_counter() - start
            if not noted[0] and wall > CRAWL_NOTE_AFTER:
                text = crawl_note(scenario, t, simulator.get_num_steps_taken(), wall)
                if text:
                    noted[0] = True
                    note(text)
            if max_wall_time > 0 and wall > max_wall_time:
                out_of_time[0] = True
                return EventStatus.ReachedTermination(None, "the wall-time limit")
            return EventStatus.Succeeded()

        monitors.append(monitor)
    run_to_end(simulator, monitors, duration=scenario.duration)
    if out_of_time[0]:
        raise _wall_time_limit(simulator, scenario, max_wall_time)
    logs = {key: logger.FindLog(context) for key, logger in built.loggers.items()}
    timer = getattr(built.controller, "compute_time", None)  # a stand-in may have none
    ticks, seconds = timer() if timer else (0, 0.0)
    results = _post_process(built, logs, scenario)
    meta = _meta(scenario, time.perf_counter() - start)
    meta["controller"] = {"evaluations": ticks, "seconds": seconds}
    results["meta"] = np.array(json.dumps(meta))
    return results


def run_to_end(simulator: Simulator, monitors: Sequence[Callable], *, duration: float) -> None:
    """Initializes ``simulator`` and advances it to ``duration`` [s] with ``monitors`` (the
    scenario's parts' ones first, ``ScenarioDiagram.monitors``: a target's weld switch, which
    changes the run) as its one monitor; one of them may end the run early. What every run of a
    built scenario does: :func:`simulate`, and ``animation.record_animation``'s recording."""
    if monitors:
        simulator.set_monitor(functools.partial(_all_monitors, list(monitors)))
    simulator.Initialize()
    simulator.AdvanceTo(duration)


def _all_monitors(monitors, context: Context) -> EventStatus:
    """Every monitor in turn; the first that ends the run ends it (Drake takes one monitor)."""
    for monitor in monitors:
        status = monitor(context)
        if int(status.severity()) >= int(EventStatus.Severity.kReachedTermination):
            return status
    return EventStatus.Succeeded()


def _wall_time_limit(simulator: Simulator, scenario: Scenario, limit: float) -> WallTimeLimit:
    """What a run stopped by its budget tells: where it got, and its integrator's steps (a
    collapse of the step size, e.g. a diverging loop, is the usual cause of a crawl)."""
    t, steps = simulator.get_context().get_time(), simulator.get_num_steps_taken()
    mean = f"{t / steps:.2g} s" if steps else "none"
    return WallTimeLimit(
        f"stopped at t = {t:.6g} s of {scenario.duration:g} s by the wall-time limit of "
        f"{limit:g} s: {steps} integrator steps, {mean} on average (the ticks cap them at "
        f"{scenario.controller.period:g} s; far smaller steps mean fast or diverging motion)"
    )


def _to_stderr(text: str) -> None:
    print(f"note: {text}", file=sys.stderr, flush=True)


def run_one(
    scenario: Scenario,
    times: MutableMapping | None = None,
    key=None,
    *,
    max_wall_time: float = 0.0,
) -> dict:
    """Simulates one scenario; never raises for a failed simulation (the error is returned), so
    a worker's failure is recorded and the others go on: {"id", "status" ("ok", "failed",
    "stopped" by ``max_wall_time`` [s] > 0, ``simulate``'s, or ``capture.MISSED``: a
    run with a target that ended without holding it), "results" (if ok or missed), "error"
    (if not ok), "wall_time"}. With ``times`` (a mapping shared with the caller, e.g. a
    ``multiprocessing.Manager().dict()``), ``times[key]`` follows the simulated time (``key``
    defaults to the scenario id), for a progress display. A run that crawls says so once on
    stderr while it goes on (:func:`crawl_note`), so that a log shows why it takes long."""
    start = time.perf_counter()
    report = None
    if times is not None:
        key = scenario.id if key is None else key

        def report(t: float) -> None:
            times[key] = t

    try:
        results = simulate(scenario, report=report, max_wall_time=max_wall_time, note=_to_stderr)
    except Exception as e:  # noqa: BLE001 - a failed scenario is data, not a crash
        return {
            "id": scenario.id,
            "status": "stopped" if isinstance(e, WallTimeLimit) else "failed",
            "error": f"{type(e).__name__}: {e}",
            "wall_time": time.perf_counter() - start,
        }
    missed = missed_grasp(scenario, results)
    outcome = {"id": scenario.id, "status": MISSED if missed else "ok", "results": results}
    if missed:
        outcome["error"] = missed
    return {**outcome, "wall_time": time.perf_counter() - start}


def _post_process(built: ScenarioDiagram, logs, scenario: Scenario) -> dict[str, np.ndarray]:
    """The results arrays: those of the true state (``_true_outputs``) and the joint names,
    then each part's logs as the part says (``ScenarioDiagram.log``)."""
    plant, tasks = built.plant, scenario.tasks()
    nq = plant.num_positions()
    t = logs["state"].sample_times()
    x = logs["state"].data().T
    y_d, yd_dot = built.trajectory.outputs(t)
    results = {"t": t, "y_d": y_d, "task_names": np.array(output_names(tasks))}
    results.update(_true_outputs(built, scenario, t, x, y_d))
    results["e_dot"] = results.pop("y_dot") - yd_dot
    results.update({
        "q": x[:, :nq],
        "v": x[:, nq:],
        "q_names": np.array(plant.GetPositionNames(add_model_instance_prefix=False)),
        "v_names": np.array(plant.GetVelocityNames(add_model_instance_prefix=False)),
        "joint_names": np.array(joint_names(plant)),
    })  # fmt: skip
    for key, to_results in built.to_results.items():
        results.update(to_results(logs[key].data().T))
    return results


def _true_outputs(
    built: ScenarioDiagram, scenario: Scenario, t: np.ndarray, x: np.ndarray, y_d: np.ndarray
) -> dict[str, np.ndarray]:
    """From the logged true state x (K samples at the times t): the outputs y, their rates
    ``y_dot``, the true tracking error e from y_d (a pose task's orientation rows: the
    rotation error), the base's orientation as unwrapped Euler angles, the COM, the momentum,
    and the Generalized Jacobian's manipulability and σ_min (``gjm``), all of the true system
    (its payload included)."""
    plant, tasks = built.plant, scenario.tasks()
    context = plant.CreateDefaultContext()
    apply_payload(scenario, plant, context)
    frames = [plant.GetFrameByName(task.frame) for task in tasks]
    kinds = [task.kind for task in tasks]
    starts = desired_starts(tasks)
    base = base_body_of(plant)
    K, m = len(t), num_outputs(tasks)
    desired = built.trajectory.evaluate(t)
    y, y_dot, R_WB = np.empty((K, m)), np.empty((K, m)), np.empty((K, 3, 3))
    e_rotation = {}
    com, momentum = np.empty((K, 3)), np.empty((K, 6))
    gjm, gjm_measures = GeneralizedJacobian(plant, tasks), np.empty((K, 2))
    for k in range(K):  # the fewest pydrake calls per sample: this loop is most of the cost
        plant.SetPositionsAndVelocities(context, x[k])
        column = 0
        for frame, kind, start in zip(frames, kinds, starts, strict=True):
            X_WE = frame.CalcPoseInWorld(context)
            V_WE = frame.CalcSpatialVelocityInWorld(context)
            if kind != "orientation":
                y[k, column : column + 3] = X_WE.translation()
                y_dot[k, column : column + 3] = V_WE.translational()
                column += 3
            if kind != "position":  # the orientation rows, R_d at the start of their block
                R_WE, r_d = X_WE.rotation().matrix(), start + (9 if kind == "pose" else 0)
                y[k, column : column + 3] = rotation_vector(R_WE)
                y_dot[k, column : column + 3] = V_WE.rotational()
                R_d = desired[k, r_d : r_d + 9].reshape(3, 3)
                e_rotation[(k, column)] = rotation_error(R_WE, R_d)
                column += 3
        R_WB[k] = plant.EvalBodyPoseInWorld(context, base).rotation().matrix()
        com[k], momentum[k] = com_and_momentum(plant, context)
        gjm_measures[k] = manipulability(gjm.calc(context)[0])
    e = y - y_d
    for (k, column), value in e_rotation.items():
        e[k, column : column + 3] = value
    euler = euler_xyz(np.moveaxis(R_WB, 0, -1)).T  # elementwise: all K samples at once
    return {
        "y": y,
        "y_dot": y_dot,
        "e": e,
        "euler_xyz": np.unwrap(euler, axis=0),
        "com": com,
        "momentum": momentum,
        "gjm_manipulability": gjm_measures[:, 0],
        "gjm_min_singular_value": gjm_measures[:, 1],
    }


def _meta(scenario: Scenario, wall_time: float) -> dict:
    return {
        "scenario": scenario_to_dict(scenario),
        "wall_time": wall_time,
        "versions": {
            "ffsat_drake": package_version("ffsat_drake"),
            "drake": package_version("drake"),
            "numpy": np.__version__,
            "python": platform.python_version(),
        },
    }


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "ScenarioDiagram",
    "build_diagram",
    "make_simulator",
    "check_scenario",
    "simulate",
    "run_to_end",
    "run_one",
]
