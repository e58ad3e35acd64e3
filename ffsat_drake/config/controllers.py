"""The control laws' settings: the paper's :class:`IoDecoupling` and the field's baselines, the
alternatives of ``Scenario.controller`` (chosen in YAML by their tags), and their command-line
names (:data:`LAWS`)."""

import typing
from dataclasses import dataclass, field

import numpy as np

from ffsat_drake.config.fields import MIN_PERIOD, _Normalised, _number
from ffsat_drake.control import MODES, NULL_SPACE_MODES


@dataclass
class IoDecoupling(_Normalised):
    """The paper's input-output decoupling law (eqs. 28-39), ``io_decoupling``.

    Fields:
        kp, kd: the PD gains of eq. (39) [1/s², 1/s], per task output (m of them: 3 per
            position task, 6 per pose task): a positive scalar (times the m x m identity), a
            list of m positive numbers (a diagonal), or an m x m list of lists (symmetric
            positive definite). Stored as a float ``numpy.ndarray`` of shape (), (m,) or
            (m, m). Paper: 10 and 50.
        ki: the integral gain [1/s³], one number >= 0 for every task output (times the m x m
            identity): v gains -Ki z, z = ∫e dt (the controller's ``ki``; a sampled z, so
            ``mode`` must be "sampled" when it is not 0). 0 (default, the paper's): no integral
            term, and the run is as without the field. A scalar here: a list per output would
            need ``config.checks`` to accept a non-negative gain (it checks the ndarray gains
            as positive, through ``gain_matrix``); the controller itself takes m numbers.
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
    ki: float = _number(0.0, bound=">= 0", unit="1/s³", metadata_extra={"neutral": 0.0})
    mode: str = field(default="sampled", metadata={"choices": MODES})
    period: float = _number(1e-3, bound="> 0", unit="s", min=MIN_PERIOD)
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
    period: float = _number(1e-3, bound="> 0", unit="s", min=MIN_PERIOD)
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
    period: float = _number(1e-3, bound="> 0", unit="s", min=MIN_PERIOD)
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
    period: float = _number(1e-3, bound="> 0", unit="s", min=MIN_PERIOD)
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
