"""The configuration types: one :class:`Scenario` of nested dataclasses, in the style of Drake's
``examples/hardware_sim`` (a part with alternatives is a ``typing.Union``, chosen in YAML by a
tag such as ``compensation: !LowPass {cutoff: 200}``).

Each numeric field carries its bound and unit as field metadata (:func:`_number`); the one
validator (``config.checks``) reads them, so a new field is checked by declaring it here.
"""

import dataclasses
import math
import typing
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_data
from pydrake.systems.analysis import SimulatorConfig

from ffsat_drake.estimators import DEFAULT_KALMAN_ACCEL_STD, DEFAULT_LOWPASS_CUTOFF
from ffsat_drake.io_decoupling import MODES, NULL_SPACE_MODES
from ffsat_drake.plant import BASE_BODY, END_EFFECTOR_FRAME
from ffsat_drake.tasks import TASK_KINDS, Task
from ffsat_drake.util import is_real

# No `from __future__ import annotations` here: yaml_load_typed reads the field types, which
# must be real types, not strings.

SEED_BASE = 1000
"""A scenario without an explicit seed gets ``SEED_BASE + id`` (the paper's use the same rule)."""


def _number(default, *, bound: str = "", unit: str = "", metadata_extra=None, **kwargs):
    """A dataclass field with its allowed range: ``bound`` is "" (any finite number), "> 0",
    ">= 0", "> 1" or "[0, 1)"; ``unit`` is shown in error messages; ``metadata_extra`` adds
    metadata (``"neutral"``: the value that leaves a run as it was, see :func:`neutral_fields`)."""
    metadata = {"bound": bound, "unit": unit, **(metadata_extra or {})}
    if callable(default):
        return field(default_factory=default, metadata=metadata, **kwargs)
    return field(default=default, metadata=metadata, **kwargs)


def _normalise(obj) -> None:
    """Coerces ints to floats in float fields, sequences of numbers to list[float] and gains to
    float ndarrays (so ``dataclasses.replace(s, duration=5)`` is typed like a loaded value).
    Values that do not convert are left for the validator to report."""
    for f in dataclasses.fields(obj):
        value = getattr(obj, f.name)
        if f.type is float and is_real(value):
            setattr(obj, f.name, float(value))
        elif f.type is int and isinstance(value, np.integer):
            setattr(obj, f.name, int(value))
        elif f.type == list[float]:
            try:
                items = list(value)
            except TypeError:
                continue
            if all(is_real(x) for x in items):
                setattr(obj, f.name, [float(x) for x in items])
        elif f.type == dict[str, float] and isinstance(value, dict):
            setattr(obj, f.name, {k: float(v) if is_real(v) else v for k, v in value.items()})
        elif f.type is np.ndarray:
            try:
                setattr(obj, f.name, np.array(value, dtype=float))
            except (TypeError, ValueError):
                pass


class _Normalised:
    def __post_init__(self):
        _normalise(self)


@dataclass
class UniformNoise(_Normalised):
    """The paper's homogeneous noise (section 6, Table 1): uniform on [-a, a], a new draw every
    ``period``, held in between, each channel independent.

    Fields:
        delta_q: δ0, half-width on each measured joint angle q_r [rad].
        delta_v: δ1, half-width on each measured joint rate q̇_r [rad/s].
        delta_u: δu, half-width on each applied joint torque [N m].
        period: time between two draws [s] (1 ms: one draw per control tick).
    """

    delta_q: float = _number(0.0, bound=">= 0", unit="rad")
    delta_v: float = _number(0.0, bound=">= 0", unit="rad/s")
    delta_u: float = _number(0.0, bound=">= 0", unit="N m")
    period: float = _number(1e-3, bound="> 0", unit="s")


@dataclass
class IoDecoupling(_Normalised):
    """The paper's input-output decoupling law (eqs. 28-39), ``io_decoupling``.

    Fields:
        kp, kd: the PD gains of eq. (39) [1/s², 1/s], per task output (m of them: 3 per
            position task, 6 per pose task): a positive scalar (times the m x m identity), a
            list of m positive numbers (a diagonal), or an m x m list of lists (symmetric
            positive definite). Stored as a float ``numpy.ndarray`` of shape (), (m,) or
            (m, m). Paper: 10 and 50.
        mode: "sampled" (zero-order hold every ``period``) or "continuous" (the paper's ideal
            law, evaluated at every integrator stage).
        period: the sampled controller's period [s].
        max_condition_number: the largest cond(Ḡ) = σ_max/σ_min the controller accepts;
            beyond it the run stops as a (dynamic) singularity.
        min_singular_value: the smallest σ_min(Ḡ) accepted [(m/s²)/(N m)] (0: no such check).
        null_space: for a robot with more joints than outputs (n > m), what the joints do
            that the task leaves free: "damp_joints" (the internal motion is damped) or
            "base_rate" (it is used to keep the base's angular velocity small); see
            ``io_decoupling``.
        null_space_gain: k [1/s], the rate at which the internal motion follows that choice.
    """

    kp: np.ndarray = field(default_factory=lambda: np.array(10.0), metadata={"gain": True})
    kd: np.ndarray = field(default_factory=lambda: np.array(50.0), metadata={"gain": True})
    mode: str = field(default="sampled", metadata={"choices": MODES})
    period: float = _number(1e-3, bound="> 0", unit="s")
    max_condition_number: float = _number(1e4, bound="> 1")
    min_singular_value: float = _number(0.0, bound=">= 0")
    null_space: str = field(default="damp_joints", metadata={"choices": NULL_SPACE_MODES})
    null_space_gain: float = _number(1.0, bound=">= 0", unit="1/s")


@dataclass
class GjmRmrc(_Normalised):
    """Resolved-motion-rate control through the Generalized Jacobian
    (``baselines.GjmRmrcController``): q̇_d = J*⁺(ẏ_d - k e), u = kv (q̇_d - q̇_r). Sampled at
    ``period``. Defaults tuned once on the paper's robot, scenario 0 (README), and used for
    every scenario.

    Fields:
        k: the task-error rate [1/s].
        kv: the joint-rate servo gain [N m s/rad], every joint.
        period: the control period [s].
        min_singular_value: the smallest σ_min(J*) accepted; below it the run stops.
    """

    k: float = _number(1.0, bound="> 0", unit="1/s")
    kv: float = _number(50.0, bound="> 0", unit="N m s/rad")
    period: float = _number(1e-3, bound="> 0", unit="s")
    min_singular_value: float = _number(1e-3, bound=">= 0")


@dataclass
class GjmTranspose(_Normalised):
    """The transposed generalized Jacobian PD (``baselines.GjmTransposeController``):
    u = -J*ᵀ(kp e + kd ė) - kv q̇_r, no model inversion. Sampled at ``period``; defaults as
    :class:`GjmRmrc`'s.

    Fields:
        kp: the task stiffness [N/m] (a pose task's orientation rows: N m/rad).
        kd: the task damping [N s/m] (N m s/rad).
        kv: the joint damping [N m s/rad].
        period: the control period [s].
        min_singular_value: the smallest σ_min(J*) accepted.
    """

    kp: float = _number(200.0, bound="> 0", unit="N/m")
    kd: float = _number(100.0, bound="> 0", unit="N s/m")
    kv: float = _number(1.0, bound="> 0", unit="N m s/rad")
    period: float = _number(1e-3, bound="> 0", unit="s")
    min_singular_value: float = _number(1e-3, bound=">= 0")


@dataclass
class JointPd(_Normalised):
    """Joint-space PD on the joint path resolved offline through J*
    (``baselines.JointPdController``, ``baselines.resolve_joint_path``):
    u = kp (q_d - q_r) + kd (q̇_d - q̇_r). Sampled at ``period``; defaults as :class:`GjmRmrc`'s.

    Fields:
        kp: joint stiffness [N m/rad], every joint.
        kd: joint damping [N m s/rad].
        path_gain: the rate [1/s] at which the resolved path's end-effector error decays.
        path_step: the resolution's integration step [s].
        period: the control period [s].
        min_singular_value: the smallest σ_min(J*) accepted (along the resolved path too).
    """

    kp: float = _number(100.0, bound="> 0", unit="N m/rad")
    kd: float = _number(50.0, bound="> 0", unit="N m s/rad")
    path_gain: float = _number(1.0, bound="> 0", unit="1/s")
    path_step: float = _number(1e-2, bound="> 0", unit="s")
    period: float = _number(1e-3, bound="> 0", unit="s")
    min_singular_value: float = _number(1e-3, bound=">= 0")


Controller = typing.Union[IoDecoupling, GjmRmrc, GjmTranspose, JointPd]  # noqa: UP007

#: The command line's names of the control laws (``--law NAME``, ``--laws NAME...``).
LAWS = {
    "io_decoupling": IoDecoupling,
    "gjm_rmrc": GjmRmrc,
    "gjm_transpose": GjmTranspose,
    "joint_pd": JointPd,
}


def law_name(controller) -> str:
    """The command-line name of a controller value ("io_decoupling", "gjm_rmrc", ...)."""
    return next(k for k, v in LAWS.items() if isinstance(controller, v))


@dataclass
class NoCompensation:
    """The paper's setting: the controller sees the noisy measurement as it is."""


@dataclass
class LowPass(_Normalised):
    """A first-order low-pass filter on the measured state (``estimators.StateLowPassFilter``).

    Fields:
        cutoff: ω_c [rad/s]; it must keep the sampled loop stable with the controller's gains
            (200 = 4 Kd: the fast closed-loop pair stays real).
    """

    cutoff: float = _number(DEFAULT_LOWPASS_CUTOFF, bound="> 0", unit="rad/s")


@dataclass
class Kalman(_Normalised):
    """A Kalman filter of the joint states driven by the commanded torque through the dynamics
    (``estimators.JointKalmanFilter``).

    Fields:
        accel_std: the model error σ_m of the predicted joint acceleration [rad/s²] (process
            noise added to the torque noise's share).
    """

    accel_std: float = _number(DEFAULT_KALMAN_ACCEL_STD, bound="> 0", unit="rad/s²")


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
        omega: ω [rad/s], any finite value (negative turns clockwise about the normal); the
            paper's 0.03π.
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
        rate: ρ [rad/s] about ``axis`` (0 = hold the initial orientation).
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
    task: str = field(default="position", metadata={"choices": TASK_KINDS})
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
        id: scenario number (integer >= 0); the paper's are 0-8 (Table 1).
        description: a free-text label for tables and figures.
        seed: noise seed, integer in [0, 2**32 - 1] (``noise.seed_context``); a scenario
            loaded without one gets 1000 + id.
        duration: simulated time [s] (100 s: 1.5 laps of the circle).
        noise: the disturbances (:class:`UniformNoise`).
        controller: the control law: :class:`IoDecoupling` (the paper's, default; YAML tag
            ``!IoDecoupling``), or a baseline, ``!GjmRmrc``, ``!GjmTranspose`` or ``!JointPd``.
        compensation: what sits between the noisy measurement and the controller:
            ``!NoCompensation`` (the paper, default), ``!LowPass`` or ``!Kalman``.
        robot: the model, its initial joint positions and its end effectors' tasks and paths
            (:class:`Robot`).
        measurement_delay: the measured state reaches the controller this many control
            periods late (an integer >= 0; Drake's ``DiscreteTimeDelay``; 0: the paper's, none).
        torque_limit: every joint's torque is saturated at ± this [N m] after the torque noise
            (Drake's ``Saturation``; the logged ``u`` is what was applied); 0: no limit (the
            paper's).
        log_period: period of the logged samples [s] (10 ms).
        steady_fraction: the steady window is t >= steady_fraction * duration.
        simulator_config: Drake's ``SimulatorConfig`` (integrator, accuracy, max step size [s],
            error control, realtime rate, publish every step); start_time must stay 0.
    """

    id: int = field(default=0, metadata={"bound": ">= 0"})
    description: str = ""
    seed: int = field(default=SEED_BASE, metadata={"bound": "seed"})
    duration: float = _number(100.0, bound="> 0", unit="s")
    noise: UniformNoise = field(default_factory=UniformNoise)
    controller: Controller = field(default_factory=IoDecoupling)
    compensation: Compensation = field(default_factory=NoCompensation)
    robot: Robot = field(default_factory=Robot)
    measurement_delay: int = field(default=0, metadata={"bound": ">= 0", "neutral": 0})
    torque_limit: float = _number(0.0, bound=">= 0", unit="N m", metadata_extra={"neutral": 0.0})
    log_period: float = _number(1e-2, bound="> 0", unit="s")
    steady_fraction: float = _number(0.6, bound="[0, 1)")
    simulator_config: SimulatorConfig = field(default_factory=default_simulator_config)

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


def neutral_fields() -> dict[str, object]:
    """Top-level Scenario fields added after campaigns existed -> the value at which the field
    changes nothing (its feature is off): ``campaigns.plan.run_key`` leaves a field out while it
    holds that value, so campaigns begun before it resume."""
    return {
        f.name: f.metadata["neutral"]
        for f in dataclasses.fields(Scenario)
        if "neutral" in f.metadata
    }


def scenario_to_dict(scenario: Scenario) -> dict:
    """The scenario as plain data (dicts, lists, str, int, float, bool): JSON- and YAML-ready,
    every field included, an alternative other than a Union's first marked by its tag under the
    key ``_tag`` (pydrake's raw YAML form, e.g. ``{"_tag": "!LowPass", "cutoff": 200.0}``).
    ``config.files.scenario_from_dict`` inverts it exactly."""
    return yaml_load_data(yaml_dump_typed(scenario))


def with_trajectory(
    scenario: Scenario, trajectory: CircleTrajectory, *, index: int = 0
) -> Scenario:
    """``scenario`` with end effector ``index``'s desired path replaced by ``trajectory``."""
    end_effectors = list(scenario.robot.end_effectors)
    end_effectors[index] = dataclasses.replace(end_effectors[index], trajectory=trajectory)
    robot = dataclasses.replace(scenario.robot, end_effectors=end_effectors)
    return dataclasses.replace(scenario, robot=robot)


def with_changes(
    scenario: Scenario,
    *,
    seed: int | None = None,
    duration: float | None = None,
    law: str | None = None,
    mode: str | None = None,
    compensation: str | None = None,
    kp=None,
    kd=None,
    noise_scale: float | None = None,
) -> Scenario:
    """``scenario`` with the command line's overrides applied (None leaves a field as it is):
    the control ``law`` by its command-line name (:data:`LAWS`; a law the scenario already has
    keeps its settings, another starts from its defaults), then the paper law's ``mode`` and
    gains (``kp``, ``kd``: ignored by the baseline laws, whose gains have other units; they
    always run sampled), ``compensation`` by its command-line name (likewise), and
    ``noise_scale`` multiplying every noise amplitude. Not validated: that is
    ``config.validate``'s job, after."""
    changes = {k: v for k, v in (("seed", seed), ("duration", duration)) if v is not None}
    controller = scenario.controller
    if law is not None:
        kind = LAWS.get(law)
        if kind is None:
            controller = law  # validate reports it
        elif not isinstance(controller, kind):
            controller = kind()
    if isinstance(controller, IoDecoupling):
        if mode is not None:
            controller = dataclasses.replace(controller, mode=mode)
        if kp is not None:
            controller = dataclasses.replace(controller, kp=np.array(kp, dtype=float))
        if kd is not None:
            controller = dataclasses.replace(controller, kd=np.array(kd, dtype=float))
    changes["controller"] = controller
    if compensation is not None:
        kind = COMPENSATIONS.get(compensation)
        if kind is None:
            changes["compensation"] = compensation  # validate reports it
        elif not isinstance(scenario.compensation, kind):
            changes["compensation"] = kind()
    if noise_scale is not None:
        noise = scenario.noise
        changes["noise"] = dataclasses.replace(
            noise,
            delta_q=noise.delta_q * noise_scale,
            delta_v=noise.delta_v * noise_scale,
            delta_u=noise.delta_u * noise_scale,
        )
    return dataclasses.replace(scenario, **changes)
