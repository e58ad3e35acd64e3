"""The field's standard controllers of a free-floating robot, the baselines input-output
decoupling is compared against. All three work through the Generalized Jacobian J* (``gjm``:
zero momentum assumed) and run sampled, a zero-order hold refreshed every ``period`` like the
paper's sampled law:

- :class:`GjmRmrcController`, resolved-motion-rate control (Umetani and Yoshida 1989):
  q̇_d = J*⁺(ẏ_d - K e) by damped least squares, and a joint-rate servo u = K_v (q̇_d - q̇_r);
- :class:`GjmTransposeController`, the transposed generalized Jacobian PD: u = -J*ᵀ(K_p e +
  K_d ė) - K_v q̇_r, no model inversion;
- :class:`JointPdController`, joint-space PD u = K_p (q_d - q_r) + K_d (q̇_d - q̇_r) on the joint
  path q_d(t) resolved offline from the desired end-effector path through J*
  (:func:`resolve_joint_path`).

e = y - y_d and ė = ẏ - ẏ_d are stacked over the tasks as the decoupling controller stacks them
(``tasks.StackedTasks``). Each stops with ``SingularityError`` when σ_min(J*) falls below its
``min_singular_value`` (its own singularity condition: every law here needs J*), and its
``condition_number`` and ``min_singular_value`` outputs are cond(J*) and σ_min(J*).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence

import numba
import numpy as np
import numpy.typing as npt
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem, ValueProducer
from pydrake.trajectories import PiecewisePolynomial

from ffsat_drake.control import SingularityError, check_task_count, singularity_error
from ffsat_drake.decoupling_law import generalized_jacobian, stack_desired_into
from ffsat_drake.plant import (
    base_body_of,
    base_velocity_indices,
    check_plant,
    joint_position_indices,
    new_model_context,
)
from ffsat_drake.tasks import PAPER_TASKS, StackedTasks, Task, desired_size, num_outputs
from ffsat_drake.util import check_number

#: The damped least squares of RMRC and of the path resolution: below σ_min(J*) = ε the damping
#: λ² = λ_max² (1 - (σ_min/ε)²) grows smoothly from 0 (Nakamura and Hanafusa 1986).
DLS_EPSILON = 0.05
DLS_LAMBDA_MAX = 0.05


@numba.njit(cache=True)
def damped_pseudo_inverse(J: np.ndarray, s_min: float) -> np.ndarray:
    """J⁺ (n x m) by damped least squares, Jᵀ(JJᵀ + λ²I)⁻¹, λ as :data:`DLS_EPSILON` says; the
    plain pseudo-inverse where σ_min(J) >= ε."""
    ratio = s_min / DLS_EPSILON
    damping = 0.0 if ratio >= 1.0 else DLS_LAMBDA_MAX**2 * (1.0 - ratio * ratio)
    m = J.shape[0]
    return J.T @ np.linalg.solve(J @ J.T + damping * np.eye(m), np.eye(m))


@numba.njit(cache=True)
def _gjm_terms_into(x, y, J, desired, desired_index, M, B, base_v, result):
    """The part of a tick every law shares, compiled: writes [e; ė] (2m), cond(J*) and
    σ_min(J*) into their places in result = [u, e, ė, cond, σ_min] (e = y - y_d,
    ė = J v - ẏ_d with d = [y_d; ẏ_d; ÿ_d] gathered from the desired-trajectory vector,
    ``tasks.StackedTasks.desired_index``) and returns J*, σ_min(J*), d and v (x = [q; v]). cond
    is inf where σ_min = 0."""
    m, nu = y.shape[0], B.shape[1]
    v = x[x.shape[0] - M.shape[0] :]
    d = np.empty(3 * m)
    stack_desired_into(desired, desired_index, d)
    e = result[nu : nu + 2 * m]
    e[:m] = y - d[:m]
    e[m:] = J @ v - d[m : 2 * m]
    J_star, _ = generalized_jacobian(M, J, B, base_v)
    s = np.linalg.svd(J_star)[1]
    s_min = s[s.shape[0] - 1]
    result[nu + 2 * m] = s[0] / s_min if s_min != 0.0 else np.inf
    result[nu + 2 * m + 1] = s_min
    return J_star, s_min, d, v


@numba.njit(cache=True)
def _finite(u) -> bool:
    for value in u:
        if not math.isfinite(value):
            return False
    return True


@numba.njit(cache=True)
def _rmrc_tick(x, y, J, desired, index, M, B, base_v, k, kv, min_singular_value, result) -> int:
    """One RMRC tick into result = [u, e, ė, cond(J*), σ_min(J*)]:
    u = K_v (J*⁺(ẏ_d - K e) - q̇_r), q̇_r = Bᵀv. Returns 0, 1 if σ_min(J*) is below
    ``min_singular_value`` (u not computed), 2 if u is not finite."""
    J_star, s_min, d, v = _gjm_terms_into(x, y, J, desired, index, M, B, base_v, result)
    if not s_min >= min_singular_value:
        return 1
    m, nu = y.shape[0], B.shape[1]
    e = result[nu : nu + m]
    u = kv * (damped_pseudo_inverse(J_star, s_min) @ (d[m : 2 * m] - k * e) - B.T @ v)
    result[:nu] = u
    return 0 if _finite(u) else 2


@numba.njit(cache=True)
def _transpose_tick(
    x, y, J, desired, index, M, B, base_v, kp, kd, kv, min_singular_value, result
) -> int:
    """One transposed-J* PD tick into result (as :func:`_rmrc_tick`):
    u = -J*ᵀ(K_p e + K_d ė) - K_v q̇_r."""
    J_star, s_min, _, v = _gjm_terms_into(x, y, J, desired, index, M, B, base_v, result)
    if not s_min >= min_singular_value:
        return 1
    m, nu = y.shape[0], B.shape[1]
    e = result[nu : nu + 2 * m]
    u = -(J_star.T @ (kp * e[:m] + kd * e[m:])) - kv * (B.T @ v)
    result[:nu] = u
    return 0 if _finite(u) else 2


@numba.njit(cache=True)
def _joint_pd_tick(
    x, y, J, desired, index, M, B, base_v, kp, kd, q_r_index, path, min_singular_value, result
) -> int:
    """One joint PD tick into result (as :func:`_rmrc_tick`):
    u = K_p (q_d - q_r) + K_d (q̇_d - q̇_r), q_r = x[q_r_index] and path = [q_d; q̇_d] (2n x 1);
    the guard on J* at the estimated state."""
    _, s_min, _, v = _gjm_terms_into(x, y, J, desired, index, M, B, base_v, result)
    if not s_min >= min_singular_value:
        return 1
    nu = B.shape[1]
    q_d, qd_d, q_r = path[:nu, 0], path[nu:, 0], x[q_r_index]
    u = kp * (q_d - q_r) + kd * (qd_d - B.T @ v)
    result[:nu] = u
    return 0 if _finite(u) else 2


def _gain(value, name: str, size: int) -> np.ndarray:
    """A positive scalar or ``size`` positive numbers, as a vector (a diagonal gain)."""
    K = np.broadcast_to(np.asarray(value, dtype=float), (size,)).copy()
    if not (np.isfinite(K).all() and (K > 0).all()):
        raise ValueError(f"{name} = {value!r}; expected a positive number or {size} of them")
    return K


class _Scratch:
    """A controller's per-context cache value: its own plant context, y and J with the stacked
    tasks' writer into them (its views made once), the tick's result [u, e, ė, cond, σ_min]
    with a view of each of the four held parts, and the hold's next discrete values
    (``held``, written through views made once and set in one SetFrom)."""

    def __init__(self, plant_context: Context, stacked: StackedTasks, held: DiscreteValues):
        self.plant_context, self.stacked, self.held = plant_context, stacked, held
        m, nv = stacked.num_outputs, plant_context.get_continuous_state().num_v()
        self.y, self.J = np.zeros(m), np.zeros((m, nv))
        self.write_tasks = stacked.writer(self.y, self.J)  # (plant context, desired): y, J
        nu = held.get_value(0).size
        self.result = np.zeros(nu + 2 * m + 2)
        self.parts = np.split(self.result, np.cumsum((nu, 2 * m, 1))[:3])
        # The hold's next discrete values, a view of each group beside its part of the result.
        self.held_parts = [(held.get_mutable_value(i), self.parts[i]) for i in range(4)]

    def __deepcopy__(self, memo):
        return _Scratch(self.plant_context.Clone(), self.stacked, self.held.Clone())


class _GjmController(LeafSystem):
    """What the three laws share: the ports of a controller (``docs/architecture.md``), the
    sampled hold, e and ė, J* and its guard, and the compute time per tick.

    .. pydrake_system::

        name: (a baseline law)
        input_ports:
        - estimated_state
        - desired_trajectory
        output_ports:
        - actuation
        - tracking_error
        - condition_number
        - min_singular_value
    """

    def __init__(
        self,
        *,
        plant: MultibodyPlant,
        tasks: Sequence[Task],
        period: float,
        min_singular_value: float,
        plant_context: Context | None = None,
    ):
        super().__init__()
        check_plant(plant)
        tasks = tuple(tasks)
        self._m, nu = num_outputs(tasks), plant.num_actuators()
        check_task_count(self._m, nu)
        check_number("period", period, minimum=0.0, inclusive=False, unit=" s")
        check_number("min_singular_value", min_singular_value, minimum=0.0, inclusive=True)
        self._plant, self._tasks = plant, tasks
        stacked = StackedTasks(plant, tasks)
        self._desired_index = stacked.desired_index
        self._B = plant.MakeActuationMatrix()
        self._base_v = base_velocity_indices(plant)
        self._q_r = joint_position_indices(plant)
        self._period = float(period)
        self._min_singular_value = float(min_singular_value)
        self._ticks, self._seconds = 0, 0.0
        m = self._m

        def model() -> Context:  # the controller's model: the plant's, or plant_context's
            return new_model_context(plant, plant_context)

        self._scratch = self.DeclareCacheEntry(
            "the controller's plant context and work arrays",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(
                    _Scratch(model(), stacked, self.AllocateDiscreteVariables())
                ),
                calc=lambda context, value: None,
            ),
            prerequisites_of_calc={self.nothing_ticket()},
        )
        self._estimated_state_input = self.DeclareVectorInputPort(
            "estimated_state", plant.num_multibody_states()
        )
        self._desired_trajectory_input = self.DeclareVectorInputPort(
            "desired_trajectory", desired_size(tasks)
        )
        sizes = (nu, 2 * m, 1, 1)
        self._held = [self.DeclareDiscreteState(size) for size in sizes]
        self.DeclareInitializationDiscreteUpdateEvent(self._update)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update
        )
        names = ("actuation", "tracking_error", "condition_number", "min_singular_value")
        for name, index in zip(names, self._held, strict=True):
            self.DeclareStateOutputPort(name, index)

    @property
    def tasks(self) -> tuple[Task, ...]:
        return self._tasks

    @property
    def control_period(self) -> float:
        return self._period

    def compute_time(self) -> tuple[int, float]:
        """(ticks, seconds): the control updates so far and the wall time they took."""
        return self._ticks, self._seconds

    def _tick(self, context: Context, x, desired, y, J, M, result) -> int:
        """The law's compiled tick (``_rmrc_tick``, ...) into ``result``; its status. (Each
        law keeps its kernel's fixed arguments, B, the base's indices, its gains, in
        ``self._law``; the kernel is looked up by name at each tick.)"""
        raise NotImplementedError

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        """One tick: the pydrake calls (both inputs, the state into the controller's plant
        context, the tasks' y and J, M), then one compiled kernel for everything else
        (e, ė, J*, its SVD and guard, u, the finiteness check) into the scratch result,
        whose four parts are held."""
        start = time.perf_counter()
        x = self._estimated_state_input.Eval(context)
        if not math.isfinite(sum(x.tolist())):
            self._raise(context, x, f"non-finite estimated state {x.tolist()}")
        desired = self._desired_trajectory_input.Eval(context)
        scratch = self._scratch.Eval(context)
        plant, plant_context = self._plant, scratch.plant_context
        plant.SetPositionsAndVelocities(plant_context, x)
        scratch.write_tasks(plant_context, desired)
        M = plant.CalcMassMatrix(plant_context)
        status = self._tick(context, x, desired, scratch.y, scratch.J, M, scratch.result)
        if status:
            u, _, _, s_min = scratch.parts
            if status == 1:
                what = (
                    f"singularity: sigma_min(J*) = {s_min[0]:.6g} is below min_singular_value"
                    f" = {self._min_singular_value:.6g}"
                )
            else:
                what = f"non-finite torque {u.tolist()}"
            self._raise(context, x, what)
        for view, part in scratch.held_parts:
            view[...] = part
        discrete_state.SetFrom(scratch.held)  # the four groups, in one call
        self._ticks += 1
        self._seconds += time.perf_counter() - start

    def _raise(self, context: Context, x: np.ndarray, what: str) -> None:
        raise singularity_error(self, context, x[self._q_r], what)


class GjmRmrcController(_GjmController):
    """Resolved-motion-rate control through J*: q̇_d = J*⁺(ẏ_d - K e) (damped least squares,
    :func:`damped_pseudo_inverse`), u = K_v (q̇_d - q̇_r)."""

    def __init__(
        self,
        *,
        plant: MultibodyPlant,
        tasks: Sequence[Task] = PAPER_TASKS,
        k: npt.ArrayLike,
        kv: npt.ArrayLike,
        period: float,
        min_singular_value: float,
        plant_context: Context | None = None,
    ):
        """Args: k [1/s], the task-error rate (per task output); kv [N m s/rad], the joint-rate
        servo gain (per joint); period [s]; min_singular_value, the smallest σ_min(J*);
        plant_context, the controller's model (a context of ``plant`` whose mass properties
        may differ from the simulated robot's; None: ``plant``'s own)."""
        super().__init__(
            plant=plant,
            tasks=tasks,
            period=period,
            min_singular_value=min_singular_value,
            plant_context=plant_context,
        )
        gains = (_gain(k, "k", self._m), _gain(kv, "kv", plant.num_actuators()))
        self._law = (self._B, self._base_v, *gains, self._min_singular_value)

    def _tick(self, context, x, desired, y, J, M, result) -> int:
        return _rmrc_tick(x, y, J, desired, self._desired_index, M, *self._law, result)


class GjmTransposeController(_GjmController):
    """The transposed generalized Jacobian PD: u = -J*ᵀ(K_p e + K_d ė) - K_v q̇_r."""

    def __init__(
        self,
        *,
        plant: MultibodyPlant,
        tasks: Sequence[Task] = PAPER_TASKS,
        kp: npt.ArrayLike,
        kd: npt.ArrayLike,
        kv: npt.ArrayLike,
        period: float,
        min_singular_value: float,
        plant_context: Context | None = None,
    ):
        """Args: kp [N/m], kd [N s/m], per task output (a pose task's orientation rows: N m/rad,
        N m s/rad); kv [N m s/rad] per joint; period [s]; min_singular_value; plant_context (as
        :class:`GjmRmrcController`'s)."""
        super().__init__(
            plant=plant,
            tasks=tasks,
            period=period,
            min_singular_value=min_singular_value,
            plant_context=plant_context,
        )
        gains = (_gain(kp, "kp", self._m), _gain(kd, "kd", self._m))
        gains += (_gain(kv, "kv", plant.num_actuators()),)
        self._law = (self._B, self._base_v, *gains, self._min_singular_value)

    def _tick(self, context, x, desired, y, J, M, result) -> int:
        return _transpose_tick(x, y, J, desired, self._desired_index, M, *self._law, result)


def resolve_joint_path(
    plant: MultibodyPlant,
    tasks: Sequence[Task],
    desired: Callable[[np.ndarray], np.ndarray],
    *,
    duration: float,
    step: float,
    gain: float,
    min_singular_value: float,
    plant_context: Context | None = None,
) -> PiecewisePolynomial:
    """The joint path q_r(t) whose zero-momentum free flight puts the end effectors on the desired
    path, resolved offline through J*: from the plant's default state (its initial joint
    positions, the base at rest), q̇_r = J*⁺(ẏ_d - gain·e) (damped least squares) with the base at
    v_b = J_b q̇_r, integrated by the midpoint rule at ``step`` [s] (the base attitude too). The
    error e decays at ``gain`` [1/s] from its initial value. ``desired(t)`` gives the desired
    vectors at the times t (``trajectory.DesiredTrajectorySource.evaluate``). Returns the cubic
    Hermite interpolant of (q_r, q̇_r) over [0, duration]; SingularityError where
    σ_min(J*) < ``min_singular_value``. ``plant_context``: the model's mass properties (None:
    ``plant``'s own); its state is overwritten."""
    stacked = StackedTasks(plant, tasks)
    m, nv = num_outputs(tasks), plant.num_velocities()
    B, base_v = plant.MakeActuationMatrix(), base_velocity_indices(plant)
    q_r_index = joint_position_indices(plant)
    quaternion = base_body_of(plant).floating_positions_start() + np.arange(4)
    context = new_model_context(plant, plant_context)
    plant.SetDefaultState(context, context.get_mutable_state())  # the initial positions
    y, J, d = np.zeros(m), np.zeros((m, nv)), np.zeros(3 * m)
    count = max(1, math.ceil(duration / step))
    times = np.linspace(0.0, count * step, count + 1)
    desired_at = desired(np.concatenate([times, times[:-1] + 0.5 * step]))

    def rates(q: np.ndarray, desired_row: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
        plant.SetPositions(context, q)
        stacked.fill(context, desired_row, y, J, d)
        J_star, J_b = generalized_jacobian(plant.CalcMassMatrix(context), J, B, base_v)
        s_min = np.linalg.svd(J_star, compute_uv=False)[-1]
        if not s_min >= min_singular_value:
            raise SingularityError(
                f"JointPdController path resolution at t = {t:.6g} s: sigma_min(J*) = "
                f"{s_min:.6g} is below min_singular_value = {min_singular_value:.6g}"
            )
        qd_r = damped_pseudo_inverse(J_star, s_min) @ (d[m : 2 * m] - gain * (y - d[:m]))
        v = B @ qd_r
        v[base_v] = J_b @ qd_r
        return plant.MapVelocityToQDot(context, v), qd_r

    q = plant.GetPositions(context).copy()
    q_r, qd_r = np.empty((count + 1, len(q_r_index))), np.empty((count + 1, len(q_r_index)))
    for k, t in enumerate(times):
        q_dot, qd_r[k] = rates(q, desired_at[k], t)
        q_r[k] = q[q_r_index]
        if k == count:
            break
        middle = q + 0.5 * step * q_dot
        middle[quaternion] /= np.linalg.norm(middle[quaternion])
        q_dot_middle, _ = rates(middle, desired_at[count + 1 + k], t + 0.5 * step)
        q = q + step * q_dot_middle
        q[quaternion] /= np.linalg.norm(q[quaternion])
    return PiecewisePolynomial.CubicHermite(times, q_r.T, qd_r.T)


def _with_rate(path: PiecewisePolynomial) -> PiecewisePolynomial:
    """[q; q̇] (2n rows) of the path q(t): per segment, q's polynomials above those of its
    derivative (the same Polynomial objects ``path.derivative(1)`` has, so each row evaluates
    exactly as that row of the path or of its derivative does)."""
    rate = path.derivative(1)
    segments = [
        np.vstack([path.getPolynomialMatrix(k), rate.getPolynomialMatrix(k)])
        for k in range(path.get_number_of_segments())
    ]
    return PiecewisePolynomial(segments, path.get_segment_times())


class JointPdController(_GjmController):
    """Joint-space PD on a joint path resolved offline (:func:`resolve_joint_path`):
    u = K_p (q_d(t) - q_r) + K_d (q̇_d(t) - q̇_r). Its tracking error is still the end effectors'
    (from the estimated state), and its singularity guard is on J* at the estimated state."""

    def __init__(
        self,
        *,
        plant: MultibodyPlant,
        tasks: Sequence[Task] = PAPER_TASKS,
        joint_path: PiecewisePolynomial,
        kp: npt.ArrayLike,
        kd: npt.ArrayLike,
        period: float,
        min_singular_value: float,
        plant_context: Context | None = None,
    ):
        """Args: joint_path, q_d(t) (n rows; held at its end after its last time); kp [N m/rad],
        kd [N m s/rad] per joint; period [s]; min_singular_value; plant_context (as
        :class:`GjmRmrcController`'s)."""
        super().__init__(
            plant=plant,
            tasks=tasks,
            period=period,
            min_singular_value=min_singular_value,
            plant_context=plant_context,
        )
        n = plant.num_actuators()
        if joint_path.rows() != n:
            raise ValueError(f"joint_path has {joint_path.rows()} rows; expected {n} joints")
        self._path = joint_path
        self._path_and_rate = _with_rate(joint_path)  # [q_d; q̇_d]: one evaluation a tick
        self._path_end = joint_path.end_time()
        self._law = (self._B, self._base_v, _gain(kp, "kp", n), _gain(kd, "kd", n), self._q_r)

    def _tick(self, context, x, desired, y, J, M, result) -> int:
        path = self._path_and_rate.value(min(context.get_time(), self._path_end))
        args = (*self._law, path, self._min_singular_value)
        return _joint_pd_tick(x, y, J, desired, self._desired_index, M, *args, result)


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "GjmRmrcController",
    "GjmTransposeController",
    "JointPdController",
    "resolve_joint_path",
    "damped_pseudo_inverse",
]
