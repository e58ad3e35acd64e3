"""The parts of a scenario with a tumbling target (``Scenario.target``, issue #31).
:func:`for_target` puts them among a scenario's parts (``simulation.build_diagram`` calls it):

- :func:`add_capture_robot` (in place of ``parts.add_robot``): the discrete SAP plant with
  the robot and the object (``capture.add_capture_plant``, step ``capture.time_step``) and
  its inactive weld; after seeding, the object's pose and twist (``target.set_target_state``)
  and the weld off. The measurement chain starts at the whole plant's state (robot, then
  object: Drake orders the object's q and v after the robot's), so the joint sensor's noise is
  on the joints as before, and ``state``, ``q``, ``v`` and ``momentum`` are the stack's.
- :func:`add_grapple_task` (in place of ``parts.add_trajectory``): the end effector's
  position task follows the grapple frame as ``target.TargetPredictor`` predicts it from the
  object's measured state (``target.make_target_sensor``, "target_sensor", ``target.sensor``'s
  noise, default none; its noise logged as ``noise_target``, K x 13), latched every
  ``target.sensor.period``; with ``base_task: attitude``, the base's held attitude after it
  (:func:`with_base_task`).
- :func:`select_robot_state` (before the compensation): the robot's share of the measured
  state, which the controller's own model (the robot alone) reads.
- :func:`add_grasp`: the weld switched on by a Simulator monitor (``capture.GraspSwitch``;
  ``simulation.simulate`` runs the parts' monitors) and the logs ``phase`` (K; 0 approach,
  1 grasp, 2 detumble, 3 hold: ``capture.APPROACH``, ``GRASP``, ``DETUMBLE``, ``HOLD``;
  ``detumble_parts``), ``contact_force`` (K x 3, world [N], on the object), ``capture_event``
  ((t [s], |p_EH| [m], |v_EH| [m/s]) at the switch, NaN if there was none) and
  ``capture_closest`` ((t, |p_EH|, |v_EH|) at the smallest gap before the switch, and the
  slowest |v_EH| within the position tolerance: ``capture.ClosestApproach``). A run that ends
  without holding the object has the status ``capture.MISSED`` and says why
  (:func:`missed_grasp`); with ``capture.end: grasp`` it ends one log period after
  the weld holds (:func:`end_once_held`).

- after the grasp (``detumble_parts``): the hold law after ``parts.add_controller``
  (``add_detumble_law``) and the held object's model, the hold law's inputs and the phase's
  last change after :func:`add_grasp` (``add_held_object``).

``parts.PARTS`` stays the paper's sequence: a scenario without a target builds the diagram it
always did, and a caller's own parts list keeps working (its ``add_robot`` is found and
replaced).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, DiagramBuilder, EventStatus
from pydrake.systems.primitives import ConstantVectorSource, MatrixGain, Multiplexer

from ffsat_drake.builders import apply_payload, make_robot_plant, robot_args, trajectory_source
from ffsat_drake.capture import (
    DETUMBLE,
    HOLD_STEPS,
    CapturePhase,
    ContactForce,
    GraspSwitch,
    add_capture_plant,
)
from ffsat_drake.config import Scenario
from ffsat_drake.detumble_parts import add_detumble_law, add_held_object
from ffsat_drake.parts import (
    Part,
    _as,
    add_compensation,
    add_controller,
    add_loggers,
    add_robot,
    add_trajectory,
)
from ffsat_drake.plant import ModelError, set_default_joint_positions
from ffsat_drake.target import (
    GrappleReference,
    RigidBodyModel,
    TargetPredictor,
    add_target,
    make_target_sensor,
    predict_grapple,
    set_target_state,
)
from ffsat_drake.tasks import rotation_vector
from ffsat_drake.trajectory import UnreachableTrajectoryError, arm_reach


def for_target(scenario: Scenario, parts: Sequence[Part]) -> list[Part]:
    """``parts`` as a scenario with a target needs them (``simulation.build_diagram`` calls
    this; ``parts`` unchanged without a target): ``parts.add_robot`` replaced by
    :func:`add_capture_robot`, ``parts.add_trajectory`` by :func:`add_grapple_task`,
    :func:`select_robot_state` before ``parts.add_compensation`` and :func:`add_grasp` before
    ``parts.add_loggers`` (each found by identity: a caller's own parts stay where they are)."""
    if not scenario.target.present:
        return list(parts)
    replaced = {add_robot: [add_capture_robot], add_trajectory: [add_grapple_task],
                add_controller: [add_controller, add_detumble_law],
                add_compensation: [select_robot_state, add_compensation],
                add_loggers: [add_grasp, add_held_object, add_loggers]}  # fmt: skip
    return [new for part in parts for new in replaced.get(part, [part])]


def add_capture_robot(scenario: Scenario, *, builder: DiagramBuilder, wiring) -> None:
    """The robot and the object on the discrete SAP plant (the module's docstring), in place
    of ``parts.add_robot``; the payload too."""
    robot, target, capture = scenario.robot, scenario.target, scenario.capture
    built = add_capture_plant(
        builder,
        time_step=capture.time_step,
        contact=capture.contact,
        robot_model_file=robot.model_file or None,
        base_body=robot.base_body,
        end_effector_frame=robot.end_effectors[0].frame,
        target_model_file=target.model_file,
        target_body=target.body,
        grapple_frame=target.grapple_frame,
        position_tolerance=capture.grasp.position_tolerance,
        velocity_tolerance=capture.grasp.velocity_tolerance,
        robot_before_finalize=robot_args(scenario).get("before_finalize"),
    )
    plant = built.plant
    set_default_joint_positions(plant, robot.initial_joint_positions)
    wiring.plant, wiring.scene_graph, wiring.capture = plant, built.scene_graph, built
    wiring.measured_state = plant.get_state_output_port()
    wiring.log("state", plant.get_state_output_port())

    def initialize(root: Context) -> None:  # after seeding, which resets the parameters
        context = plant.GetMyMutableContextFromRoot(root)
        apply_payload(scenario, plant, context)
        set_target_state(
            plant,
            context,
            body=target.body,
            position=target.position,
            rpy=target.rpy,
            velocity=target.velocity,
            angular_velocity=target.angular_velocity,
        )
        built.grasp.activate(context, False)

    wiring.initializers.append(initialize)


def robot_state_selection(plant, target_body) -> np.ndarray:
    """The 0/1 matrix that picks the robot's state out of the whole plant's [q; v]: every
    position and velocity but the free object's, in the plant's order (that of a plant of the
    robot alone)."""
    nq, nv = plant.num_positions(), plant.num_velocities()
    q0, v0 = target_body.floating_positions_start(), target_body.floating_velocities_start_in_v()
    drop = set(range(q0, q0 + 7)) | {nq + i for i in range(v0, v0 + 6)}
    keep = [i for i in range(nq + nv) if i not in drop]
    return np.eye(nq + nv)[keep]


def select_robot_state(scenario: Scenario, *, builder: DiagramBuilder, wiring) -> None:
    """The robot's share of the measured state ("robot_state", Drake's ``MatrixGain`` with
    :func:`robot_state_selection`) ends the measurement chain so far: the compensation and
    the controller model the robot alone."""
    D = robot_state_selection(wiring.plant, wiring.capture.target_body)
    select = builder.AddNamedSystem("robot_state", MatrixGain(D))
    builder.Connect(wiring.measured_state, select.get_input_port())
    wiring.measured_state = select.get_output_port()


def add_grapple_task(scenario: Scenario, *, builder: DiagramBuilder, wiring) -> None:
    """In place of ``parts.add_trajectory``: the grapple frame's predicted motion as the end
    effector's desired trajectory (the target sensor, ``target.TargetPredictor``, then
    ``target.GrappleReference``), logged as ``y_d``'s source (:class:`LoggedTrajectory`).
    The target sensor is the last random system added (after the joint sensor's and the
    torque noise, before the base sensor's)."""
    plant, target = wiring.plant, scenario.target
    model = RigidBodyModel.from_plant(plant, body=target.body, grapple_frame=target.grapple_frame)
    sensor = target.sensor
    measurement = builder.AddSystem(
        make_target_sensor(
            position_noise=sensor.position_noise,
            attitude_noise=sensor.attitude_noise,
            angular_velocity_noise=sensor.angular_velocity_noise,
            velocity_noise=sensor.velocity_noise,
            sample_period=sensor.period,
        )
    )
    builder.Connect(
        plant.get_state_output_port(wiring.capture.target_instance),
        measurement.GetInputPort("signal"),
    )
    wiring.log("noise_target", measurement.GetOutputPort("noise"), _as("noise_target"))
    predictor = builder.AddNamedSystem(
        "target_predictor", TargetPredictor(model=model, period=sensor.period)
    )
    builder.Connect(
        measurement.GetOutputPort("noisy_signal"), predictor.GetInputPort("measured_state")
    )
    reference = builder.AddNamedSystem("trajectory", GrappleReference())
    for name in ("grapple_pose", "grapple_twist", "grapple_acceleration"):
        builder.Connect(predictor.GetOutputPort(name), reference.GetInputPort(name))
    port = with_base_task(
        scenario, builder=builder, port=reference.GetOutputPort("desired_trajectory")
    )
    builder.Connect(port, wiring.controller.GetInputPort("desired_trajectory"))
    wiring.trajectory = LoggedTrajectory(wiring)
    wiring.initializers.append(wiring.trajectory.initialize)
    wiring.log("desired_trajectory", port)


def with_base_task(scenario: Scenario, *, builder: DiagramBuilder, port) -> object:
    """The end effector's desired trajectory ``port`` followed by the base's held attitude
    (``Scenario.base_task``: "attitude", held at its start as ``builders.trajectory_source``
    holds it; a constant, "base_reference"), stacked ("grapple_and_base"): the tasks' order.
    ``port`` itself without a base task."""
    if scenario.base_task == "none":
        return port
    source = trajectory_source(scenario)
    desired = source.GetOutputPort("desired_trajectory").Eval(source.CreateDefaultContext())
    held = builder.AddNamedSystem("base_reference", ConstantVectorSource(desired[port.size() :]))
    stack = builder.AddNamedSystem(
        "grapple_and_base", Multiplexer([port.size(), held.get_output_port().size()])
    )
    builder.Connect(port, stack.get_input_port(0))
    builder.Connect(held.get_output_port(), stack.get_input_port(1))
    return stack.get_output_port()


class LoggedTrajectory:
    """A position task's desired trajectory as it was logged ("desired_trajectory"), in the
    place of a ``trajectory.DesiredTrajectorySource`` for ``simulation``'s results
    (``evaluate``, ``outputs``): a target's grapple frame has no closed form. Read at the log's
    own sample times (the state's: the same ``log_period``), from the run's root context
    (:meth:`initialize` keeps it)."""

    def __init__(self, wiring):
        self._wiring, self._root = wiring, None

    def initialize(self, root: Context) -> None:
        self._root = root

    def evaluate(self, t: np.ndarray) -> np.ndarray:
        log = self._wiring.loggers["desired_trajectory"].FindLog(self._root)
        if not np.array_equal(log.sample_times(), np.atleast_1d(t)):
            raise RuntimeError("the logged desired trajectory is read at its own sample times")
        return log.data().T

    def outputs(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        samples = self.evaluate(t)
        if samples.shape[1] == 9:
            return samples[:, :3], samples[:, 3:6]
        # The base's held attitude after the position (with_base_task): R_d, ω_d, α_d.
        r_d = np.array([rotation_vector(R.reshape(3, 3)) for R in samples[:, 9:18]])
        return np.hstack([samples[:, :3], r_d]), np.hstack([samples[:, 3:6], samples[:, 18:21]])


def add_grasp(scenario: Scenario, *, builder: DiagramBuilder, wiring) -> None:
    """The weld's switch (a monitor), the phase and the contact force on the object, logged
    (the module's docstring)."""
    built = wiring.capture
    phase = builder.AddNamedSystem("capture_phase", CapturePhase())
    force = builder.AddNamedSystem(
        "contact_force",
        ContactForce(
            plant=wiring.plant,
            body=built.target_body,
            inspector=wiring.scene_graph.model_inspector(),
        ),
    )
    builder.Connect(
        wiring.plant.get_contact_results_output_port(), force.GetInputPort("contact_results")
    )
    switch = GraspSwitch(grasp=built.grasp, phase=phase, time_step=scenario.capture.time_step)
    wiring.monitors.append(switch)
    if scenario.capture.end == "grasp":
        wiring.monitors.append(end_once_held(switch, log_period=scenario.log_period))

    def phases(samples: np.ndarray) -> dict[str, np.ndarray]:
        event = np.full(3, np.nan) if switch.event is None else np.array(switch.event)
        return {
            "phase": samples[:, 0],
            "capture_event": event,
            "capture_closest": switch.closest.as_array(),
        }

    wiring.log("phase", phase.GetOutputPort("phase"), phases)
    wiring.log("contact_force", force.GetOutputPort("contact_force"), _as("contact_force"))


def end_once_held(switch: GraspSwitch, *, log_period: float):
    """A Simulator monitor (after ``switch`` among ``simulate``'s) that ends the run one
    ``log_period`` after the weld holds (``switch.hold_after``: :data:`capture.HOLD_STEPS`
    plant steps after its switch), so that the logs' last sample has the phase
    ``capture.DETUMBLE`` (``capture.end: grasp``); ``simulate`` returns the results up to there."""
    hold_after = switch.hold_after + log_period

    def monitor(root: Context) -> EventStatus:
        if switch.event is not None and root.get_time() >= switch.event[0] + hold_after * (
            1 - 1e-9
        ):
            return EventStatus.ReachedTermination(None, "the grasp holds (capture.end: grasp)")
        return EventStatus.DidNothing()

    return monitor


def missed_grasp(scenario: Scenario, results: dict) -> str | None:
    """Why a run with a target ended without holding the object (None if it holds it, or
    has no target): no weld switch by the end (the closest gap, the relative speed then, and
    the slowest relative speed within the position tolerance, from ``capture_closest``), or a
    switch too late for the hold (``phase`` not yet ``capture.DETUMBLE`` at the end). Drake's weld
    never breaks once on (no force limits it), so a grasp is never lost after the hold."""
    if "capture_event" not in results:
        return None
    t_end = scenario.duration
    t_grasp = float(results["capture_event"][0])
    weld = scenario.capture.grasp
    if np.isfinite(t_grasp):
        if results["phase"][-1] >= DETUMBLE:
            return None
        return (
            f"the weld was switched on at t = {t_grasp:.4g} s, less than {HOLD_STEPS} plant "
            f"steps before the run's end at {t_end:.4g} s: not held yet"
        )
    t, gap, speed, slowest = (float(x) for x in results["capture_closest"])
    within = (
        f"the slowest within {weld.position_tolerance:g} m was {slowest:.3g} m/s"
        if np.isfinite(slowest)
        else f"never within {weld.position_tolerance:g} m"
    )
    return (
        f"no grasp by t = {t_end:.4g} s: closest gap {gap:.3g} m (at t = {t:.4g} s), relative "
        f"speed {speed:.3g} m/s there; {within} (tolerances {weld.position_tolerance:g} m, "
        f"{weld.velocity_tolerance:g} m/s)"
    )


#: How often :func:`check_target_reach` looks at the predicted grapple frame [s] (the slowest
#: arm-relative motion the check can miss is the object's speed times this).
REACH_CHECK_STEP = 0.01


def check_target_reach(scenario: Scenario, *, margin: float) -> None:
    """ModelError if the target's model file does not load or lacks its body or grapple frame
    (``target.add_target``); UnreachableTrajectoryError if the grapple frame's origin,
    predicted as a torque-free body from the object's initial pose and twist
    (``target.predict_grapple``), never comes within the arm's reach minus ``margin`` of its
    mount (``trajectory.arm_reach`` at the initial pose) during the run, looked at every
    :data:`REACH_CHECK_STEP`. Necessary, not sufficient, as for a path: the base recoils as
    the arm moves. Nothing without a target."""
    target = scenario.target
    if not target.present:
        return
    robot = make_robot_plant(scenario)
    frame = scenario.robot.end_effectors[0].frame
    p_WJ1, reach = arm_reach(robot, robot.CreateDefaultContext(), frame)
    alone = MultibodyPlant(0.0)
    try:
        add_target(alone, model_file=target.model_file, body=target.body,
                   grapple_frame=target.grapple_frame)  # fmt: skip
    except ValueError as e:  # the file, its body or its frame: one line, before any run
        raise ModelError(f"target: {e}") from None
    alone.Finalize()
    model = RigidBodyModel.from_plant(alone, body=target.body, grapple_frame=target.grapple_frame)
    X_WT = RigidTransform(RollPitchYaw(target.rpy), target.position)
    V_WT = SpatialVelocity(np.asarray(target.angular_velocity), np.asarray(target.velocity))
    times = np.arange(0.0, scenario.duration + REACH_CHECK_STEP / 2, REACH_CHECK_STEP)
    p_WG = np.array([m.X_WG.translation() for m in predict_grapple(model, X_WT, V_WT, times)])
    distance = np.linalg.norm(p_WG - p_WJ1, axis=1)
    nearest = int(np.argmin(distance))
    if distance[nearest] > reach - margin:
        raise UnreachableTrajectoryError(
            f"target: its grapple frame {target.grapple_frame!r} comes no nearer than "
            f"{distance[nearest]:.3f} m to the arm's mount at {np.round(p_WJ1, 3).tolist()} in "
            f"the run (at t = {times[nearest]:.3g} s), beyond the reach of {frame!r}, "
            f"{reach:.3f} m minus the margin {margin:.3f} m"
        )


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "for_target",
    "add_capture_robot",
    "add_grapple_task",
    "select_robot_state",
    "add_grasp",
    "robot_state_selection",
    "check_target_reach",
    "missed_grasp",
    "end_once_held",
    "LoggedTrajectory",
    "with_base_task",
]
