"""The configuration types: one :class:`Scenario` of nested dataclasses, in the style of Drake's
``examples/hardware_sim`` (a part with alternatives is a ``typing.Union``, chosen in YAML by a
tag such as ``compensation: !LowPass {cutoff: 200}``).

Each numeric field carries its bound and unit as field metadata (:func:`_number`); the one
validator (``config.checks``) reads them, so a new field is checked by declaring it here.
"""

import functools
import math
import typing
from dataclasses import dataclass, field

from pydrake.systems.analysis import SimulatorConfig

from ffsat_drake.config.capture import Capture, Target
from ffsat_drake.config.controllers import (
    Controller,
    IoDecoupling,
)
from ffsat_drake.config.fields import MIN_PERIOD, _Normalised, _number, plain_data
from ffsat_drake.config.free_flying import BASE_TASKS, ReactionWheels, ThrusterSet
from ffsat_drake.config.identification import IDENTIFIED, Momentum, NoIdentification
from ffsat_drake.config.schema import walk_types
from ffsat_drake.estimators import DEFAULT_KALMAN_ACCEL_STD, DEFAULT_LOWPASS_CUTOFF
from ffsat_drake.noise import DISTRIBUTIONS, MAX_SEED
from ffsat_drake.plant import BASE_BODY, END_EFFECTOR_FRAME
from ffsat_drake.sensors import VELOCITY_SOURCES
from ffsat_drake.tasks import END_EFFECTOR_KINDS, Task

# No `from __future__ import annotations` here: yaml_load_typed reads the field types, which
# must be real types, not strings.

SEED_BASE = 1000
"""A scenario without an explicit seed gets ``SEED_BASE + id`` (the paper's use the same rule)."""


@dataclass
class UniformNoise(_Normalised):
    """The paper's homogeneous noise (section 6, Table 1): uniform on [-a, a], a new draw every
    ``period``, held in between, each channel independent.

    Fields:
        delta_q: δ0, half-width on each measured joint angle q_r [rad], at most π (a wider
            error is no measurement of an angle).
        delta_v: δ1, half-width on each measured joint rate q̇_r [rad/s].
        delta_u: δu, half-width on each applied joint torque [N m].
        period: time between two draws [s] (1 ms: one draw per control tick), at least 1 µs
            (``fields.MIN_PERIOD``).
    """

    delta_q: float = _number(0.0, bound=">= 0", unit="rad", max=math.pi)
    delta_v: float = _number(0.0, bound=">= 0", unit="rad/s")
    delta_u: float = _number(0.0, bound=">= 0", unit="N m")
    period: float = _number(1e-3, bound="> 0", unit="s", min=MIN_PERIOD)


@dataclass
class AdditiveNoise:
    """The paper's joint sensing: the true joint angles and rates plus ``noise``'s δ0 and δ1."""


@dataclass
class Encoder(_Normalised):
    """Joint encoders (``sensors.JointEncoders``): Drake's ``RotaryEncoders`` in place of the
    angle noise δ0.

    Fields:
        ticks_per_revolution: the encoder's resolution (an integer in [1, 2**31 - 1]: Drake's
            ``RotaryEncoders`` takes a C++ int; 4096 = 12 bits).
        offset: its calibration offset [rad]: the reading is of q_r - offset (a bias).
        velocity: "measured" (the true rate plus the uniform noise δ1 of ``noise``) or
            "differentiated" (Drake's ``DiscreteDerivative`` of the readings at the
            controller's period).
        velocity_cutoff: ω_c [rad/s] of a first-order low-pass on the differentiated rate (0:
            none). It lags the joint rates but not the true base twist, which the base's
            recoil amplifies (``loop_analysis.joint_rate_filter_is_stable``): the paper's
            robot and gains need ω_c >= 516 rad/s, and ``simulation.check_scenario`` refuses
            a cut-off the model calls unstable at the initial pose.
    """

    ticks_per_revolution: int = field(default=4096, metadata={"bound": "> 0", "max": 2**31 - 1})
    offset: float = _number(0.0, unit="rad")
    velocity: str = field(default="measured", metadata={"choices": VELOCITY_SOURCES})
    velocity_cutoff: float = _number(0.0, bound=">= 0", unit="rad/s")


@dataclass
class GaussianNoise(_Normalised):
    """Gaussian joint sensing: the true joint angles and rates plus independent N(0, σ²) noise,
    a new draw every ``noise.period`` (in place of ``noise``'s uniform δ0 and δ1; a uniform
    half-width δ has the same variance as σ = δ/√3).

    Fields:
        sigma_q: σ on each joint angle [rad], at most π.
        sigma_v: σ on each joint rate [rad/s].
    """

    sigma_q: float = _number(0.0, bound=">= 0", unit="rad", max=math.pi)
    sigma_v: float = _number(0.0, bound=">= 0", unit="rad/s")


JointSensor = typing.Union[AdditiveNoise, Encoder, GaussianNoise]  # noqa: UP007 (yaml_load_typed)


@dataclass
class TrueBaseState:
    """The paper's base sensing (eq. 40): the controller reads the true base state."""


@dataclass
class BaseNoise(_Normalised):
    """A star tracker and a gyro on the base (``sensors.BaseSensor``): errors in the base frame,
    each component independent, a new draw every ``noise.period``.

    Fields:
        attitude: the attitude error per axis [rad]: σ (gaussian) or the half-width (uniform);
            at most π.
        rate: the angular-rate error per axis [rad/s], likewise.
        distribution: "gaussian" or "uniform".
    """

    attitude: float = _number(0.0, bound=">= 0", unit="rad", max=math.pi)
    rate: float = _number(0.0, bound=">= 0", unit="rad/s")
    distribution: str = field(default="gaussian", metadata={"choices": DISTRIBUTIONS})


BaseSensing = typing.Union[TrueBaseState, BaseNoise]  # noqa: UP007 (yaml_load_typed)


@dataclass
class Payload(_Normalised):
    """A captured object rigidly held at an end effector: part of the simulated robot, and of
    the controller's model only if ``known`` (``plant.attach_payload``). Mass 0: none.

    Fields:
        mass: [kg].
        inertia: its principal moments of inertia about its centre of mass, along the frame's
            axes [kg m²] (each >= 0, none larger than the sum of the other two).
        offset: its centre of mass in the frame [m].
        known: whether the controller's model includes it: true, false, or "identified" (none
            until ``Scenario.identification``'s window ends, then its estimate).
        frame: the frame it is held at ("": the first end effector's).
    """

    mass: float = _number(0.0, bound=">= 0", unit="kg")
    inertia: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 0.0], metadata={"length": 3, "unit": "kg m²"}
    )
    offset: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 0.0], metadata={"length": 3, "unit": "m"}
    )
    known: typing.Union[bool, str] = field(  # noqa: UP007 (yaml_load_typed)
        default=False, metadata={"choices": (IDENTIFIED,)}
    )
    frame: str = ""


@dataclass
class ModelErrors(_Normalised):
    """Relative errors of the controller's model (``plant.scale_mass_properties``): each body's
    mass and its rotational inertia about its centre of mass are (1 + error) times the true
    ones as the controller sees them; centres of mass as they are. 0: the exact model.

    Fields:
        base_mass, base_inertia: the base's.
        link_mass, link_inertia: every other body's.
    """

    base_mass: float = _number(0.0, bound="> -1")
    base_inertia: float = _number(0.0, bound="> -1")
    link_mass: float = _number(0.0, bound="> -1")
    link_inertia: float = _number(0.0, bound="> -1")


class _Compensation:
    """What the loop's checks ask of a compensation (``IoDecoupling.check``), answered by it."""

    #: Why it cannot run with thrusters ("": it can).
    thrust_refusal: typing.ClassVar[str] = ""
    #: Why it cannot run with a target to catch ("": it can).
    target_refusal: typing.ClassVar[str] = ""

    @property
    def loop_cutoff(self) -> float | None:
        """The cut-off [rad/s] of the first-order low-pass the loop sees (None: none)."""
        return None


@dataclass
class NoCompensation(_Compensation):
    """The paper's setting: the controller sees the noisy measurement as it is."""


@dataclass
class LowPass(_Compensation, _Normalised):
    """A first-order low-pass filter on the measured state (``estimators.StateLowPassFilter``).

    Fields:
        cutoff: ω_c [rad/s]; it must keep the sampled loop stable with the controller's gains
            (200 = 4 Kd: the fast closed-loop pair stays real).
    """

    cutoff: float = _number(DEFAULT_LOWPASS_CUTOFF, bound="> 0", unit="rad/s")

    @property
    def loop_cutoff(self) -> float:
        return self.cutoff


@dataclass
class Kalman(_Compensation, _Normalised):
    """A Kalman filter of the joint states driven by the commanded torque through the dynamics
    (``estimators.JointKalmanFilter``).

    Fields:
        accel_std: the model error σ_m of the predicted joint acceleration [rad/s²] (process
            noise added to the torque noise's share).
    """

    accel_std: float = _number(DEFAULT_KALMAN_ACCEL_STD, bound="> 0", unit="rad/s²")

    thrust_refusal: typing.ClassVar[str] = (
        "its model predicts the joints from their torques alone, without the thrusters' forces"
    )
    target_refusal: typing.ClassVar[str] = (
        "its model lacks the held object and reads the approach law's torque, not the hold law's"
    )


Identification = typing.Union[NoIdentification, Momentum]  # noqa: UP007 (yaml_load_typed)
Compensation = typing.Union[NoCompensation, LowPass, Kalman]  # noqa: UP007 (yaml_load_typed)

#: The command line's names of the compensation alternatives (``--compensation NAME``).
COMPENSATIONS = {"none": NoCompensation, "lowpass": LowPass, "kalman": Kalman}


def compensation_name(compensation) -> str:
    """The command-line name of a compensation value ("none", "lowpass" or "kalman")."""
    return next(k for k, v in COMPENSATIONS.items() if isinstance(compensation, v))


@dataclass
class CircleTrajectory(_Normalised):
    """An end effector's desired path, in world (section 7):
    y_d(t) = center + radius (cos(omega t) u + sin(omega t) w), with (u, w, normal)
    right-handed and u along world X projected onto the plane (``trajectory.circle_basis``).

    Fields:
        radius: r [m] (0 = hold the point ``center``).
        omega: ω [rad/s] (negative turns clockwise about the normal); the paper's 0.03π.
            |ω| must be below π / the controller's period (the Nyquist rate of the control
            ticks), ``config.checks``.
        center: (d_x, d_y, d_z) [m].
        normal: the circle's plane normal (not zero); the paper's (0, 0, 1).
    """

    radius: float = _number(0.5, bound=">= 0", unit="m")
    omega: float = _number(0.03 * math.pi, unit="rad/s")
    center: list[float] = field(
        default_factory=lambda: [2.3, 0.1, 0.0], metadata={"length": 3, "unit": "m"}
    )
    normal: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 1.0], metadata={"length": 3, "nonzero": True}
    )


@dataclass
class OrientationTrajectory(_Normalised):
    """A pose task's desired orientation: R_WEd(t) = Rot(axis, rate t) R_WE(0).

    Fields:
        rate: ρ [rad/s] about ``axis`` (0 = hold the initial orientation); |ρ| below π / the
            controller's period, as ``CircleTrajectory.omega``.
        axis: the world axis of the rotation (not zero).
    """

    rate: float = _number(0.0, unit="rad/s")
    axis: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 1.0], metadata={"length": 3, "nonzero": True}
    )


@dataclass
class EndEffector(_Normalised):
    """One task: a frame of the model and what of it to track.

    Fields:
        frame: the name of a frame of the model (e.g. a link, or an SDFormat ``<frame>``).
        task: "position" (3 outputs, p_WE) or "pose" (6: the position, then the orientation,
            whose error is the rotation vector of R_WE·R_WEdᵀ, see ``ffsat_drake.tasks``).
        trajectory: the desired path of the frame's origin (:class:`CircleTrajectory`).
        orientation: a pose task's desired orientation (:class:`OrientationTrajectory`).
    """

    frame: str = END_EFFECTOR_FRAME
    task: str = field(default="position", metadata={"choices": END_EFFECTOR_KINDS})
    trajectory: CircleTrajectory = field(default_factory=CircleTrajectory)
    orientation: OrientationTrajectory = field(default_factory=OrientationTrajectory)


@dataclass
class Robot(_Normalised):
    """The simulated robot and its tasks.

    Fields:
        model_file: SDFormat or URDF model file; "" = the paper's ``models/ffsat_3r.sdf``. A
            relative path in a YAML file is relative to that file's folder (stored resolved);
            one set in Python is relative to the working directory. ``package://`` URIs in it
            resolve through a ``package.xml`` next to it.
        base_body: the free-floating body (the model's one body without a joint to another).
        initial_joint_positions: joint name -> position at t = 0 [rad, or m for a prismatic
            joint]; joints not named start at 0. The paper's default puts the end effector
            11 cm from y_d(0) = (2.8, 0.1, 0) m with cond(Ḡ) ~ 10. The base starts at rest at
            the origin with identity orientation and the joints at rest: zero momentum.
        end_effectors: the tasks (:class:`EndEffector`), stacked in this order (m outputs).
    """

    model_file: str = field(default="", metadata={"file": True})
    base_body: str = BASE_BODY
    initial_joint_positions: dict[str, float] = field(
        default_factory=lambda: {"joint1": 0.6, "joint2": -1.0, "joint3": -0.3},
        metadata={"unit": "rad"},
    )
    end_effectors: list[EndEffector] = field(
        default_factory=lambda: [EndEffector()], metadata={"min_length": 1}
    )

    def tasks(self) -> tuple[Task, ...]:
        """The end effectors as the controller's tasks."""
        return tuple(Task(e.frame, e.task) for e in self.end_effectors)


def default_simulator_config() -> SimulatorConfig:
    """The integrator settings every scenario starts from (the one place they are set):
    error-controlled RK3, accuracy 1e-8, max_step_size 2 ms, as fast as possible.

    The 1 ms ticks (control and noise) end every step, so steps are at most 1 ms. The cap sits
    above the tick on purpose: at exactly 1 ms, a tick that lies one rounding error beyond
    t + 1 ms gets a full 1 ms step and then a 2e-16 s "sliver" step (three more derivative
    evaluations, no progress) — 17 % of all steps of a sampled run (benchmarks/RESULTS.md).
    Accuracy against a reference run (accuracy 1e-12, steps <= 0.1 ms), sampled controller,
    100 s: end-effector position within 1.7e-11 m (scenarios 0 and 6), momentum drift 3.5e-11
    and COM drift 6.8e-11 (scenario 6) — the same as with the 1 ms cap (within 6e-13 m), at
    15 % fewer steps; continuous controller, 10 s: 1.5e-11 m, as before. A fixed-step RK3 at
    1 ms would do as well for the sampled controller (the torque is constant over each tick:
    2.0e-11 m) and cost 5 % less, but loses more than two orders of magnitude on the continuous
    law (2.6e-9 m, momentum drift 9e-9 in 10 s), so error control stays.
    """
    return SimulatorConfig(
        integration_scheme="runge_kutta3",
        max_step_size=2e-3,
        accuracy=1e-8,
        use_error_control=True,
        start_time=0.0,
        target_realtime_rate=0.0,
        publish_every_time_step=False,
    )


@dataclass(eq=False)
class Scenario(_Normalised):
    """One simulation run: the configuration type every layer above this one reads. Defaults:
    the paper (section 7) and the README's table of what the paper leaves open; the noise
    bounds and seeds of the nine paper scenarios are in ``models/paper_scenarios.yaml``.

    Fields:
        id: scenario number (integer in [0, 2**32 - 1 - 1000]: the default seed 1000 + id must
            be a seed); the paper's are 0-8 (Table 1).
        description: a free-text label for tables and figures.
        seed: noise seed, integer in [0, 2**32 - 1] (``noise.seed_context``); a scenario
            loaded without one gets 1000 + id.
        duration: simulated time [s] (100 s: 1.5 laps of the circle), at most 1e6 s; every
            sampled part ticks at most 1e7 times in it (``config.checks.MAX_TICKS``).
        noise: the disturbances (:class:`UniformNoise`).
        joint_sensor: how the joints are measured: ``!AdditiveNoise`` (the paper's, default:
            ``noise``'s δ0 and δ1 added), ``!Encoder`` (quantised angles; rates measured with
            δ1 or differentiated) or ``!GaussianNoise``.
        base_sensor: how the base is measured: ``!TrueBaseState`` (the paper's, default) or
            ``!BaseNoise`` (star tracker and gyro errors).
        controller: the control law: :class:`IoDecoupling` (the paper's, default; YAML tag
            ``!IoDecoupling``), or a baseline, ``!GjmRmrc``, ``!GjmTranspose`` or ``!JointPd``.
        compensation: what sits between the noisy measurement and the controller:
            ``!NoCompensation`` (the paper, default), ``!LowPass`` or ``!Kalman``.
        robot: the model, its initial joint positions and its end effectors' tasks and paths
            (:class:`Robot`).
        measurement_delay: the measured state reaches the controller this many control
            periods late (an integer in [0, 1e6], its delay line holds that many states, and
            the delay at most the duration; Drake's ``DiscreteTimeDelay``; 0: the paper's, none).
        torque_limit: every joint's torque is saturated at ± this [N m] after the torque noise
            (Drake's ``Saturation``; the logged ``u`` is what was applied); 0: no limit (the
            paper's).
        payload: a captured object held at an end effector (:class:`Payload`; mass 0: none).
        model_error: the controller's model's relative mass and inertia errors
            (:class:`ModelErrors`; zeros: exact, the paper's).
        reaction_wheels: wheels in the base (:class:`ReactionWheels`; no axes: none).
        thrusters: thrusters on the base (:class:`ThrusterSet`; no positions: none).
        base_task: "none" (the paper's), "attitude" (hold the base's start orientation),
            "pose" (its start position and orientation; needs thrusters).
        target: a tumbling object to catch (:class:`~ffsat_drake.config.capture.Target`;
            model_file "": none, the paper's).
        capture: how it is caught (:class:`~ffsat_drake.config.capture.Capture`: the grasp,
            the contact model, the discrete plant's step); read only with a target.
        identification: ``!NoIdentification`` (default) or ``!Momentum``: the payload's
            inertial parameters estimated over a window (``config.identification``).
        trajectory_start: every task's reference is held at its t = 0 value until this time
            [s], then runs as y_d(t − trajectory_start) (0: the paper's, at once), e.g. to
            identify a payload while holding still.
        log_period: period of the logged samples [s] (10 ms); at most 1e6 samples in a run
            (``config.checks.MAX_LOG_SAMPLES``).
        steady_fraction: the steady window is t >= steady_fraction * duration.
        simulator_config: Drake's ``SimulatorConfig`` (integrator, accuracy, max step size [s],
            error control, realtime rate, publish every step); start_time must stay 0.
    """

    id: int = field(default=0, metadata={"bound": ">= 0", "max": MAX_SEED - SEED_BASE})
    description: str = ""
    seed: int = field(default=SEED_BASE, metadata={"bound": "seed"})
    duration: float = _number(100.0, bound="> 0", unit="s", max=1e6)
    noise: UniformNoise = field(default_factory=UniformNoise)
    joint_sensor: JointSensor = field(default_factory=AdditiveNoise, metadata={"neutral": {}})
    controller: Controller = field(default_factory=IoDecoupling)
    compensation: Compensation = field(default_factory=NoCompensation)
    robot: Robot = field(default_factory=Robot)
    measurement_delay: int = field(
        default=0, metadata={"bound": ">= 0", "max": 10**6, "neutral": 0}
    )
    torque_limit: float = _number(0.0, bound=">= 0", unit="N m", metadata_extra={"neutral": 0.0})
    base_sensor: BaseSensing = field(default_factory=TrueBaseState, metadata={"neutral": {}})
    payload: Payload = field(default_factory=Payload, metadata={"neutral": "default"})
    model_error: ModelErrors = field(default_factory=ModelErrors, metadata={"neutral": "default"})
    reaction_wheels: ReactionWheels = field(
        default_factory=ReactionWheels, metadata={"neutral": "default"}
    )
    base_task: str = field(default="none", metadata={"choices": BASE_TASKS, "neutral": "none"})
    thrusters: ThrusterSet = field(default_factory=ThrusterSet, metadata={"neutral": "default"})
    target: Target = field(default_factory=Target, metadata={"neutral": "default"})
    capture: Capture = field(default_factory=Capture, metadata={"neutral": "default"})
    identification: Identification = field(
        default_factory=NoIdentification, metadata={"neutral": {}}
    )
    trajectory_start: float = _number(0.0, bound=">= 0", unit="s", metadata_extra={"neutral": 0.0})
    log_period: float = _number(1e-2, bound="> 0", unit="s")
    steady_fraction: float = _number(0.6, bound="[0, 1)")
    simulator_config: SimulatorConfig = field(default_factory=default_simulator_config)

    def tasks(self) -> tuple[Task, ...]:
        """What the controller tracks: the end effectors' tasks, then the base's (if any)."""
        kind = {"attitude": "orientation", "pose": "pose"}.get(self.base_task)
        base = (Task(self.robot.base_body, kind),) if kind else ()
        return self.robot.tasks() + base

    # Equal iff the plain data is equal (ndarray and SimulatorConfig have no usable ==).
    def __eq__(self, other):
        if not isinstance(other, Scenario):
            return NotImplemented
        return scenario_to_dict(self) == scenario_to_dict(other)

    __hash__ = None

    # SimulatorConfig does not pickle; a Scenario must (process pools send it to workers).
    def __getstate__(self):
        state = dict(self.__dict__)
        config = self.simulator_config
        state["simulator_config"] = {f.name: getattr(config, f.name) for f in config.__fields__}
        return state

    def __setstate__(self, state):
        state = dict(state)
        if isinstance(state["simulator_config"], dict):
            state["simulator_config"] = SimulatorConfig(**state["simulator_config"])
        self.__dict__.update(state)


@functools.cache
def neutral_fields() -> dict[str, object]:
    """The Scenario fields added after campaigns existed, by dotted path (``"torque_limit"``;
    ``"controller.ki"``: a field of an alternative) -> the plain data (``scenario_to_dict``'s
    form) at which the field changes nothing, its feature off. A field declares it with the
    metadata ``"neutral"`` (``"default"``: its default value). Computed once: the caller must
    not change the mapping."""
    found = {}
    for path, _, f in walk_types(Scenario):
        if "neutral" in f.metadata:
            value = f.metadata["neutral"]
            found[path] = plain_data(f.default(), f.type) if value == "default" else value
    return found


def without_neutral(data: dict) -> dict:
    """A scenario's plain data without the fields that hold their neutral value
    (:func:`neutral_fields`): ``campaigns.plan.run_key`` hashes this, so a campaign begun before
    a field existed still resumes. ``data`` is left as it is: the result is a new top-level
    mapping whose parts are shared with ``data`` but for those a neutral field is removed
    from (copied)."""
    result = dict(data)
    for path, value in neutral_fields().items():
        *parents, name = path.split(".")
        holder = result
        for parent in parents:
            holder = holder.get(parent) if isinstance(holder, dict) else None
        if isinstance(holder, dict) and name in holder and holder[name] == value:
            holder = result
            for parent in parents:  # copy the parts on the way: data keeps its own
                holder[parent] = dict(holder[parent])
                holder = holder[parent]
            del holder[name]
    return result


def scenario_to_dict(scenario: Scenario) -> dict:
    """The scenario as plain data (dicts, lists, str, int, float, bool): JSON- and YAML-ready,
    every field included, an alternative other than a Union's first marked by its tag under the
    key ``_tag`` (pydrake's raw YAML form, e.g. ``{"_tag": "!LowPass", "cutoff": 200.0}``).
    ``config.files.scenario_from_dict`` inverts it exactly. A direct walk over the types (the
    same data as ``yaml_load_data(yaml_dump_typed(scenario))`` at a hundredth of the cost:
    planning a campaign computes it for every run)."""
    return plain_data(scenario, Scenario)
