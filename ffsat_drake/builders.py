"""The systems a Scenario names, each built from its settings: the robot plant, the control law
with its own model of the robot (which may differ from the simulated one: model errors, an
unknown payload), the joint and base sensors, the compensation and the desired trajectory.
``parts`` adds and wires them, one part each, into the diagram ``simulation`` builds.
"""

from __future__ import annotations

import dataclasses
import functools

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, System

from ffsat_drake.actuators import add_reaction_wheels
from ffsat_drake.baselines import (
    GjmRmrcController,
    GjmTransposeController,
    JointPdController,
    resolve_joint_path,
)
from ffsat_drake.config import (
    IDENTIFIED,
    BaseNoise,
    Encoder,
    GaussianNoise,
    GjmRmrc,
    GjmTranspose,
    IoDecoupling,
    JointPd,
    Kalman,
    LowPass,
    ModelErrors,
    Momentum,
    NoCompensation,
    Scenario,
    thrust_rows,
)
from ffsat_drake.estimators import JointKalmanFilter, StateLowPassFilter
from ffsat_drake.excitation import JointExcitation
from ffsat_drake.gjm import GeneralizedJacobian
from ffsat_drake.io_decoupling import InputOutputDecouplingController
from ffsat_drake.noise import make_measurement_noise
from ffsat_drake.plant import (
    attach_payload,
    base_velocity_indices,
    make_satellite_plant,
    scale_mass_properties,
    set_default_joint_positions,
)
from ffsat_drake.sensors import BaseSensor, JointEncoders
from ffsat_drake.thrust_allocation import ThrustAllocation, WheelUnloading
from ffsat_drake.trajectory import (
    CircleTrajectorySource,
    DesiredTrajectorySource,
    ExcitedTrajectorySource,
    OrientationTrajectorySource,
)


def robot_args(scenario: Scenario) -> dict:
    """The scenario's robot as the keyword arguments of ``plant.make_satellite_plant`` (and
    ``add_satellite``): with its reaction wheels (``Scenario.reaction_wheels``), if any, added
    before ``Finalize``, so every plant of the scenario (the simulated one, the controller's
    and an estimator's model) has them."""
    robot, wheels = scenario.robot, scenario.reaction_wheels
    args = {
        "model_file": robot.model_file or None,
        "base_body": robot.base_body,
        "frames": [e.frame for e in robot.end_effectors],
    }
    if wheels.axes:
        args["before_finalize"] = functools.partial(
            add_reaction_wheels, axes=wheels.axes, inertia=wheels.inertia, base_body=robot.base_body
        )
    return args


def make_robot_plant(scenario: Scenario) -> MultibodyPlant:
    """A standalone plant of the scenario's robot at its initial joint positions (defaults)."""
    plant = make_satellite_plant(**robot_args(scenario))
    set_default_joint_positions(plant, scenario.robot.initial_joint_positions)
    return plant


def make_controller(scenario: Scenario) -> System:
    """The scenario's control law as a system (its builder in :data:`CONTROLLERS`), with its own
    model of the robot."""
    c = scenario.controller
    plant = make_satellite_plant(**robot_args(scenario))
    model = {"plant": plant, "tasks": scenario.tasks()}
    model["plant_context"] = model_context(scenario, plant)
    if thrust_rows(scenario):  # a base task takes the paper's law (config.checks)
        model["base_actuation"] = base_actuation(scenario, plant)
    if scenario.payload.known == IDENTIFIED:  # its model takes the estimate on a port
        model["payload_frame"] = payload_frame(scenario)
    elif scenario.target.present and c.takes_payload_model:  # the held object, from the grasp
        model["payload_frame"] = scenario.robot.end_effectors[0].frame
    return CONTROLLERS[type(c)](c, scenario, **model)


def base_actuation(scenario: Scenario, plant: MultibodyPlant) -> np.ndarray:
    """The law's columns of the base wrench the thrusters make (``config.thrust_rows``) as
    generalized forces of ``plant`` (nv x k): the floating base's generalized force is the
    wrench [torque about its origin Bo; force] in world (its velocities are ω_WB and v_WBo, in
    world), so each column is a unit vector at one of the base's velocity indices."""
    columns = np.zeros((plant.num_velocities(), len(thrust_rows(scenario))))
    for column, row in enumerate(thrust_rows(scenario)):
        columns[base_velocity_indices(plant)[row], column] = 1.0
    return columns


def make_thrust_allocation(scenario: Scenario, plant: MultibodyPlant) -> ThrustAllocation:
    """The allocation of the base wrench to the scenario's thrusters (``Scenario.thrusters``)
    on ``plant``, at the control ticks (continuously under the paper's continuous law), with
    the wheels' unloading if it is on."""
    thrusters, wheels = scenario.thrusters, scenario.reaction_wheels
    unloading = None
    if thrusters.unload_above > 0:
        unloading = WheelUnloading(
            axes=wheels.axes,
            inertia=wheels.inertia,
            max_speed=wheels.max_speed,
            above=thrusters.unload_above,
            rate=thrusters.unload_rate,
        )
    return ThrustAllocation(
        positions=thrusters.positions,
        directions=thrusters.directions,
        max_force=thrusters.max_force,
        period=scenario.controller.period if holds_torque(scenario.controller) else 0.0,
        base_body_index=plant.GetBodyByName(scenario.robot.base_body).index(),
        rows=thrust_rows(scenario),
        unloading=unloading,
    )


def io_decoupling_arguments(c: IoDecoupling) -> dict:
    """The settings ``c`` as ``InputOutputDecouplingController``'s keyword arguments (all
    but the model: ``plant``, ``tasks``, ``plant_context``)."""
    return {
        "kp": c.kp,
        "kd": c.kd,
        "ki": c.ki,
        "mode": c.mode,
        "control_period": c.period,
        "max_condition_number": c.max_condition_number,
        "min_singular_value": c.min_singular_value,
        "null_space": c.null_space,
        "null_space_gain": c.null_space_gain,
    }


def _joint_pd(c: JointPd, scenario: Scenario, **model) -> JointPdController:
    """The joint PD on the joint path resolved from the scenario's desired trajectory."""
    path_plant = make_robot_plant(scenario)
    path = resolve_joint_path(
        path_plant,
        model["tasks"],
        trajectory_source(scenario).evaluate,
        duration=scenario.duration,
        step=c.path_step,
        gain=c.path_gain,
        min_singular_value=c.min_singular_value,
        plant_context=model_context(scenario, path_plant),
    )
    return JointPdController(
        **model,
        joint_path=path,
        kp=c.kp,
        kd=c.kd,
        period=c.period,
        min_singular_value=c.min_singular_value,
    )


#: A builder per control law: (its settings, the scenario, plant=, tasks=, plant_context=) ->
#: the system, every setting from the dataclass.
CONTROLLERS = {
    IoDecoupling: lambda c, scenario, **model: InputOutputDecouplingController(
        **model, **io_decoupling_arguments(c)
    ),
    GjmRmrc: lambda c, scenario, **model: GjmRmrcController(
        **model, k=c.k, kv=c.kv, period=c.period, min_singular_value=c.min_singular_value
    ),
    GjmTranspose: lambda c, scenario, **model: GjmTransposeController(
        **model,
        kp=c.kp,
        kd=c.kd,
        kv=c.kv,
        period=c.period,
        min_singular_value=c.min_singular_value,
    ),
    JointPd: _joint_pd,
}


def holds_torque(controller) -> bool:
    """Whether the law holds its torque over each period: every law but the paper's in its
    continuous mode."""
    return not (isinstance(controller, IoDecoupling) and controller.mode == "continuous")


def make_joint_sensor(scenario: Scenario, plant: MultibodyPlant) -> System:
    """The joints' measurement model (``Scenario.joint_sensor``) on ``plant``'s state: the
    paper's additive uniform noise, Gaussian noise, or encoders."""
    sensor, noise = scenario.joint_sensor, scenario.noise
    if isinstance(sensor, Encoder):
        return JointEncoders(
            plant=plant,
            ticks_per_revolution=sensor.ticks_per_revolution,
            offset=sensor.offset,
            velocity=sensor.velocity,
            velocity_cutoff=sensor.velocity_cutoff,
            delta_v=noise.delta_v,
            period=scenario.controller.period,
        )
    if isinstance(sensor, GaussianNoise):
        return make_measurement_noise(
            plant,
            delta_q=sensor.sigma_q,
            delta_v=sensor.sigma_v,
            sample_period=noise.period,
            distribution="gaussian",
        )
    return make_measurement_noise(
        plant, delta_q=noise.delta_q, delta_v=noise.delta_v, sample_period=noise.period
    )


def joint_noise_bounds(scenario: Scenario) -> tuple[float, float]:
    """The joint sensor's noise as uniform half-widths (δ0, δ1) of the same variance, for an
    estimator's design: a Gaussian σ is a half-width of √3 σ; the encoders' quantisation is not
    counted: otherwise ``Scenario.noise``'s bounds."""
    sensor, noise = scenario.joint_sensor, scenario.noise
    if isinstance(sensor, GaussianNoise):
        scale = 3.0**0.5
        return scale * sensor.sigma_q, scale * sensor.sigma_v
    return noise.delta_q, noise.delta_v


def make_base_sensor(scenario: Scenario, plant: MultibodyPlant) -> System | None:
    """The base's measurement model (``Scenario.base_sensor``) on ``plant``'s state, or None for
    the paper's true base state."""
    sensor = scenario.base_sensor
    if not isinstance(sensor, BaseNoise):
        return None
    return BaseSensor(
        plant=plant,
        attitude=sensor.attitude,
        rate=sensor.rate,
        distribution=sensor.distribution,
        sample_period=scenario.noise.period,
    )


def payload_frame(scenario: Scenario) -> str:
    """The frame the payload is held at: its own, or the first end effector's."""
    return scenario.payload.frame or scenario.robot.end_effectors[0].frame


def apply_payload(scenario: Scenario, plant: MultibodyPlant, context: Context) -> None:
    """Puts the scenario's payload (if its mass is > 0) into ``context``'s mass properties."""
    payload = scenario.payload
    if payload.mass > 0:
        attach_payload(
            plant,
            context,
            frame=payload_frame(scenario),
            mass=payload.mass,
            inertia=payload.inertia,
            offset=payload.offset,
        )


def model_context(
    scenario: Scenario, plant: MultibodyPlant, *, with_payload: bool = True
) -> Context | None:
    """The controller's model of the robot as a context of ``plant`` (its own copy of the
    model): the model's mass properties with ``model_error`` applied, plus the payload if it is
    ``known`` (true; "identified" has none until its window ends) and ``with_payload``. None
    when that is the model itself (the paper's case: the controllers then use ``plant``'s
    defaults, as before these options existed)."""
    payload, errors = scenario.payload, scenario.model_error
    known = payload.known is True and payload.mass > 0 and with_payload
    if not known and errors == ModelErrors():
        return None
    context = plant.CreateDefaultContext()
    scale_mass_properties(plant, context, **dataclasses.asdict(errors))
    if known:
        apply_payload(scenario, plant, context)
    return context


def model_acceleration_gain(scenario: Scenario):
    """Γ = Ḡ Ḡ_model⁻¹ at the scenario's initial pose (``GeneralizedJacobian.acceleration_gain``):
    the simulated robot, with its payload, against the controller's model (``model_context``).
    None unless Ḡ is square."""
    plant = make_robot_plant(scenario)
    true = plant.CreateDefaultContext()
    apply_payload(scenario, plant, true)
    model = model_context(scenario, plant) or plant.CreateDefaultContext()
    return GeneralizedJacobian(plant, scenario.tasks()).acceleration_gain(true, model)


def make_compensation(scenario: Scenario) -> System | None:
    """The system ``scenario.compensation`` names, built for the scenario's model, noise bounds
    and noise period, or None for the paper's ``NoCompensation``."""
    compensation, noise = scenario.compensation, scenario.noise
    if isinstance(compensation, NoCompensation):
        return None
    plant = make_satellite_plant(**robot_args(scenario))
    if isinstance(compensation, LowPass):
        return StateLowPassFilter(plant=plant, cutoff=compensation.cutoff, period=noise.period)
    if isinstance(compensation, Kalman):
        delta_q, delta_v = joint_noise_bounds(scenario)
        return JointKalmanFilter(
            plant=plant,
            delta_q=delta_q,
            delta_v=delta_v,
            delta_u=noise.delta_u,
            accel_std=compensation.accel_std,
            period=noise.period,
            torque="held" if holds_torque(scenario.controller) else "linear",
            plant_context=model_context(scenario, plant),
            payload_frame=payload_frame(scenario) if scenario.payload.known == IDENTIFIED else None,
        )
    raise ValueError(f"compensation = {compensation!r}; not a compensation type")


def circle_source(trajectory, delay: float = 0.0) -> CircleTrajectorySource:
    """One end effector's desired circle (a ``config.CircleTrajectory``) as a system, ``delay``
    [s] late (``Scenario.trajectory_start``)."""
    t = trajectory
    return CircleTrajectorySource(
        radius=t.radius, omega=t.omega, center=t.center, normal=t.normal, delay=delay
    )


def trajectory_source(scenario: Scenario) -> DesiredTrajectorySource | ExcitedTrajectorySource:
    """The scenario's desired trajectory, every end effector's and the base's, as one system;
    a pose task's orientation starts from the frame's orientation at the initial joint
    positions, and the base's attitude (``Scenario.base_task``; its position too for "pose")
    is held at its start. Held until ``trajectory_start`` and carrying the identification's
    excitation, if any (``ExcitedTrajectorySource``)."""
    end_effectors = scenario.robot.end_effectors
    plant = context = None

    def initial_orientation(frame: str):
        nonlocal plant, context
        if plant is None:
            plant = make_robot_plant(scenario)
            context = plant.CreateDefaultContext()
        return plant.GetFrameByName(frame).CalcPoseInWorld(context).rotation().matrix()

    delay = scenario.trajectory_start
    circles = [circle_source(e.trajectory, delay) for e in end_effectors]
    orientations = [
        OrientationTrajectorySource(
            R_WE0=initial_orientation(e.frame),
            rate=e.orientation.rate,
            axis=e.orientation.axis,
            delay=delay,
        )
        if e.task == "pose"
        else None
        for e in end_effectors
    ]
    if scenario.base_task != "none":  # held at its start: a circle of radius 0 for "pose"
        R_WB0 = initial_orientation(scenario.robot.base_body)
        held = None
        if scenario.base_task == "pose":
            X_WB0 = plant.GetFrameByName(scenario.robot.base_body).CalcPoseInWorld(context)
            held = CircleTrajectorySource(
                radius=0.0, omega=0.0, center=X_WB0.translation(), normal=[0, 0, 1]
            )
        circles.append(held)
        orientations.append(OrientationTrajectorySource(R_WE0=R_WB0, rate=0.0, axis=[0, 0, 1]))
    source = DesiredTrajectorySource(
        tasks=scenario.tasks(), circles=circles, orientations=orientations
    )
    excited = isinstance(scenario.identification, Momentum) and scenario.identification.excitation
    if not (excited or scenario.trajectory_start):
        return source  # the paper's: Drake's primitives only
    excitation, gain = (
        (joint_excitation(scenario), excitation_gain(scenario)) if excited else (None, None)
    )
    return ExcitedTrajectorySource(
        source=source, start=scenario.trajectory_start, excitation=excitation, gain=gain
    )


def joint_excitation(scenario: Scenario) -> JointExcitation:
    """The identification's joint motion (``Scenario.identification``, a ``Momentum``), every
    joint of the robot excited over the window."""
    identification = scenario.identification
    return JointExcitation(
        num_joints=make_robot_plant(scenario).num_actuators(),
        start=identification.start,
        duration=identification.duration,
        amplitude=identification.excitation,
    )


def excitation_gain(scenario: Scenario):
    """J* (m x n) at the initial pose in the controller's model (``model_context``): how the
    identification's joint motion enters the task's reference (``ExcitedTrajectorySource``)."""
    plant = make_robot_plant(scenario)
    context = model_context(scenario, plant) or plant.CreateDefaultContext()
    return GeneralizedJacobian(plant, scenario.tasks()).calc(context)[0]
