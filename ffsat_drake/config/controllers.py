"""The control laws' settings: the paper's :class:`IoDecoupling` and the field's baselines, the
alternatives of ``Scenario.controller`` (chosen in YAML by their tags), and their command-line
names (:data:`LAWS`)."""

import dataclasses
import typing
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from ffsat_drake.config.fields import MIN_PERIOD, _Normalised, _number, shown
from ffsat_drake.control import MODES, NULL_SPACE_MODES
from ffsat_drake.loop_analysis import sampled_loop_is_stable

#: ``fail(message, key, value)``: how a law's own check reports (``config.checks`` gives it).
Fail = Callable[[str, str, object], None]


class _Law(_Normalised):
    """What the rest of the configuration asks of a control law, answered by the law itself,
    so that no module switches on its type: whether the paper law's command-line gains and
    modes apply, why it cannot take a base task, its sampled periods and its own checks."""

    #: The paper law's ``--kp``/``--kd`` grids and gain labels apply to it.
    takes_paper_gains: ClassVar[bool] = False
    #: It has modes (``--controller continuous|sampled``).
    has_modes: ClassVar[bool] = False
    #: Why it cannot take a base task ("": it can).
    base_task_refusal: ClassVar[str] = ""
    #: Its model of the payload can change during the run (``Payload.known: identified``).
    takes_payload_model: ClassVar[bool] = False

    def with_paper_overrides(self, *, mode=None, kp=None, kd=None):
        """The law with the command line's mode and gains: only the paper's law takes them (the
        baselines' gains have other units): the others are returned as they are."""
        return self

    def tick_periods(self) -> dict[str, float]:
        """Its sampled periods by field path (each bounds the number of ticks of a run)."""
        return {"controller.period": self.period}

    def check(self, scenario, fail: Fail) -> None:
        """Its checks that need the rest of ``scenario`` (none by default)."""


@dataclass
class IoDecoupling(_Law):
    """The paper's input-output decoupling law (eqs. 28-39), ``io_decoupling``.

    Fields:
        kp, kd: the PD gains of eq. (39) [1/s², 1/s], per task output (m of them: 3 per
            position task, 6 per pose task): a positive scalar (times the m x m identity), a
            list of m positive numbers (a diagonal), or an m x m list of lists (symmetric
            positive definite). Stored as a float ``numpy.ndarray`` of shape (), (m,) or
            (m, m). Paper: 10 and 50.
        ki: the integral gain [1/s³] per task output: a number >= 0 (times the m x m
            identity) or a list of m numbers >= 0 (Ki = diag(ki)), stored as a float
            ``numpy.ndarray`` of shape () or (m,): v gains -Ki z, z = ∫e dt (the controller's
            ``ki``; a sampled z, so ``mode`` must be "sampled" when it is not 0). 0 (default,
            the paper's): no integral term, and the run is as without the field (a scalar
            keeps the run key it had as a float field).
        mode: "sampled" (zero-order hold every ``period``) or "continuous" (the paper's ideal
            law, evaluated at every integrator stage).
        period: the sampled controller's period [s], at least 1 µs (``fields.MIN_PERIOD``; as
            every law's).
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
    ki: np.ndarray = field(
        default_factory=lambda: np.array(0.0),
        metadata={"gain": "diagonal", "bound": ">= 0", "unit": "1/s³", "neutral": 0.0},
    )
    mode: str = field(default="sampled", metadata={"choices": MODES})
    period: float = _number(1e-3, bound="> 0", unit="s", min=MIN_PERIOD)
    max_condition_number: float = _number(1e4, bound="> 1")
    min_singular_value: float = _number(0.0, bound=">= 0")
    null_space: str = field(default="damp_joints", metadata={"choices": NULL_SPACE_MODES})
    null_space_gain: float = _number(1.0, bound=">= 0", unit="1/s")

    takes_paper_gains: ClassVar[bool] = True
    has_modes: ClassVar[bool] = True
    takes_payload_model: ClassVar[bool] = True

    def with_paper_overrides(self, *, mode=None, kp=None, kd=None) -> "IoDecoupling":
        changes = {"mode": mode} if mode is not None else {}
        changes.update({k: np.array(v, dtype=float) for k, v in (("kp", kp), ("kd", kd))
                        if v is not None})  # fmt: skip
        return dataclasses.replace(self, **changes) if changes else self

    def check(self, scenario, fail: Fail) -> None:
        """The integral term is sampled; and the sampled loop must be stable with the
        scenario's low-pass (if any) and Ki (``loop_analysis.sampled_loop_is_stable``, at the
        controller's period: the hold the loop runs at): the cut-off first, then Ki."""
        integral = bool(np.any(self.ki > 0))
        if integral and self.mode != "sampled":
            fail("must be 0 with mode 'continuous' (the integral term is sampled)",
                 "controller.ki", self.ki)  # fmt: skip
        gains = {"kp": self.kp, "kd": self.kd, "period": self.period}
        cutoff = scenario.compensation.loop_cutoff
        named = f"kp = {shown(self.kp)}, kd = {shown(self.kd)}"
        if cutoff is not None and not sampled_loop_is_stable(cutoff=cutoff, **gains):
            fail(f"makes the sampled loop with {named} unstable; raise it (the loop needs a "
                 "cut-off well above Kp/Kd, see loop_analysis.lowpass_loop_analysis)",
                 "compensation.cutoff", cutoff)  # fmt: skip
        # Ki = diag(ki): one loop of every output's gain (Kp, Kd may couple the outputs).
        if integral and not sampled_loop_is_stable(cutoff=cutoff, ki=self.ki, **gains):
            fail(f"makes the sampled loop with {named}"
                 + (f" and the {cutoff:g} rad/s low-pass" if cutoff is not None else "")
                 + " unstable; lower it (continuous and unfiltered the loop needs Ki < Kp Kd)",
                 "controller.ki", self.ki)  # fmt: skip


@dataclass
class GjmRmrc(_Law):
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
    period: float = _number(1e-3, bound="> 0", unit="s", min=MIN_PERIOD)
    min_singular_value: float = _number(1e-3, bound=">= 0")

    base_task_refusal: ClassVar[str] = (
        "its joint servo integrates J*⁺ ẏ_d, which the held attitude's rows would make the "
        "wheels' rates, untested"
    )


@dataclass
class GjmTranspose(_Law):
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
    period: float = _number(1e-3, bound="> 0", unit="s", min=MIN_PERIOD)
    min_singular_value: float = _number(1e-3, bound=">= 0")

    base_task_refusal: ClassVar[str] = "its torque J*ᵀ K e mixes metres and radians in one gain"


@dataclass
class JointPd(_Law):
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
    period: float = _number(1e-3, bound="> 0", unit="s", min=MIN_PERIOD)
    min_singular_value: float = _number(1e-3, bound=">= 0")

    base_task_refusal: ClassVar[str] = (
        "it resolves a joint path from the end effectors' circles only"
    )

    def tick_periods(self) -> dict[str, float]:
        return {"controller.period": self.period, "controller.path_step": self.path_step}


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
