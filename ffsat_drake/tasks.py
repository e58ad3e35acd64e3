"""What the controller tracks: one task per end-effector frame, its outputs, their names, and
the orientation error's convention. Shared by the controller, the desired-path sources and the
results, so that all three stack the outputs the same way.

A ``position`` task has 3 outputs, y = p_WE (world). A ``pose`` task has 6: the position, then
the orientation, whose error is the rotation vector e_R = θ k of R_WE · R_WEdᵀ (world frame, θ in
[0, π]) and whose rate is the angular velocity ω_WE (world); near e_R = 0, ė_R = ω_WE − ω_WEd.
An ``orientation`` task has 3, the orientation rows alone (the base's attitude held,
``Scenario.base_task``). Several tasks stack in the order given: y = [y_1; y_2; ...], m outputs
in all.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import Frame, JacobianWrtVariable
from pydrake.systems.framework import Context

from ffsat_drake.plant import END_EFFECTOR_FRAME

TASK_KINDS = ("position", "pose", "orientation")
#: The kinds an end effector may have (``config.EndEffector.task``); the base's is orientation.
END_EFFECTOR_KINDS = ("position", "pose")
#: Size of one task's block of the desired trajectory: (p_d, ṗ_d, p̈_d), for a pose task
#: followed by (R_WEd row by row, ω_d, α_d), for an orientation task that alone, all in world.
DESIRED_SIZES = {"position": 9, "pose": 24, "orientation": 15}
_AXES = {
    "position": ("x", "y", "z"),
    "pose": ("x", "y", "z", "rx", "ry", "rz"),
    "orientation": ("rx", "ry", "rz"),
}
_SIZES = {kind: len(axes) for kind, axes in _AXES.items()}
#: Where a task's orientation block (R_d, ω_d, α_d) starts within its desired block.
_ORIENTATION_START = {"pose": 9, "orientation": 0}


@dataclass(frozen=True)
class Task:
    """Track frame ``frame``'s position (``kind = "position"``), pose (``"pose"``) or
    orientation (``"orientation"``)."""

    frame: str
    kind: str = "position"

    def __post_init__(self):
        if self.kind not in TASK_KINDS:
            raise ValueError(f"task kind = {self.kind!r}; expected one of {TASK_KINDS}")

    @property
    def size(self) -> int:
        """The number of outputs: 3 or 6."""
        return len(_AXES[self.kind])

    @property
    def names(self) -> list[str]:
        """The outputs' names, e.g. ``left_tool/x`` ... ``left_tool/rz``."""
        return [f"{self.frame}/{axis}" for axis in _AXES[self.kind]]


#: The paper's task: the position of the frame ``end_effector``.
PAPER_TASKS = (Task(END_EFFECTOR_FRAME, "position"),)


def num_outputs(tasks: Sequence[Task]) -> int:
    """m, the stacked outputs of ``tasks``."""
    return sum(task.size for task in tasks)


def desired_size(tasks: Sequence[Task]) -> int:
    """The size of the desired-trajectory vector for ``tasks``."""
    return sum(DESIRED_SIZES[task.kind] for task in tasks)


def output_names(tasks: Sequence[Task]) -> list[str]:
    return [name for task in tasks for name in task.names]


def desired_starts(tasks: Sequence[Task]) -> list[int]:
    """Where each task's block starts in the desired-trajectory vector."""
    sizes = [DESIRED_SIZES[task.kind] for task in tasks]
    return [sum(sizes[:i]) for i in range(len(sizes))]


_P_EoE = np.zeros(3)
_P_EoE_column = np.zeros((3, 1))


def _task_writer(
    plant,
    frame: Frame,
    kind: str,
    J_rows: np.ndarray,
    y_rows: np.ndarray | None = None,
    Jdot_v_rows: np.ndarray | None = None,
    R_d_start: int = 0,
) -> Callable[[Context, np.ndarray | None], None]:
    """The one definition of a task's rows: a function (context, desired) that writes, at the
    context, the task's Jacobian rows into ``J_rows`` (ẏ = J v, Drake's generalized velocities,
    world frame: 3 rows ∂ṗ_WE/∂v for a position task, 6 for a pose task (then ∂ω_WE/∂v), 3
    ∂ω_WE/∂v for an orientation task) and, if given, its outputs y into ``y_rows`` (the
    orientation's e_R against R_WEd, row by row at ``desired[R_d_start:]``) and J̇v into
    ``Jdot_v_rows``. The views into the caller's arrays are made here, once (a controller keeps
    one writer per context: no slicing per tick); each tick makes the plant queries and one copy
    of each result."""
    W, kV, p, p3 = plant.world_frame(), JacobianWrtVariable.kV, _P_EoE_column, _P_EoE
    if kind == "position":
        y_column = None if y_rows is None else y_rows[:, np.newaxis]  # (3, 1), as Drake's
        bias = None if Jdot_v_rows is None else Jdot_v_rows[:, np.newaxis]

        def write(context: Context, desired: np.ndarray | None) -> None:
            J_rows[...] = plant.CalcJacobianTranslationalVelocity(context, kV, frame, p, W, W)
            if y_column is not None:
                y_column[...] = plant.CalcPointsPositions(context, frame, p, W)
            if bias is not None:
                bias[...] = plant.CalcBiasTranslationalAcceleration(context, kV, frame, p, W, W)

        return write
    from ffsat_drake.decoupling_law import rotation_error_into  # see rotation_error

    pose = kind == "pose"
    J_rotation = J_rows[3:] if pose else J_rows  # the spatial Jacobian's rows: [ω; v]
    J_translation = J_rows[:3] if pose else None
    rotation = translation = bias_rotation = bias_translation = None
    if y_rows is not None:
        rotation, translation = (y_rows[3:], y_rows[:3]) if pose else (y_rows, None)
    if Jdot_v_rows is not None:
        bias_rotation = Jdot_v_rows[3:] if pose else Jdot_v_rows
        bias_translation = Jdot_v_rows[:3] if pose else None
    R_d = slice(R_d_start, R_d_start + 9)

    def write(context: Context, desired: np.ndarray | None) -> None:
        J_s = plant.CalcJacobianSpatialVelocity(context, kV, frame, p3, W, W)
        J_rotation[...] = J_s[:3]
        if J_translation is not None:
            J_translation[...] = J_s[3:]
        if rotation is not None:
            X_WE = plant.CalcRelativeTransform(context, W, frame).GetAsMatrix34()  # [R | p]
            if translation is not None:
                translation[...] = X_WE[:, 3]
            rotation_error_into(X_WE[:, :3], desired[R_d], rotation)
        if bias_rotation is not None:
            A = plant.CalcBiasSpatialAcceleration(context, kV, frame, p3, W, W).get_coeffs()
            bias_rotation[...] = A[:3]  # [α; a]
            if bias_translation is not None:
                bias_translation[...] = A[3:]

    return write


def jacobian_rows_into(plant, context: Context, frame: Frame, kind: str, out: np.ndarray) -> None:
    """Writes one task's rows of the stacked Jacobian (ẏ = J v, Drake's generalized
    velocities, world frame) into ``out``: 3 rows (∂ṗ_WE/∂v) for a position task, 6 for a pose
    task (then ∂ω_WE/∂v), 3 (∂ω_WE/∂v) for an orientation task (the rows of the controllers'
    :class:`StackedTasks`; the Generalized Jacobian, ``gjm``, uses it)."""
    _task_writer(plant, frame, kind, out)(context, None)


def rotation_error(R_WE: np.ndarray, R_WEd: np.ndarray) -> np.ndarray:
    """The orientation error e_R: the rotation vector θ k of R_WE · R_WEdᵀ (world)."""
    # Imported here and in StackedTasks: the numba kernels cost ~1 s and ~90 MB to import,
    # which the configuration (it names the task kinds) and every command would pay first.
    from ffsat_drake.decoupling_law import rotation_error_into

    out = np.empty(3)
    rotation_error_into(np.asarray(R_WE, dtype=float), np.ravel(R_WEd).astype(float), out)
    return out


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """The rotation vector θ k of R (θ in [0, π])."""
    return rotation_error(R, np.eye(3))


class StackedTasks:
    """The stacked outputs of ``tasks`` on ``plant``: y, J and J̇v at a plant context, and the
    stacked [y_d; ẏ_d; ÿ_d] (3m) gathered from a desired-trajectory vector. A pose task's
    orientation rows hold e_R as y with y_d = 0, ẏ_d = ω_d, ÿ_d = α_d (the module docstring).
    The one place the stacking is done: every controller and the offline path resolution
    (``baselines``) use it. A controller keeps one :meth:`writer` per context (its views made
    once) and gathers the desired rows in its compiled kernel (:attr:`desired_index`)."""

    def __init__(self, plant, tasks: Sequence[Task]):
        self._plant = plant
        m = num_outputs(tasks)
        # Where each task's rows and desired block are: (row, block start, frame, kind), and
        # the gather of [y_d; ẏ_d; ÿ_d] (3m) from the desired vector (-1: zero, an
        # orientation's y_d).
        self._layout, gather, row = [], np.full((3, m), -1, dtype=np.int64), 0
        for task, start in zip(tasks, desired_starts(tasks), strict=True):
            self._layout.append((row, start, plant.GetFrameByName(task.frame), task.kind))
            rotation = row + 3 if task.kind == "pose" else row  # the orientation rows
            for part in range(3):  # y_d, ẏ_d, ÿ_d
                if task.kind != "orientation":
                    gather[part, row : row + 3] = start + 3 * part + np.arange(3)
                if task.kind != "position" and part > 0:  # (0, ω_d, α_d), after R_d
                    r_d = start + _ORIENTATION_START[task.kind]
                    gather[part, rotation : rotation + 3] = r_d + 6 + 3 * part + np.arange(3)
            row += task.size
        self._desired_index = gather.ravel()
        self._desired_index.flags.writeable = False
        from ffsat_drake.decoupling_law import stack_desired_into  # see rotation_error

        self._stack_desired_into = stack_desired_into

    @property
    def num_outputs(self) -> int:
        """m, the stacked outputs."""
        return self._desired_index.size // 3

    @property
    def desired_index(self) -> np.ndarray:
        """[y_d; ẏ_d; ÿ_d] (3m) as indices into the desired-trajectory vector, -1 where the
        value is 0 (``decoupling_law.stack_desired_into`` gathers it)."""
        return self._desired_index

    def writer(
        self, y: np.ndarray, J: np.ndarray, Jdot_v: np.ndarray | None = None
    ) -> Callable[[Context, np.ndarray], None]:
        """A function (context, desired) that writes y (m), J (m x nv) and, if given, J̇v (m) at
        the context, for the desired-trajectory vector ``desired``, into these arrays (views
        made once, here)."""
        writers = [
            _task_writer(
                self._plant,
                frame,
                kind,
                J[row : row + _SIZES[kind]],
                y[row : row + _SIZES[kind]],
                None if Jdot_v is None else Jdot_v[row : row + _SIZES[kind]],
                start + _ORIENTATION_START.get(kind, 0),
            )
            for row, start, frame, kind in self._layout
        ]
        if len(writers) == 1:
            return writers[0]

        def write(context: Context, desired: np.ndarray) -> None:
            for task_writer in writers:
                task_writer(context, desired)

        return write

    def fill(
        self,
        context: Context,
        desired: np.ndarray,
        y: np.ndarray,
        J: np.ndarray,
        stacked_desired: np.ndarray,
        Jdot_v: np.ndarray | None = None,
    ) -> None:
        """Writes y (m), J (m x nv), [y_d; ẏ_d; ÿ_d] (3m) and, if given, J̇v (m) at ``context``
        for the desired-trajectory vector ``desired`` (:meth:`writer` and
        :attr:`desired_index`, made for this one call)."""
        self.writer(y, J, Jdot_v)(context, desired)
        self._stack_desired_into(desired, self._desired_index, stacked_desired)
