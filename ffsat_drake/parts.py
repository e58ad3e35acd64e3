"""The parts of a scenario's diagram, each added by one function (Drake's ``Apply*Config(config,
builder)`` idiom, as in its ``examples/hardware_sim``): a part builds its systems from its
settings (``builders``), adds and names them, wires them to what the parts before it left in the
:class:`ScenarioDiagram`, says which ports to log and how each log becomes results arrays, and
registers what must be set in the context after the noise is seeded. ``simulation.build_diagram``
calls :data:`PARTS` in order; ``simulation.make_simulator`` runs the registered initialisers
without knowing what they are. A caller adds its own part by passing a longer sequence.

Each part has the signature ``part(scenario, *, builder, wiring)``. The chains the parts
extend, with the systems' names::

    plant.state ─► measurement_noise ─► [base_sensor] ─► [measurement_delay] ─► [compensation]
      ▲            (the joint sensor)        │                                         │
      │                                      └► [payload_estimator] ─► [payload_model] ┤
      │                                                  trajectory ─► controller ◄────┘
      │                                                                    │ u_cmd (also read
      └─ plant ◄─ [wheel_limits] ◄─ [torque_limit] ◄─ torque_noise ◄───────┘ by a Kalman filter)
          ▲                                                                │ base wrench rows
          └── spatial forces ◄─ [thrusters] ◄─ [thrust_allocation] ◄───────┘ (split_command)

``[...]``: only when the scenario asks for it. Order matters: Drake seeds the random sources in
the order they were added (``noise.seed_context``), so the joint sensor's noise, the torque noise
and the base sensor's keep this order (and every system its name), or the noise streams change.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    EventStatus,
    OutputPort,
    System,
)
from pydrake.systems.primitives import (
    Demultiplexer,
    DiscreteTimeDelay,
    Integrator,
    LogVectorOutput,
    MatrixGain,
    Multiplexer,
    Saturation,
    VectorLogSink,
)

from ffsat_drake.actuators import G0, Thrusters, WheelLimits, wheels_instance
from ffsat_drake.builders import (
    apply_payload,
    make_base_sensor,
    make_compensation,
    make_controller,
    make_joint_sensor,
    make_thrust_allocation,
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
    thrust_rows,
)
from ffsat_drake.gjm import GeneralizedJacobian
from ffsat_drake.identification_parts import add_identification
from ffsat_drake.loop_analysis import (
    joint_rate_filter_is_stable,
    joint_servo_spectral_radius,
    smallest_stable_joint_rate_cutoff,
)
from ffsat_drake.noise import make_torque_noise
from ffsat_drake.plant import add_satellite, joint_state_indices, set_default_joint_positions
from ffsat_drake.trajectory import DesiredTrajectorySource, ExcitedTrajectorySource

#: How a log becomes results arrays: its samples (K x size) -> {name: array}.
ToResults = Callable[[np.ndarray], dict[str, np.ndarray]]


@dataclass
class ScenarioDiagram:
    """The handles the parts share while they are added, and the built diagram after
    (``diagram`` is None until ``simulation.build_diagram`` builds it).

    ``measured_state`` and ``actuation`` are the two chains' ends so far: a part between the
    sensors and the controller reads ``measured_state`` and replaces it with its own output (the
    controller reads the last); one between the controller and the plant does the same with
    ``actuation`` (the plant receives the last). ``initializers`` run in order on the root
    context after seeding (``simulation.make_simulator``)."""

    diagram: Diagram | None = None
    plant: MultibodyPlant | None = None
    scene_graph: SceneGraph | None = None
    controller: System | None = None  # an InputOutputDecouplingController unless replaced
    trajectory: DesiredTrajectorySource | ExcitedTrajectorySource | None = None
    measured_state: OutputPort | None = None
    actuation: OutputPort | None = None
    payload_model: OutputPort | None = None  # an identified payload (identification_parts)
    logged: dict[str, OutputPort] = field(default_factory=dict)
    to_results: dict[str, ToResults] = field(default_factory=dict)
    loggers: dict[str, VectorLogSink] = field(default_factory=dict)
    initializers: list[Callable[[Context], None]] = field(default_factory=list)
    #: Simulator monitors ``simulation.simulate`` runs after every step (a grasp's switch).
    monitors: list[Callable[[Context], EventStatus]] = field(default_factory=list)
    capture: object | None = None  # a capture.CapturePlant when the scenario has a target

    def log(self, key: str, port: OutputPort, to_results: ToResults | None = None) -> None:
        """Logs ``port`` as ``key`` (every ``log_period``); ``to_results`` makes the log's
        samples results arrays (None: the log is read by ``simulation`` itself)."""
        self.logged[key] = port
        if to_results is not None:
            self.to_results[key] = to_results


def add_robot(scenario: Scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram) -> None:
    """The simulated robot (``Scenario.robot``) at its initial joint positions, the base at rest
    at the origin, and the payload it holds (``Scenario.payload``: mass properties are context
    parameters, set after seeding). Starts both chains at the plant; logs its state."""
    plant, scene_graph = add_satellite(builder, **robot_args(scenario))
    set_default_joint_positions(plant, scenario.robot.initial_joint_positions)
    wiring.plant, wiring.scene_graph = plant, scene_graph
    wiring.measured_state = plant.get_state_output_port()
    wiring.log("state", plant.get_state_output_port())

    def payload(root: Context) -> None:
        apply_payload(scenario, plant, plant.GetMyMutableContextFromRoot(root))

    wiring.initializers.append(payload)


def add_controller(
    scenario: Scenario,
    *,
    builder: DiagramBuilder,
    wiring: ScenarioDiagram,
    system: System | None = None,
) -> None:
    """The control law (``Scenario.controller``; ``system`` replaces it: any system with the
    controller's ports, ``docs/architecture.md``), named "controller". Its torque starts the
    actuation chain; its tracking error, torque, condition number and (if it has one) σ_min are
    logged."""
    controller = builder.AddNamedSystem("controller", system or make_controller(scenario))
    wiring.controller = controller
    wiring.actuation = controller.GetOutputPort("actuation")
    wiring.log("e_controller", controller.GetOutputPort("tracking_error"), _as("e_controller"))
    wiring.log("u_cmd", wiring.actuation, _as("u_cmd"))
    wiring.log("cond_G", controller.GetOutputPort("condition_number"), _scalar("cond_G"))
    if controller.HasOutputPort("min_singular_value"):
        port = controller.GetOutputPort("min_singular_value")
        wiring.log("sigma_min_G", port, _scalar("sigma_min_G"))


#: A baseline law's joint servo, linearised: H* q̈_r = −P q_r − D q̇_r, from its settings c, J*
#: and the n x n identity -> (P, D, its rate gains as the user wrote them).
JOINT_SERVOS = {
    JointPd: lambda c, J, eye: (c.kp * eye, c.kd * eye, f"kd = {c.kd!r}"),
    GjmRmrc: lambda c, J, eye: (c.kv * c.k * np.linalg.pinv(J) @ J, c.kv * eye, f"kv = {c.kv!r}"),
    GjmTranspose: lambda c, J, eye: (
        c.kp * J.T @ J,
        c.kd * J.T @ J + c.kv * eye,
        f"kd = {c.kd!r}, kv = {c.kv!r}",
    ),
}

#: |λ| up to this above 1 is a neutral mode, not growth: a joint position the law leaves free
#: (a redundant arm's null space under RMRC or the transposed PD) has λ = 1 to rounding.
NEUTRAL_MODE = 1e-9


def check_joint_servo(scenario: Scenario, plant: MultibodyPlant, context: Context) -> None:
    """ConfigError if a baseline's gains make its sampled joint loop unstable on the robot at
    the initial pose (``loop_analysis.joint_servo_spectral_radius`` with H* the joints' inertia
    with the base free, ``GeneralizedJacobian.generalized_inertia``, and the law's P and D:
    joint PD k_p, k_d; RMRC k_v k J*⁺J*, k_v; transposed PD J*ᵀk_pJ*, J*ᵀk_dJ* + k_v)."""
    c = scenario.controller
    servo = JOINT_SERVOS.get(type(c))
    if servo is None:  # the paper's law has no joint servo
        return
    gjm = GeneralizedJacobian(plant, scenario.tasks())
    H, (J, _) = gjm.generalized_inertia(context), gjm.calc(context)
    P, D, rate_gains = servo(c, J, np.eye(H.shape[0]))
    radius = joint_servo_spectral_radius(inertia=H, stiffness=P, damping=D, period=c.period)
    if radius <= 1.0 + NEUTRAL_MODE:
        return
    lightest, h = np.linalg.eigvalsh(H)[0], c.period
    raise ConfigError(
        f"scenario {scenario.id}: controller !{type(c).__name__} {rate_gains}: makes the "
        f"sampled joint loop unstable on this robot (spectral radius {radius:.3g} at the initial "
        f"pose): its lightest joint mode with the base free, {lightest:.3g} kg m², needs a joint "
        f"damping below about 2 x {lightest:.3g} / {h:g} s = {2 * lightest / h:.3g} N m s/rad"
    )


def decoupled_loop(controller) -> dict | None:
    """The gains and period of the decoupled loop ÿ = v the law makes ({"kp", "kd", "period"},
    for ``loop_analysis``), or None for a law that does not decouple (the baselines)."""
    if not isinstance(controller, IoDecoupling):
        return None
    return {"kp": controller.kp, "kd": controller.kd, "period": controller.period}


def add_thrusters(scenario: Scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram) -> None:
    """The base's thrusters (``Scenario.thrusters``; ``actuators.Thrusters``, Drake's
    ``Propeller``, named "thrusters") on the plant's applied spatial force input, behind the
    allocation of the wrench asked of them (``thrust_allocation.ThrustAllocation``,
    "thrust_allocation"). The law's actuation is split ("split_command"): its base wrench
    rows (``config.thrust_rows``) go to the allocation, the joints' share on along the
    actuation chain (and is ``u_cmd``). Logs the forces applied (``thrust``, K x T), the base
    wrench asked, world (``base_wrench``, K x 6: the law's rows and the unloading torque) and
    the propellant burnt so far (``propellant``, K, kg). Nothing without thrusters."""
    thrusters, plant = scenario.thrusters, wiring.plant
    if not thrusters.positions:
        return
    allocation = builder.AddNamedSystem(
        "thrust_allocation", make_thrust_allocation(scenario, plant)
    )
    rows = thrust_rows(scenario)
    if rows:
        split = builder.AddNamedSystem(
            "split_command", Demultiplexer([plant.num_actuators(), len(rows)])
        )
        builder.Connect(wiring.actuation, split.get_input_port())
        builder.Connect(split.get_output_port(1), allocation.GetInputPort("wrench_command"))
        wiring.actuation = split.get_output_port(0)
        wiring.log("u_cmd", wiring.actuation, _as("u_cmd"))
    if allocation.HasInputPort("wheel_state"):
        wheel_state = plant.get_state_output_port(wheels_instance(plant))
        builder.Connect(wheel_state, allocation.GetInputPort("wheel_state"))
    propellers = builder.AddSystem(
        Thrusters(
            plant,
            positions=thrusters.positions,
            directions=thrusters.directions,
            max_force=thrusters.max_force,
            base_body=scenario.robot.base_body,
        )
    )
    poses = plant.get_body_poses_output_port()
    builder.Connect(poses, allocation.GetInputPort("body_poses"))
    builder.Connect(poses, propellers.GetInputPort("body_poses"))
    builder.Connect(
        allocation.GetOutputPort("thrust_command"), propellers.GetInputPort("thrust_command")
    )
    builder.Connect(
        propellers.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port()
    )
    wiring.log("thrust", propellers.GetOutputPort("thrust"), _as("thrust"))
    wiring.log("base_wrench", allocation.GetOutputPort("base_wrench"), _as("base_wrench"))
    # The propellant burnt so far, ∫ΣF dt / (Isp g0) of the applied forces (an Integrator: exact
    # to the integrator's accuracy, the held forces switching at the ticks the steps end on).
    n, isp = len(thrusters.positions), thrusters.specific_impulse
    burn = builder.AddNamedSystem("propellant_rate", MatrixGain(np.ones((1, n)) / (isp * G0)))
    propellant = builder.AddNamedSystem("propellant", Integrator(1))
    builder.Connect(propellers.GetOutputPort("thrust"), burn.get_input_port())
    builder.Connect(burn.get_output_port(), propellant.get_input_port())
    wiring.log("propellant", propellant.get_output_port(), _scalar("propellant"))


def add_joint_sensor(
    scenario: Scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram
) -> None:
    """The joints' measurement model (``Scenario.joint_sensor``), named "measurement_noise",
    on the plant's state; its noise (measured minus true) is logged as ``noise_q``, ``noise_v``.
    The encoders' calibration offset is a parameter, set after seeding."""
    plant = wiring.plant
    sensor = builder.AddSystem(make_joint_sensor(scenario, plant))
    builder.Connect(wiring.measured_state, sensor.GetInputPort("signal"))
    wiring.measured_state = sensor.GetOutputPort("noisy_signal")
    joints = joint_state_indices(plant)
    n = len(joints) // 2

    def to_results(samples: np.ndarray) -> dict[str, np.ndarray]:
        noise = samples[:, joints]
        return {"noise_q": noise[:, :n], "noise_v": noise[:, n:]}

    wiring.log("measurement_noise", sensor.GetOutputPort("noise"), to_results)
    if isinstance(scenario.joint_sensor, Encoder):
        wiring.initializers.append(sensor.set_offsets)


def check_joint_rate_filter(scenario: Scenario, plant: MultibodyPlant, context: Context) -> None:
    """ConfigError if the encoders' rate filter (``velocity_cutoff``) makes the decoupled loop
    unstable at the initial pose (``loop_analysis.joint_rate_filter_is_stable``; a square J*
    only: a redundant arm is not checked)."""
    sensor, loop = scenario.joint_sensor, decoupled_loop(scenario.controller)
    if not (
        isinstance(sensor, Encoder)
        and sensor.velocity == "differentiated"
        and sensor.velocity_cutoff > 0
        and loop is not None
    ):
        return
    G = GeneralizedJacobian(plant, scenario.tasks()).rate_amplification(context)
    if G is None:
        return
    if joint_rate_filter_is_stable(cutoff=sensor.velocity_cutoff, amplification=G, **loop):
        return
    least = smallest_stable_joint_rate_cutoff(amplification=G, **loop)
    raise ConfigError(
        f"scenario {scenario.id}: joint_sensor.velocity_cutoff = {sensor.velocity_cutoff!r}: "
        "makes the loop unstable at the initial pose (the filtered joint rates lag the true "
        f"base twist, and J_m J*^-1 multiplies the lag by up to "
        f"{np.abs(np.linalg.eigvals(G)).max():.3g}); use "
        + (f"at least {least:.4g} rad/s or 0 (no filter)" if least else "0 (no filter)")
    )


def add_actuation(scenario: Scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram) -> None:
    """The torque noise (``Scenario.noise.delta_u``, named "torque_noise") on the commanded
    torque, then the actuators' limit (``Scenario.torque_limit``, "torque_limit") if any: u is
    what is applied, logged with the noise."""
    noise = scenario.noise
    torque_noise = builder.AddSystem(
        make_torque_noise(wiring.plant, delta_u=noise.delta_u, sample_period=noise.period)
    )
    builder.Connect(wiring.actuation, torque_noise.GetInputPort("signal"))
    applied = torque_noise.GetOutputPort("noisy_signal")
    wiring.log("noise_u", torque_noise.GetOutputPort("noise"), _as("noise_u"))
    if scenario.torque_limit:
        n, limit = wiring.plant.num_actuators(), scenario.torque_limit
        saturation = builder.AddNamedSystem(
            "torque_limit", Saturation(np.full(n, -limit), np.full(n, limit))
        )
        builder.Connect(applied, saturation.get_input_port())
        applied = saturation.get_output_port()
    wiring.actuation = applied
    wiring.log("u", applied, _as("u"))


def add_wheel_limits(
    scenario: Scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram
) -> None:
    """The reaction wheels' torque and speed limits (``Scenario.reaction_wheels``,
    ``actuators.WheelLimits``, named "wheel_limits") on the wheels' share of the actuation
    (the last w entries of u: the wheels' actuators follow the arm's), after the torque noise
    and ``torque_limit``; u is then re-logged as applied. Logs each wheel's speed relative to
    the base (``wheel_speed``, K x w) and whether a limit changed its command
    (``wheel_at_limit``, K x w, 1.0 or 0.0). Nothing without wheels. The robot part added the
    wheels to the plant (``builders.robot_args``: ``before_finalize``)."""
    plant, wheels = wiring.plant, scenario.reaction_wheels
    instance = wheels_instance(plant)
    if instance is None:
        return
    w = plant.num_actuated_dofs(instance)
    n = plant.num_actuators() - w
    limits = builder.AddNamedSystem(
        "wheel_limits",
        WheelLimits(
            num_wheels=w,
            max_torque=wheels.max_torque,
            max_speed=wheels.max_speed,
            period=scenario.controller.period,  # the gate switches at the ticks only
        ),
    )
    split = builder.AddNamedSystem("split_actuation", Demultiplexer([n, w]))
    join = builder.AddNamedSystem("join_actuation", Multiplexer([n, w]))
    wheel_state = plant.get_state_output_port(instance)
    builder.Connect(wiring.actuation, split.get_input_port())
    builder.Connect(split.get_output_port(0), join.get_input_port(0))
    builder.Connect(split.get_output_port(1), limits.GetInputPort("torque_command"))
    builder.Connect(wheel_state, limits.GetInputPort("wheel_state"))
    builder.Connect(limits.GetOutputPort("torque"), join.get_input_port(1))
    wiring.actuation = join.get_output_port()
    wiring.log("u", wiring.actuation, _as("u"))
    wiring.log("wheel_state", wheel_state, lambda x: {"wheel_speed": x[:, w:]})
    wiring.log("wheel_at_limit", limits.GetOutputPort("at_limit"), _as("wheel_at_limit"))


def add_trajectory(scenario: Scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram) -> None:
    """Every end effector's desired trajectory (``Scenario.robot.end_effectors``), named
    "trajectory", into the controller."""
    trajectory = builder.AddNamedSystem("trajectory", trajectory_source(scenario))
    wiring.trajectory = trajectory
    builder.Connect(
        trajectory.GetOutputPort("desired_trajectory"),
        wiring.controller.GetInputPort("desired_trajectory"),
    )


def add_base_sensor(
    scenario: Scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram
) -> None:
    """The base's star tracker and gyro (``Scenario.base_sensor``), named "base_sensor", on the
    measured state; its noise is logged as ``noise_base``. Nothing for the paper's true base
    state."""
    sensor = make_base_sensor(scenario, wiring.plant)
    if sensor is None:
        return
    sensor = builder.AddNamedSystem("base_sensor", sensor)
    builder.Connect(wiring.measured_state, sensor.GetInputPort("signal"))
    wiring.measured_state = sensor.GetOutputPort("noisy_signal")
    wiring.log("noise_base", sensor.GetOutputPort("noise"), _as("noise_base"))


def add_delay(scenario: Scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram) -> None:
    """The measurement reaches the controller k = ``Scenario.measurement_delay`` control periods
    late ("measurement_delay"), the robot at rest at its initial state before t = 0."""
    k, plant = scenario.measurement_delay, wiring.plant
    if not k:
        return
    # A delay of k - 1 steps: sampled at the ticks, it is read at the next tick, which adds the
    # k-th period (a tick's updates read each other's states from before the tick).
    delay = builder.AddNamedSystem(
        "measurement_delay",
        DiscreteTimeDelay(
            update_sec=scenario.controller.period,
            delay_time_steps=k - 1,
            vector_size=plant.num_multibody_states(),
        ),
    )
    builder.Connect(wiring.measured_state, delay.get_input_port())
    wiring.measured_state = delay.get_output_port()

    def at_rest(root: Context) -> None:  # not Drake's zeros, a state with a zero quaternion
        x0 = plant.GetPositionsAndVelocities(plant.GetMyContextFromRoot(root))
        delay.GetMyMutableContextFromRoot(root).SetDiscreteState(np.tile(x0, k))  # its k slots

    wiring.initializers.append(at_rest)


def add_compensation(
    scenario: Scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram
) -> None:
    """The filter or estimator between the sensors and the controller ("compensation"); a
    Kalman filter also reads u_cmd (and ``wiring.payload_model``). None for the paper's."""
    compensation = make_compensation(scenario)
    if compensation is None:
        return
    compensation = builder.AddNamedSystem("compensation", compensation)
    builder.Connect(wiring.measured_state, compensation.GetInputPort("measured_state"))
    if compensation.HasInputPort("actuation"):
        builder.Connect(
            wiring.controller.GetOutputPort("actuation"), compensation.GetInputPort("actuation")
        )
    if compensation.HasInputPort("payload_model"):  # its model takes the identified payload
        builder.Connect(wiring.payload_model, compensation.GetInputPort("payload_model"))
    wiring.measured_state = compensation.GetOutputPort("estimated_state")


def close_loop(scenario: Scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram) -> None:
    """The measurement chain's end into the controller, the actuation chain's into the plant."""
    builder.Connect(wiring.measured_state, wiring.controller.GetInputPort("estimated_state"))
    builder.Connect(wiring.actuation, wiring.plant.get_actuation_input_port())


def add_loggers(scenario: Scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram) -> None:
    """A logger ("<key>_logger", every ``Scenario.log_period``) for each port the parts
    logged."""
    for key, port in wiring.logged.items():
        logger = LogVectorOutput(port, builder, publish_period=scenario.log_period)
        logger.set_name(f"{key}_logger")
        wiring.loggers[key] = logger


#: A part: ``part(scenario, *, builder, wiring)``.
Part = Callable[..., None]

#: The scenario's parts, in the order ``simulation.build_diagram`` adds them.
PARTS: tuple[Part, ...] = (
    add_robot,
    add_controller,
    add_thrusters,
    add_joint_sensor,
    add_actuation,
    add_wheel_limits,
    add_trajectory,
    add_base_sensor,
    add_identification,
    add_delay,
    add_compensation,
    close_loop,
    add_loggers,
)


def with_controller(parts: Sequence[Part], system: System) -> list[Part]:
    """``parts`` with the scenario's control law replaced by ``system``."""
    replaced = functools.partial(add_controller, system=system)
    return [replaced if part is add_controller else part for part in parts]


def _as(name: str) -> ToResults:
    return lambda samples: {name: samples}


def _scalar(name: str) -> ToResults:
    return lambda samples: {name: samples[:, 0]}


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "PARTS",
    "ScenarioDiagram",
    "add_robot",
    "add_controller",
    "add_thrusters",
    "add_joint_sensor",
    "add_actuation",
    "add_wheel_limits",
    "add_trajectory",
    "add_base_sensor",
    "add_delay",
    "add_compensation",
    "close_loop",
    "add_loggers",
    "JOINT_SERVOS",
    "check_joint_servo",
    "check_joint_rate_filter",
]
