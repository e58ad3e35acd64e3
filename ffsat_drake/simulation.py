"""The simulation layer (``docs/architecture.md``): builds the closed-loop diagram of one
Scenario, simulates it, and returns the results arrays.

The data flow::

    trajectory ─(y_d, ẏ_d, ÿ_d)──────────────────────────┐
    plant.state ─► measurement_noise ─(estimated_state)─► controller ─u_cmd─► torque_noise ─u─►
    plant.actuation

A worker process builds everything from the plain Scenario value: nothing here pickles pydrake.
"""

from __future__ import annotations

import json
import platform
import time
from collections.abc import Callable, MutableMapping
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorStatus
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, EventStatus, System
from pydrake.systems.primitives import (
    DiscreteTimeDelay,
    LogVectorOutput,
    Saturation,
    VectorLogSink,
)

from ffsat_drake.builders import (
    apply_payload,
    circle_source,
    make_base_sensor,
    make_compensation,
    make_controller,
    make_joint_sensor,
    make_robot_plant,
    payload_frame,
    robot_args,
    trajectory_source,
)
from ffsat_drake.config import (
    ConfigError,
    Encoder,
    GjmRmrc,
    GjmTranspose,
    IoDecoupling,
    JointPd,
    Scenario,
    scenario_to_dict,
)
from ffsat_drake.control import check_task_count
from ffsat_drake.estimators.lowpass import (
    joint_rate_filter_is_stable,
    smallest_stable_joint_rate_cutoff,
)
from ffsat_drake.gjm import GeneralizedJacobian, manipulability
from ffsat_drake.noise import make_torque_noise, seed_context
from ffsat_drake.plant import (
    ModelError,
    add_satellite,
    base_body_of,
    com_and_momentum,
    euler_xyz,
    joint_names,
    joint_state_indices,
    set_default_joint_positions,
)
from ffsat_drake.sensors import JointEncoders
from ffsat_drake.tasks import (
    desired_starts,
    num_outputs,
    output_names,
    rotation_error,
    rotation_vector,
)
from ffsat_drake.trajectory import DesiredTrajectorySource, check_reachable
from ffsat_drake.util import package_version

#: The reach check's margin [m]: the path must stay this far inside the arm's reach.
REACH_MARGIN = 0.05


@dataclass
class ScenarioDiagram:
    """The built diagram and the handles a caller needs to run, inspect or extend it
    (``diagram`` is None while ``add_extras`` runs, before the build)."""

    diagram: Diagram | None
    plant: MultibodyPlant
    scene_graph: SceneGraph
    controller: System  # an InputOutputDecouplingController unless build_diagram got another
    trajectory: DesiredTrajectorySource
    loggers: dict[str, VectorLogSink]


def build_diagram(
    scenario: Scenario,
    *,
    controller: System | None = None,
    add_extras: Callable[[DiagramBuilder, ScenarioDiagram], None] | None = None,
) -> ScenarioDiagram:
    """Plant, controller, noise, trajectory and loggers for ``scenario``, wired as in the module
    docstring.
    ``controller`` replaces the scenario's InputOutputDecouplingController (another law, or a
    stand-in as in ``benchmarks/bench_speed.py``): any system with the input ports
    ``estimated_state``, ``desired_trajectory`` and the output ports ``actuation``,
    ``tracking_error``, ``condition_number``. ``add_extras(builder, handles)`` is called before
    the build, to add more (a visualiser, a logger) to the same diagram."""
    builder = DiagramBuilder()
    plant, scene_graph = add_satellite(builder, **robot_args(scenario))
    # The base starts at rest at the origin, identity orientation.
    set_default_joint_positions(plant, scenario.robot.initial_joint_positions)
    controller = builder.AddNamedSystem("controller", controller or make_controller(scenario))
    noise = scenario.noise
    measurement_noise = builder.AddSystem(make_joint_sensor(scenario, plant))
    torque_noise = builder.AddSystem(
        make_torque_noise(plant, delta_u=noise.delta_u, sample_period=noise.period)
    )
    trajectory = builder.AddNamedSystem("trajectory", trajectory_source(scenario))
    builder.Connect(plant.get_state_output_port(), measurement_noise.GetInputPort("signal"))
    measured_state = measurement_noise.GetOutputPort("noisy_signal")
    base_sensor = make_base_sensor(scenario, plant)  # None: the true base state (the paper's)
    if base_sensor is not None:
        base_sensor = builder.AddNamedSystem("base_sensor", base_sensor)
        builder.Connect(measured_state, base_sensor.GetInputPort("signal"))
        measured_state = base_sensor.GetOutputPort("noisy_signal")
    if scenario.measurement_delay:  # the measurement reaches the controller k periods late
        # A delay of k - 1 steps: sampled at the ticks, it is read at the next tick, which adds
        # the k-th period (a tick's updates read each other's states from before the tick).
        delay = builder.AddNamedSystem(
            "measurement_delay",
            DiscreteTimeDelay(
                update_sec=scenario.controller.period,
                delay_time_steps=scenario.measurement_delay - 1,
                vector_size=plant.num_multibody_states(),
            ),
        )
        builder.Connect(measured_state, delay.get_input_port())
        measured_state = delay.get_output_port()
    compensation = make_compensation(scenario)  # None for NoCompensation (the paper)
    if compensation is not None:  # a filter or estimator between the sensors and the controller
        compensation = builder.AddNamedSystem("compensation", compensation)
        builder.Connect(measured_state, compensation.GetInputPort("measured_state"))
        if compensation.HasInputPort("actuation"):  # the Kalman filter: the commanded torque
            builder.Connect(
                controller.GetOutputPort("actuation"), compensation.GetInputPort("actuation")
            )
        measured_state = compensation.GetOutputPort("estimated_state")
    builder.Connect(measured_state, controller.GetInputPort("estimated_state"))
    builder.Connect(
        trajectory.GetOutputPort("desired_trajectory"),
        controller.GetInputPort("desired_trajectory"),
    )
    builder.Connect(controller.GetOutputPort("actuation"), torque_noise.GetInputPort("signal"))
    applied = torque_noise.GetOutputPort("noisy_signal")
    if scenario.torque_limit:  # the actuators' limit, after the noise: u is what is applied
        n, limit = plant.num_actuators(), scenario.torque_limit
        saturation = builder.AddNamedSystem(
            "torque_limit", Saturation(np.full(n, -limit), np.full(n, limit))
        )
        builder.Connect(applied, saturation.get_input_port())
        applied = saturation.get_output_port()
    builder.Connect(applied, plant.get_actuation_input_port())

    logged = {
        "state": plant.get_state_output_port(),
        "e_controller": controller.GetOutputPort("tracking_error"),
        "u_cmd": controller.GetOutputPort("actuation"),
        "u": applied,
        "measurement_noise": measurement_noise.GetOutputPort("noise"),
        "noise_u": torque_noise.GetOutputPort("noise"),
        "cond_G": controller.GetOutputPort("condition_number"),
    }
    if base_sensor is not None:
        logged["noise_base"] = base_sensor.GetOutputPort("noise")
    if controller.HasOutputPort("min_singular_value"):
        logged["sigma_min_G"] = controller.GetOutputPort("min_singular_value")
    loggers = {}
    for key, port in logged.items():
        loggers[key] = LogVectorOutput(port, builder, publish_period=scenario.log_period)
        loggers[key].set_name(f"{key}_logger")
    built = ScenarioDiagram(None, plant, scene_graph, controller, trajectory, loggers)
    if add_extras is not None:
        add_extras(builder, built)
    built.diagram = builder.Build()
    built.diagram.set_name(f"scenario_{scenario.id}")
    return built


def make_simulator(built: ScenarioDiagram, scenario: Scenario) -> Simulator:
    """A Simulator for the built diagram with the scenario's integrator settings and noise seed
    (the one place both are applied). Not yet initialised."""
    simulator = Simulator(built.diagram)
    ApplySimulatorConfig(scenario.simulator_config, simulator)
    root = simulator.get_mutable_context()
    seed_context(built.diagram, root, scenario.seed)
    sensor = built.diagram.GetSubsystemByName("measurement_noise")
    if isinstance(sensor, JointEncoders):  # its calibration offset is a parameter
        sensor.set_offsets(root)
    apply_payload(scenario, built.plant, built.plant.GetMyMutableContextFromRoot(root))
    if built.diagram.HasSubsystemNamed("measurement_delay"):
        # Until k periods have passed, the delay holds the initial state (not Drake's zeros, a
        # state with a zero quaternion): the robot was at rest there before t = 0.
        delay = built.diagram.GetSubsystemByName("measurement_delay")
        x0 = built.plant.GetPositionsAndVelocities(built.plant.GetMyContextFromRoot(root))
        delay.GetMyMutableContextFromRoot(root).SetDiscreteState(
            np.tile(x0, scenario.measurement_delay)  # its k slots
        )
    return simulator


def check_scenario(scenario: Scenario) -> None:
    """The checks done before any simulation: the model loads and is a free-floating robot with
    the named joints and frames, it has as many actuated joints as the tasks have outputs, and
    every end effector's path is reachable from the initial pose. Raises ModelError,
    ValueError or UnreachableTrajectoryError."""
    plant = make_robot_plant(scenario)
    check_task_count(num_outputs(scenario.robot.tasks()), plant.num_actuators())
    if not plant.HasFrameNamed(payload_frame(scenario)):
        raise ModelError(f"payload.frame = {scenario.payload.frame!r}: the model has no such frame")
    context = plant.CreateDefaultContext()
    for e in scenario.robot.end_effectors:
        check_reachable(
            plant, context, circle_source(e.trajectory), margin=REACH_MARGIN, frame_name=e.frame
        )
    _check_joint_rate_filter(scenario, plant, context)
    _check_joint_servo(scenario, plant, context)


#: |λ| up to this above 1 is a neutral mode, not growth: a joint position the law leaves free
#: (a redundant arm's null space under RMRC or the transposed PD) has λ = 1 to rounding.
NEUTRAL_MODE = 1e-9


def _check_joint_servo(scenario: Scenario, plant: MultibodyPlant, context: Context) -> None:
    """ConfigError if a baseline's gains make its sampled joint loop unstable on the robot, at
    the initial pose: linearised, H* q̈_r = −P q_r − D q̇_r (H* the joints' inertia with the base
    free, ``GeneralizedJacobian.generalized_inertia``) with u held over each period, P and D
    the law's (joint PD: k_p, k_d; RMRC: k_v k J*⁺J*, k_v; transposed PD: J*ᵀk_pJ*,
    J*ᵀk_dJ* + k_v), stable iff the transition's eigenvalues lie in the unit circle. The
    lightest joint mode I sets the bound: a rate gain d needs d·period/I < 2."""
    c = scenario.controller
    if not isinstance(c, (JointPd, GjmRmrc, GjmTranspose)):
        return
    gjm = GeneralizedJacobian(plant, scenario.robot.tasks())
    H, (J, _) = gjm.generalized_inertia(context), gjm.calc(context)
    n, h = H.shape[0], c.period
    eye = np.eye(n)
    if isinstance(c, JointPd):
        P, D, rate_gains = c.kp * eye, c.kd * eye, f"kd = {c.kd!r}"
    elif isinstance(c, GjmRmrc):
        P, D, rate_gains = c.kv * c.k * np.linalg.pinv(J) @ J, c.kv * eye, f"kv = {c.kv!r}"
    else:
        P, D = c.kp * J.T @ J, c.kd * J.T @ J + c.kv * eye
        rate_gains = f"kd = {c.kd!r}, kv = {c.kv!r}"
    H_inv = np.linalg.inv(H)
    A = np.block([[eye, h * eye], [np.zeros((n, n)), eye]])
    A -= np.vstack([0.5 * h * h * H_inv, h * H_inv]) @ np.hstack([P, D])
    radius = np.abs(np.linalg.eigvals(A)).max()
    if radius <= 1.0 + NEUTRAL_MODE:
        return
    lightest = np.linalg.eigvalsh(H)[0]
    raise ConfigError(
        f"scenario {scenario.id}: controller !{type(c).__name__} {rate_gains}: makes the "
        f"sampled joint loop unstable on this robot (spectral radius {radius:.3g} at the initial "
        f"pose): its lightest joint mode with the base free, {lightest:.3g} kg m², needs a joint "
        f"damping below about 2 x {lightest:.3g} / {h:g} s = {2 * lightest / h:.3g} N m s/rad"
    )


def _check_joint_rate_filter(scenario: Scenario, plant: MultibodyPlant, context: Context) -> None:
    """ConfigError if the encoders' rate filter (``velocity_cutoff``) makes the paper's loop
    unstable at the initial pose (``estimators.lowpass.joint_rate_filter_is_stable``; a square
    J* only: a redundant arm is not checked)."""
    sensor, controller = scenario.joint_sensor, scenario.controller
    if not (
        isinstance(sensor, Encoder)
        and sensor.velocity == "differentiated"
        and sensor.velocity_cutoff > 0
        and isinstance(controller, IoDecoupling)
    ):
        return
    G = GeneralizedJacobian(plant, scenario.robot.tasks()).rate_amplification(context)
    if G is None:
        return
    gains = {"kp": controller.kp, "kd": controller.kd, "period": controller.period}
    if joint_rate_filter_is_stable(cutoff=sensor.velocity_cutoff, amplification=G, **gains):
        return
    least = smallest_stable_joint_rate_cutoff(amplification=G, **gains)
    raise ConfigError(
        f"scenario {scenario.id}: joint_sensor.velocity_cutoff = {sensor.velocity_cutoff!r}: "
        "makes the loop unstable at the initial pose (the filtered joint rates lag the true "
        f"base twist, and J_m J*^-1 multiplies the lag by up to "
        f"{np.abs(np.linalg.eigvals(G)).max():.3g}); use "
        + (f"at least {least:.4g} rad/s or 0 (no filter)" if least else "0 (no filter)")
    )


#: How often ``simulate``'s ``report`` hears of the simulated time: this fraction of the run.
REPORT_FRACTION = 0.005


class WallTimeLimit(RuntimeError):
    """A run stopped by its wall-clock budget (``simulate``'s ``max_wall_time``)."""


def simulate(
    scenario: Scenario,
    *,
    report: Callable[[float], None] | None = None,
    max_wall_time: float = 0.0,
) -> dict[str, np.ndarray]:
    """Runs ``scenario`` and returns the results arrays (the README lists them), ``meta``
    included. ``report(t)``, if given, hears of the simulated time t every
    :data:`REPORT_FRACTION` of the duration. ``max_wall_time`` [s] > 0 bounds the run's wall
    time (0: none): a run still going then raises WallTimeLimit, which says how far it got.
    Both are a Simulator monitor: it changes no step.

    Raises SingularityError (from the controller) if the arm reaches a dynamic singularity.
    """
    start = time.perf_counter()
    built = build_diagram(scenario)
    simulator = make_simulator(built, scenario)
    context = simulator.get_context()
    if report is not None or max_wall_time > 0:
        step = REPORT_FRACTION * scenario.duration
        due = [0.0]

        def monitor(monitored: Context) -> EventStatus:
            t = monitored.get_time()
            if report is not None and t >= due[0]:
                due[0] = t + step
                report(t)
            if max_wall_time > 0 and time.perf_counter() - start > max_wall_time:
                return EventStatus.ReachedTermination(None, "the wall-time limit")
            return EventStatus.Succeeded()

        simulator.set_monitor(monitor)
    simulator.Initialize()
    status = simulator.AdvanceTo(scenario.duration)
    if status.reason() == SimulatorStatus.ReturnReason.kReachedTerminationCondition:
        raise _wall_time_limit(simulator, scenario, max_wall_time)
    logs = {key: logger.FindLog(context) for key, logger in built.loggers.items()}
    timer = getattr(built.controller, "compute_time", None)  # a stand-in may have none
    ticks, seconds = timer() if timer else (0, 0.0)
    results = _post_process(built, logs, scenario)
    meta = _meta(scenario, time.perf_counter() - start)
    meta["controller"] = {"evaluations": ticks, "seconds": seconds}
    results["meta"] = np.array(json.dumps(meta))
    return results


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


def run_one(
    scenario: Scenario,
    times: MutableMapping | None = None,
    key=None,
    *,
    max_wall_time: float = 0.0,
) -> dict:
    """Simulates one scenario; never raises for a failed simulation (the error is returned), so
    a worker's failure is recorded and the others go on: {"id", "status" ("ok", "failed", or
    "stopped" by ``max_wall_time`` [s] > 0, ``simulate``'s), "results" (if ok), "error" (if
    not), "wall_time"}. With ``times`` (a mapping shared with the caller, e.g. a
    ``multiprocessing.Manager().dict()``), ``times[key]`` follows the simulated time (``key``
    defaults to the scenario id), for a progress display."""
    start = time.perf_counter()
    report = None
    if times is not None:
        key = scenario.id if key is None else key

        def report(t: float) -> None:
            times[key] = t

    try:
        results = simulate(scenario, report=report, max_wall_time=max_wall_time)
    except Exception as e:  # noqa: BLE001 - a failed scenario is data, not a crash
        return {
            "id": scenario.id,
            "status": "stopped" if isinstance(e, WallTimeLimit) else "failed",
            "error": f"{type(e).__name__}: {e}",
            "wall_time": time.perf_counter() - start,
        }
    return {
        "id": scenario.id,
        "status": "ok",
        "results": results,
        "wall_time": time.perf_counter() - start,
    }


def _post_process(built: ScenarioDiagram, logs, scenario: Scenario) -> dict[str, np.ndarray]:
    """The true tracking error, base orientation, COM, momentum and the Generalized Jacobian's
    manipulability and σ_min (``gjm``) from the logged true state."""
    plant = built.plant
    nq = plant.num_positions()
    t = logs["state"].sample_times()
    x = logs["state"].data().T
    q, v = x[:, :nq], x[:, nq:]
    context = plant.CreateDefaultContext()
    apply_payload(scenario, plant, context)  # the true system, payload included
    tasks = scenario.robot.tasks()
    frames = [plant.GetFrameByName(task.frame) for task in tasks]
    poses = [task.kind == "pose" for task in tasks]
    starts = desired_starts(tasks)
    base = base_body_of(plant)
    K, m = len(t), num_outputs(tasks)
    desired = built.trajectory.evaluate(t)
    y_d, yd_dot = built.trajectory.outputs(t)
    y, y_dot, R_WB = np.empty((K, m)), np.empty((K, m)), np.empty((K, 3, 3))
    e_rotation = {}
    com, momentum = np.empty((K, 3)), np.empty((K, 6))
    gjm, gjm_measures = GeneralizedJacobian(plant, tasks), np.empty((K, 2))
    for k in range(K):  # the fewest pydrake calls per sample: this loop is most of the cost
        plant.SetPositionsAndVelocities(context, x[k])
        column = 0
        for frame, pose, start in zip(frames, poses, starts, strict=True):
            X_WE = frame.CalcPoseInWorld(context)
            V_WE = frame.CalcSpatialVelocityInWorld(context)
            y[k, column : column + 3] = X_WE.translation()
            y_dot[k, column : column + 3] = V_WE.translational()
            if pose:
                R_WE = X_WE.rotation().matrix()
                y[k, column + 3 : column + 6] = rotation_vector(R_WE)
                y_dot[k, column + 3 : column + 6] = V_WE.rotational()
                R_d = desired[k, start + 9 : start + 18].reshape(3, 3)
                e_rotation[(k, column + 3)] = rotation_error(R_WE, R_d)
            column += 6 if pose else 3
        R_WB[k] = plant.EvalBodyPoseInWorld(context, base).rotation().matrix()
        com[k], momentum[k] = com_and_momentum(plant, context)
        gjm_measures[k] = manipulability(gjm.calc(context)[0])
    e = y - y_d
    for (k, column), value in e_rotation.items():
        e[k, column : column + 3] = value
    euler = euler_xyz(np.moveaxis(R_WB, 0, -1)).T  # elementwise: all K samples at once
    joints = joint_state_indices(plant)
    n = len(joints) // 2
    measurement_noise = logs["measurement_noise"].data().T[:, joints]
    results = {
        "t": t,
        "y": y,
        "y_d": y_d,
        "e": e,
        "e_dot": y_dot - yd_dot,
        "e_controller": logs["e_controller"].data().T,
        "task_names": np.array(output_names(tasks)),
        "q": q,
        "v": v,
        "q_names": np.array(plant.GetPositionNames(add_model_instance_prefix=False)),
        "v_names": np.array(plant.GetVelocityNames(add_model_instance_prefix=False)),
        "joint_names": np.array(joint_names(plant)),
        "euler_xyz": np.unwrap(euler, axis=0),
        "u_cmd": logs["u_cmd"].data().T,
        "u": logs["u"].data().T,
        "noise_q": measurement_noise[:, :n],
        "noise_v": measurement_noise[:, n:],
        "noise_u": logs["noise_u"].data().T,
        "com": com,
        "momentum": momentum,
        "cond_G": logs["cond_G"].data()[0],
        "gjm_manipulability": gjm_measures[:, 0],
        "gjm_min_singular_value": gjm_measures[:, 1],
    }
    if "noise_base" in logs:
        results["noise_base"] = logs["noise_base"].data().T
    if "sigma_min_G" in logs:
        results["sigma_min_G"] = logs["sigma_min_G"].data()[0]
    return results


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
