"""What every control law shares: its gains as matrices (the one gain check, for the controllers'
arguments and the scenario files), the task-count check, the error a law raises when it can
no longer give a meaningful torque (a dynamic singularity, a non-finite value), and the paper
law's modes and null-space choices (here, light to import: the configuration names them
without loading the law's numba kernels)."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import numpy.typing as npt
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, LeafSystem

from ffsat_drake.plant import ModelError, check_plant
from ffsat_drake.tasks import Task, num_outputs
from ffsat_drake.util import brief, check_number

#: The paper law's modes: its ideal continuous form, or sampled with a zero-order hold.
MODES = ("continuous", "sampled")
#: What a redundant robot's joints do in the task's null space (``io_decoupling``).
NULL_SPACE_MODES = ("damp_joints", "base_rate")


class SingularityError(RuntimeError):
    """Ḡ is singular or ill-conditioned at the controller's estimated state (a dynamic
    singularity), or the law produced a non-finite value: the torque would be meaningless."""


def gain_matrix(
    value: npt.ArrayLike, *, name: str = "gain", size: int = 3, nonnegative_diagonal: bool = False
) -> np.ndarray:
    """A gain as its ``size`` x ``size`` symmetric positive-definite matrix (one row per task
    output), from a positive number, ``size`` positive numbers (the diagonal) or a
    ``size`` x ``size`` SPD matrix (``nonnegative_diagonal``, for Ki: a number or ``size``
    numbers >= 0 only); ValueError naming ``name`` and the value otherwise. The one check of
    gains: the controller's arguments and the scenario files."""
    sign = "non-negative" if nonnegative_diagonal else "positive"
    allowed = (
        f"expected a {sign} number, a list of {size} {sign} numbers (the diagonal, one per task "
        "output)"
    )
    if not nonnegative_diagonal:
        allowed += f", or a {size}x{size} symmetric positive-definite matrix"
    shown = value.tolist() if isinstance(value, np.ndarray) else value

    def fail(why: str) -> ValueError:
        return ValueError(f"{name} = {brief(shown)} {why}; {allowed}")

    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise fail("is not numeric")
    try:
        K = np.array(value, dtype=float)
    except (TypeError, ValueError, OverflowError):  # 10**400 overflows a float
        raise fail("is not numeric") from None
    if K.shape not in ((), (size,), (size, size))[: 2 if nonnegative_diagonal else 3]:
        raise fail(f"has shape {K.shape}")
    if not np.all(np.isfinite(K)):
        raise fail("is not finite")
    if K.ndim < 2:
        if np.any(K < 0) if nonnegative_diagonal else np.any(K <= 0):
            raise fail("is negative" if nonnegative_diagonal else "is not positive")
        return np.diag(np.broadcast_to(K, (size,))).astype(float)
    if not np.allclose(K, K.T, rtol=0.0, atol=1e-12 * np.abs(K).max()):
        raise fail("is not symmetric")
    K = 0.5 * (K + K.T)
    eigenvalues = np.linalg.eigvalsh(K)
    if eigenvalues.min() <= 0:
        raise fail(f"is not positive definite (eigenvalues {eigenvalues.tolist()})")
    return K


def singularity_error(
    controller: LeafSystem, context: Context, q_r: np.ndarray, what: str
) -> SingularityError:
    """The error every controller raises when its law cannot give a meaningful torque: which
    controller, when, ``what`` happened and at which estimated joint positions."""
    return SingularityError(
        f"{type(controller).__name__} at t = {context.get_time():.9g} s: {what}; "
        f"estimated joint positions q_r = [{', '.join(f'{p:.6f}' for p in q_r)}]"
    )


def check_base_actuation(plant, base_actuation, *, null_space: str) -> int:
    """The number k of a law's base actuation columns (0 for None); ValueError unless they are
    nv x k generalized forces and the null space does not assume a zero momentum."""
    if base_actuation is None:
        return 0
    if base_actuation.ndim != 2 or base_actuation.shape[0] != plant.num_velocities():
        raise ValueError(
            f"base_actuation has shape {base_actuation.shape}; expected "
            f"({plant.num_velocities()}, k), generalized forces"
        )
    if null_space == "base_rate":
        raise ValueError(
            "null_space = 'base_rate' assumes a zero momentum; expected 'damp_joints' with "
            "base_actuation (thrusters change the momentum)"
        )
    return base_actuation.shape[1]


def check_task_count(num_outputs: int, num_actuators: int) -> None:
    """ModelError (a ValueError) when the robot has fewer actuated joints than the task has
    outputs."""
    if num_actuators < num_outputs:
        raise ModelError(
            f"the task needs {num_outputs} outputs, the robot has {num_actuators} actuated "
            "joints; input-output decoupling needs at least as many joints as outputs"
        )


def check_law_arguments(
    plant: MultibodyPlant,
    tasks: Sequence[Task],
    *,
    base_actuation: np.ndarray | None,
    mode: str,
    null_space: str,
    control_period: float,
    max_condition_number: float,
    min_singular_value: float,
    null_space_gain: float,
) -> tuple[Task, ...]:
    """ValueError naming the argument unless the decoupling controller's arguments (but the
    gains, which :func:`gain_matrix` checks) are usable; the tasks as a tuple."""
    check_plant(plant)
    if plant.time_step() != 0.0:
        raise ValueError(
            f"plant has time_step = {plant.time_step()}; expected a continuous plant "
            "(time_step = 0) as the controller's model"
        )
    tasks = tuple(tasks)
    if not tasks or not all(isinstance(task, Task) for task in tasks):
        raise ValueError(f"tasks = {tasks!r}; expected one or more Task values")
    extra = check_base_actuation(plant, base_actuation, null_space=null_space)
    check_task_count(num_outputs(tasks), plant.num_actuators() + extra)
    if mode not in MODES:
        raise ValueError(f"mode = {mode!r}; expected one of {MODES}")
    if null_space not in NULL_SPACE_MODES:
        raise ValueError(f"null_space = {null_space!r}; expected one of {NULL_SPACE_MODES}")
    check_number("control_period", control_period, minimum=0.0, inclusive=False, unit=" s")
    check_number("max_condition_number", max_condition_number, minimum=1.0, inclusive=False)
    check_number("min_singular_value", min_singular_value, minimum=0.0, inclusive=True)
    check_number("null_space_gain", null_space_gain, minimum=0.0, inclusive=True, unit=" 1/s")
    return tasks
