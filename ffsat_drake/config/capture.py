"""A tumbling object to catch (``Scenario.target``) and how it is caught (``Scenario.capture``),
issue #31. Neutral defaults: no target (``target.model_file`` ""), the paper's scenarios
unchanged: a scenario with a target runs on a discrete SAP plant (``capture.time_step``), one
without on its continuous plant as before.

What is not built yet is refused before anything runs, in one line that names it
(:func:`check_capture`): the jawed gripper, detumbling with thrusters (so a base pose task,
which needs them), a measurement delay and a Kalman filter with a target, and more than one
end effector.
"""

from collections.abc import Callable
from dataclasses import dataclass, field

from ffsat_drake.capture import CONTACT_MODELS, DEFAULT_TIME_STEP
from ffsat_drake.config.fields import MIN_PERIOD, _Normalised, _number
from ffsat_drake.target import DEFAULT_SENSOR_PERIOD, GRAPPLE_FRAME, TARGET_BODY

# No `from __future__ import annotations` here: yaml_load_typed reads the field types.

#: ``capture.end``: the run ends at its duration, or once the grasp holds.
CAPTURE_ENDS = ("duration", "grasp")
#: The hold law's default bandwidth [rad/s] (``Capture.hold_bandwidth``): the arm's joints
#: settle to 1e-4 of their rate at the grasp in about 6 s.
DEFAULT_HOLD_BANDWIDTH = 2.0
#: The default rate below which the stack counts as detumbled [deg/s] (issue #31: an object
#: much lighter than the robot, once held, already turns the stack slower than 0.1 deg/s).
DEFAULT_DETUMBLE_THRESHOLD = 0.01

#: The largest capture step [s]: SAP's weld halves a gap every step, and the grasp condition is
#: checked once per step, so a step much above the control period (1 ms) misses the grasp.
MAX_TIME_STEP = 1e-2


@dataclass
class TargetSensor(_Normalised):
    """How the object's pose and twist are measured (``target.make_target_sensor``): the true
    state plus Gaussian noise, drawn every ``period`` and held; the prediction latches each
    measurement. Default: no noise (``target.DEFAULT_POSITION_NOISE`` etc. state a
    vision-based tracker's levels: 1 mm, 1 mrad, 0.5 mrad/s, 1 mm/s).

    Fields:
        position_noise: σ of each coordinate of the body's origin [m].
        attitude_noise: σ of each component of the attitude error's rotation vector [rad].
        angular_velocity_noise: σ of each component of ω_WT [rad/s].
        velocity_noise: σ of each component of v_WT [m/s].
        period: time between two measurements [s] (10 Hz), at least 1 µs.
    """

    position_noise: float = _number(0.0, bound=">= 0", unit="m", max=1.0)
    attitude_noise: float = _number(0.0, bound=">= 0", unit="rad", max=1.0)
    angular_velocity_noise: float = _number(0.0, bound=">= 0", unit="rad/s", max=1.0)
    velocity_noise: float = _number(0.0, bound=">= 0", unit="m/s", max=1.0)
    period: float = _number(DEFAULT_SENSOR_PERIOD, bound="> 0", unit="s", min=MIN_PERIOD)


@dataclass
class Target(_Normalised):
    """The free object to catch (``target.add_target``, ``target.set_target_state``).

    Fields:
        model_file: its SDFormat file (one free body with a grapple frame); "" (the default)
            is no target. The shipped box is ``models/target_box.sdf`` (``target.py`` states
            its mass and inertia). A relative path in a YAML file is relative to that file's
            folder (stored resolved), as ``robot.model_file``.
        body: the free body.
        grapple_frame: the frame on it the end effector is to meet.
        position: the body's origin in the world at t = 0 [m].
        rpy: its roll-pitch-yaw in the world at t = 0 [rad].
        velocity: its origin's velocity at t = 0 [m/s], world.
        angular_velocity: its angular velocity at t = 0 [rad/s], world.
        sensor: how its pose and twist are measured (:class:`TargetSensor`; default exact).
    """

    model_file: str = field(default="", metadata={"file": True})
    body: str = TARGET_BODY
    grapple_frame: str = GRAPPLE_FRAME
    position: list[float] = field(
        default_factory=lambda: [2.2, 0.0, 0.0], metadata={"length": 3, "unit": "m"}
    )
    rpy: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 0.0], metadata={"length": 3, "unit": "rad"}
    )
    velocity: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 0.0], metadata={"length": 3, "unit": "m/s"}
    )
    angular_velocity: list[float] = field(
        default_factory=lambda: [0.0, 0.0, 0.0], metadata={"length": 3, "unit": "rad/s"}
    )
    sensor: TargetSensor = field(default_factory=TargetSensor)

    @property
    def present(self) -> bool:
        """Whether the scenario has a target (a model file is named)."""
        return bool(self.model_file)


@dataclass
class Weld(_Normalised):
    """The idealised grasp: Drake's weld constraint from the end-effector frame to the
    grapple frame (``capture.WeldGrasp``), switched on at the first plant step after which
    |p_EH| <= ``position_tolerance`` and |v_EH| <= ``velocity_tolerance``. A weld switched on
    across a gap closes it within a few steps and makes momentum (``capture.py``: 5 mm at 1 ms,
    3.7e-4 of the object's angular momentum): keep the tolerances small.

    Fields:
        position_tolerance: the largest gap at which the weld is switched on [m].
        velocity_tolerance: the largest relative speed of the grapple frame's origin [m/s].
    """

    position_tolerance: float = _number(0.005, bound="> 0", unit="m", max=0.1)
    velocity_tolerance: float = _number(0.005, bound="> 0", unit="m/s", max=1.0)

    #: What is not built of this grasp (None: it is).
    missing = None


@dataclass
class JawedGripper(_Normalised):
    """A gripper whose jaws close on the handle through contact with friction: not built yet
    (issue #31, point 3); a scenario that names it is refused before it runs."""

    missing = "capture.grasp = !JawedGripper: the jawed gripper is not built yet; use !Weld"


#: ``Scenario.capture.grasp``: how the end effector holds the object (tag ``!Weld``, default).
Grasp = Weld | JawedGripper


@dataclass
class Capture(_Normalised):
    """How the object is caught (only read when ``target.model_file`` names one).

    Fields:
        grasp: ``!Weld`` (default; :class:`Weld`) or ``!JawedGripper`` (not built yet).
        contact: Drake's contact model of the robot and the object: "point" or
            "hydroelastic" (with point contact where a pair declares no hydroelastic
            properties).
        time_step: the discrete plant's step [s] (SAP; 1 ms, the control period: the grasp
            condition is checked once per step), at least 1 µs and at most 10 ms.
        end: when the run ends: "duration" (default: at ``duration``) or "grasp" (one
            ``log_period`` after the weld holds, ``capture.HOLD_STEPS`` plant steps after its
            switch, or at ``duration`` if it never does): a campaign that measures the
            capture alone need not simulate what follows it.
        inertia_error: the relative error of the held object's rotational inertia (about its
            centre of mass) in the controller's model after the grasp: the model holds
            1 + ``inertia_error`` times the true one (mass and centre of mass exact; 0, the
            default: known exactly), more than -1 and at most 1.
        hold_bandwidth: ω_n [rad/s] of the hold law after the grasp (``detumble.DetumbleLaw``:
            Kp = ω_n², Kd = 2 ω_n on the arm's joints, Kd on the base's rate with reaction
            wheels), more than 0 and at most 100.
        detumble_threshold: the rate [deg/s] below which the stack counts as detumbled
            (``detumble_time``) and the arm and, with wheels, the base as at rest (the phase
            "hold"), more than 0 and at most 10.
    """

    grasp: Grasp = field(default_factory=Weld)
    contact: str = field(default="point", metadata={"choices": tuple(CONTACT_MODELS)})
    time_step: float = _number(DEFAULT_TIME_STEP, bound="> 0", unit="s", min=MIN_PERIOD,
                               max=MAX_TIME_STEP)  # fmt: skip
    end: str = field(default="duration", metadata={"choices": CAPTURE_ENDS, "neutral": "duration"})
    inertia_error: float = _number(0.0, bound="> -1", unit="1", max=1.0,
                                   metadata_extra={"neutral": 0.0})  # fmt: skip
    hold_bandwidth: float = _number(DEFAULT_HOLD_BANDWIDTH, bound="> 0", unit="rad/s", max=100.0,
                                    metadata_extra={"neutral": DEFAULT_HOLD_BANDWIDTH})  # fmt: skip
    detumble_threshold: float = _number(
        DEFAULT_DETUMBLE_THRESHOLD, bound="> 0", unit="deg/s", max=10.0,
        metadata_extra={"neutral": DEFAULT_DETUMBLE_THRESHOLD},
    )  # fmt: skip


def check_capture(scenario, fail: Callable[[str, str, object], None]) -> None:
    """Refuses, in one line, a scenario with a target that asks for what is not built yet:
    ``fail(message, key, value)``. Nothing for a scenario without a target."""
    if not scenario.target.present:
        return
    grasp = scenario.capture.grasp
    if grasp.missing:
        fail(grasp.missing.split(": ", 1)[1], "capture.grasp", f"!{type(grasp).__name__}")
    for key, neutral, what in (
        ("thrusters.positions", [], "detumbling with thrusters"),
        ("measurement_delay", 0, "a measurement delay"),
    ):
        value = scenario
        for name in key.split("."):
            value = getattr(value, name)
        if value != neutral:
            fail(f"{what} with a target is not built yet (issue #31)", key, value)
    reason = scenario.compensation.target_refusal
    if reason:
        fail(f"with a target is not built yet: {reason}", "compensation",
             f"!{type(scenario.compensation).__name__}")  # fmt: skip
    if len(scenario.robot.end_effectors) != 1:
        fail("a target is caught by one end effector (not built for more)",
             "robot.end_effectors", len(scenario.robot.end_effectors))  # fmt: skip
