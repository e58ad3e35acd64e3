"""The paper's input-output decoupling (feedback-linearising) controller, eqs. (28)-(39).

The end-effector position y = p_WE obeys ÿ = F + Ḡ u (eqs. 34-36); the law u = Ḡ⁻¹(v - F)
(eq. 37) turns it into ÿ = v (eq. 38), and v = ÿ_d - Kd ė - Kp e (eq. 39) makes the error obey
ë + Kd ė + Kp e = 0. All terms come from the controller's own copy of the plant, in Drake's
generalized velocities v (base angular and translational velocity in world, then joint rates).
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt
from pydrake.common.value import AbstractValue
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem, ValueProducer

from ffsat_drake.plant import check_plant, end_effector_frame, joint_position_indices
from ffsat_drake.util import check_number

PAPER_KP = 10.0
PAPER_KD = 50.0
MODES = ("continuous", "sampled")
DESIRED_TRAJECTORY_SIZE = 9  # y_d, ẏ_d, ÿ_d, world frame.
TRACKING_ERROR_SIZE = 6  # e, ė.
_NY = 3  # The output y = p_WE.
_KV = JacobianWrtVariable.kV


class SingularityError(RuntimeError):
    """Ḡ is singular or ill-conditioned at the controller's estimated state (a dynamic
    singularity), or the law produced a non-finite value: the torque would be meaningless."""


def gain_matrix(value: npt.ArrayLike, *, name: str = "gain") -> np.ndarray:
    """A gain as its 3x3 symmetric positive-definite matrix, from a positive number, 3 positive
    numbers (the diagonal) or a 3x3 SPD matrix; ValueError naming ``name`` and the value
    otherwise. The one check of gains: the controller's arguments and the scenario files."""
    allowed = (
        "expected a positive number, a list of 3 positive numbers (the diagonal), or a 3x3 "
        "symmetric positive-definite matrix"
    )
    shown = value.tolist() if isinstance(value, np.ndarray) else value

    def fail(why: str) -> ValueError:
        return ValueError(f"{name} = {shown!r} {why}; {allowed}")

    if isinstance(value, (str, bytes, bool, np.bool_)):
        raise fail("is not numeric")
    try:
        K = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise fail("is not numeric") from None
    if K.shape not in ((), (_NY,), (_NY, _NY)):
        raise fail(f"has shape {K.shape}")
    if not np.all(np.isfinite(K)):
        raise fail("is not finite")
    if K.ndim < 2:
        if np.any(K <= 0):
            raise fail("is not positive")
        return np.diag(np.broadcast_to(K, (_NY,))).astype(float)
    if not np.allclose(K, K.T, rtol=0.0, atol=1e-12 * np.abs(K).max()):
        raise fail("is not symmetric")
    K = 0.5 * (K + K.T)
    eigenvalues = np.linalg.eigvalsh(K)
    if eigenvalues.min() <= 0:
        raise fail(f"is not positive definite (eigenvalues {eigenvalues.tolist()})")
    return K


class InputOutputDecouplingController(LeafSystem):
    """Input-output decoupling of the end-effector position (eqs. 28-39 of the paper).

    .. pydrake_system::

        name: InputOutputDecouplingController
        input_ports:
        - estimated_state
        - desired_trajectory
        output_ports:
        - actuation
        - tracking_error
        - condition_number

    ``estimated_state`` is the plant state x = [q; v] the controller believes (size
    ``plant.num_multibody_states()``); ``desired_trajectory`` is [y_d; ẏ_d; ÿ_d] (9, world frame).
    ``actuation`` is u (``plant.num_actuators()``); ``tracking_error`` is [e; ė] with
    e = y - y_d as seen from ``estimated_state`` (6); ``condition_number`` is cond₂(Ḡ) (1).

    With y = p_WE, ẏ = J v, ÿ = J v̇ + J̇v and v̇ = M⁻¹(B u - C v) (zero gravity),
    ÿ = F + Ḡ u with F = J̇v - J M⁻¹ C v and Ḡ = J M⁻¹ B (eq. 36); the law is
    u = Ḡ⁻¹(ÿ_d - Kd ė - Kp e - F) (eqs. 37, 39).

    Modes: ``"continuous"`` (the paper's ideal: outputs follow the current inputs, computed once
    per change of either input, not when only time changes) or ``"sampled"`` (zero-order hold:
    u, [e; ė] and cond are three discrete state groups, refreshed from the inputs at
    initialization and every ``control_period`` seconds, offset 0, and output as they are).

    cond₂(Ḡ) = σ_max/σ_min is computed in closed form (:func:`_decoupling_law`), to the accuracy of
    an SVD except where two singular values of Ḡ nearly coincide (then ≲ 1e-8 relative).

    Raises SingularityError (from the output evaluation or the discrete update, hence from
    Simulator.AdvanceTo) when cond(Ḡ) exceeds ``max_condition_number`` or anything is not
    finite, rather than output a meaningless torque. Sampled mode checks only at the ticks:
    close to a singularity the held torque can carry the arm across the ill-conditioned band
    within one period, so use a lower ``max_condition_number`` there if the path may come near
    one. A sampled controller's outputs read zeros until its initialization event has run
    (Simulator.Initialize does that).
    """

    def __init__(
        self,
        *,
        plant: MultibodyPlant,
        kp: npt.ArrayLike = PAPER_KP,
        kd: npt.ArrayLike = PAPER_KD,
        mode: str = "continuous",
        control_period: float = 1e-3,
        max_condition_number: float = 1e4,
    ):
        """Args:
        plant: a finalised continuous MultibodyPlant, the controller's own model (keep it
            alive; do not share the one being simulated if you change either).
        kp, kd: position and velocity gains (eq. 39): a positive scalar, 3 positive diagonal
            entries, or a 3x3 symmetric positive-definite matrix.
        mode: "continuous" or "sampled".
        control_period: the zero-order-hold period [s] in sampled mode (> 0).
        max_condition_number: the largest cond(Ḡ) accepted (> 1).
        """
        super().__init__()
        check_plant(plant)
        if plant.time_step() != 0.0:
            raise ValueError(
                f"plant has time_step = {plant.time_step()}; expected a continuous plant "
                "(time_step = 0) as the controller's model"
            )
        if plant.num_actuators() != _NY:
            raise ValueError(
                f"plant has {plant.num_actuators()} actuators; input-output decoupling of the "
                f"{_NY}-dimensional end-effector position needs exactly {_NY}"
            )
        if mode not in MODES:
            raise ValueError(f"mode = {mode!r}; expected one of {MODES}")
        check_number("control_period", control_period, minimum=0.0, inclusive=False, unit=" s")
        check_number("max_condition_number", max_condition_number, minimum=1.0, inclusive=False)
        self._plant = plant
        self._Kp = gain_matrix(kp, name="kp")
        self._Kd = gain_matrix(kd, name="kd")
        self._K = np.hstack([self._Kp, self._Kd])  # v_cmd = ÿ_d - K [e; ė].
        self._mode = mode
        self._control_period = float(control_period)
        self._max_condition_number = float(max_condition_number)

        self._B = plant.MakeActuationMatrix()
        self._frame_E = end_effector_frame(plant)
        self._frame_W = plant.world_frame()
        self._p_EoE = np.zeros((3, 1))
        self._q_r_indices = joint_position_indices(plant)
        nx = plant.num_multibody_states()
        nu = plant.num_actuators()

        self._estimated_state_input = self.DeclareVectorInputPort("estimated_state", nx)
        self._desired_trajectory_input = self.DeclareVectorInputPort(
            "desired_trajectory", DESIRED_TRAJECTORY_SIZE
        )

        # The controller's own plant context and its [u, e, ė, cond] result, one pair per root
        # context (as Drake's C++ InverseDynamics keeps its plant context). Continuous mode
        # computes it here, once per change of either input (not when only time changes);
        # sampled mode computes into it from the update event, so it is scratch there.
        self._workspace_cache = self.DeclareCacheEntry(
            "the plant context at the estimated state and u, e, edot, cond(Gbar)",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(
                    _Workspace(plant.CreateDefaultContext(), nu + TRACKING_ERROR_SIZE + 1)
                ),
                calc=self._calc_result if mode == "continuous" else lambda context, value: None,
            ),
            prerequisites_of_calc=(
                {self._estimated_state_input.ticket(), self._desired_trajectory_input.ticket()}
                if mode == "continuous"
                else {self.nothing_ticket()}
            ),
        )

        if mode == "continuous":
            source = {self._workspace_cache.ticket()}
            self._actuation_output = self.DeclareVectorOutputPort(
                "actuation", nu, self._calc_actuation, prerequisites_of_calc=source
            )
            self._tracking_error_output = self.DeclareVectorOutputPort(
                "tracking_error",
                TRACKING_ERROR_SIZE,
                self._calc_error,
                prerequisites_of_calc=source,
            )
            self._condition_number_output = self.DeclareVectorOutputPort(
                "condition_number", 1, self._calc_cond, prerequisites_of_calc=source
            )
        else:
            # The hold: u, [e; ė] and cond are three discrete state groups, sampled by one
            # update at initialization and every period; the outputs are the groups themselves
            # (state output ports: no Python runs when the plant reads the torque).
            self._held = [self.DeclareDiscreteState(size) for size in (nu, TRACKING_ERROR_SIZE, 1)]
            self.DeclareInitializationDiscreteUpdateEvent(self._calc_held_update)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._control_period, offset_sec=0.0, update=self._calc_held_update
            )
            self._actuation_output, self._tracking_error_output, self._condition_number_output = (
                self.DeclareStateOutputPort(name, index)
                for name, index in zip(
                    ("actuation", "tracking_error", "condition_number"), self._held, strict=True
                )
            )

    # Accessors.
    def get_estimated_state_input_port(self):
        return self._estimated_state_input

    def get_desired_trajectory_input_port(self):
        return self._desired_trajectory_input

    def get_actuation_output_port(self):
        return self._actuation_output

    def get_tracking_error_output_port(self):
        return self._tracking_error_output

    def get_condition_number_output_port(self):
        return self._condition_number_output

    @property
    def kp(self) -> np.ndarray:
        """Kp as a 3x3 matrix (a copy)."""
        return self._Kp.copy()

    @property
    def kd(self) -> np.ndarray:
        """Kd as a 3x3 matrix (a copy)."""
        return self._Kd.copy()

    @property
    def mode(self) -> str:
        return self._mode

    @property
    def control_period(self) -> float:
        return self._control_period

    @property
    def max_condition_number(self) -> float:
        return self._max_condition_number

    # Calculations.
    def _calc_result(self, context: Context, value: AbstractValue) -> None:
        """The continuous mode's cache entry calculation."""
        self._compute(context, value.get_mutable_value())

    def _compute(self, context: Context, workspace: _Workspace) -> None:
        """Computes [u, e, ė, cond(Ḡ)] (eqs. 28-39) from the two inputs into ``workspace``."""
        x = self._estimated_state_input.Eval(context)
        # Drake aborts on a non-finite state; a sum is non-finite iff an entry is (sum of a list:
        # cheaper than numpy's reductions at this size).
        if not math.isfinite(sum(x.tolist())):
            self._raise(context, x, f"non-finite estimated state {x.tolist()}")
        desired = self._desired_trajectory_input.Eval(context)
        plant, plant_context = self._plant, workspace.plant_context
        frame_E, frame_W, p_EoE, kV = self._frame_E, self._frame_W, self._p_EoE, _KV
        plant.SetPositionsAndVelocities(plant_context, x)
        checked = _decoupling_law(
            x,
            desired,
            plant.CalcPointsPositions(plant_context, frame_E, p_EoE, frame_W),
            plant.CalcJacobianTranslationalVelocity(
                plant_context, kV, frame_E, p_EoE, frame_W, frame_W
            ),
            plant.CalcBiasTranslationalAcceleration(
                plant_context, kV, frame_E, p_EoE, frame_W, frame_W
            ),
            plant.CalcMassMatrix(plant_context),
            plant.CalcBiasTerm(plant_context),
            self._K,
            self._B,
            workspace.result,
            workspace.G,
        )
        if not checked <= self._max_condition_number:  # too large, or something is NaN
            cond = workspace.cond[0]
            if cond > self._max_condition_number:
                what = (
                    f"dynamic singularity: cond(Gbar) = {cond:.6g} exceeds "
                    f"max_condition_number = {self._max_condition_number:.6g}"
                )
            elif not np.isfinite(workspace.G).all():
                what = f"non-finite Gbar = {workspace.G.tolist()}"
            else:
                what = (
                    f"non-finite result [u, e, edot, cond(Gbar)] = {workspace.result.tolist()} "
                    f"(desired trajectory {desired.tolist()})"
                )
            self._raise(context, x, what)

    def _raise(self, context: Context, x: np.ndarray, what: str) -> None:
        q_r = x[self._q_r_indices]
        raise SingularityError(
            f"InputOutputDecouplingController at t = {context.get_time():.9g} s: {what}; "
            f"estimated joint angles q_r = [{', '.join(f'{angle:.6f}' for angle in q_r)}] rad"
        )

    def _calc_actuation(self, context, output) -> None:
        output.SetFromVector(self._workspace_cache.Eval(context).u)

    def _calc_error(self, context, output) -> None:
        output.SetFromVector(self._workspace_cache.Eval(context).error)

    def _calc_cond(self, context, output) -> None:
        output.SetFromVector(self._workspace_cache.Eval(context).cond)

    def _calc_held_update(self, context: Context, discrete_state: DiscreteValues) -> None:
        """The zero-order hold: samples u, [e; ė] and cond from the current inputs."""
        workspace = self._workspace_cache.Eval(context)  # scratch: no prerequisites
        self._compute(context, workspace)
        u, err, cond = self._held
        discrete_state.set_value(u, workspace.u)
        discrete_state.set_value(err, workspace.error)
        discrete_state.set_value(cond, workspace.cond)


class _Workspace:
    """A controller's per-context cache value: its plant context, the result [u, e, ė, cond]
    with a view of each part, and Ḡ (for the error message)."""

    def __init__(self, plant_context: Context, size: int):
        self.plant_context = plant_context
        self.result = np.zeros(size)
        self.u, self.error, self.cond = np.split(self.result, [_NY, _NY + TRACKING_ERROR_SIZE])
        self.G = np.zeros((_NY, _NY))

    def __deepcopy__(self, memo):  # the Clone of a context clones its cache value
        clone = _Workspace(self.plant_context.Clone(), self.result.size)
        clone.result[:] = self.result
        clone.G[:] = self.G
        return clone


# The law's arithmetic, compiled by numba: in Python (numpy calls on 3- and 9-vectors, or
# Python floats) it cost ~15 us per evaluation, more than the Drake calls it follows; compiled
# it is ~1.5 us, call included (benchmarks/RESULTS.md). Compiled on first use and cached on disk.


@numba.njit(cache=True)
def _lambda_max(s00: float, s01: float, s02: float, s11: float, s12: float, s22: float) -> float:
    """The largest eigenvalue of the symmetric 3x3 matrix [[s00, s01, s02], [., s11, s12],
    [., ., s22]], in closed form (the trigonometric solution of its characteristic cubic, in
    the well-scaled form B = (S - qI)/p)."""
    q = (s00 + s11 + s22) / 3.0
    a, b, c = s00 - q, s11 - q, s22 - q
    p = math.sqrt((a * a + b * b + c * c + 2.0 * (s01 * s01 + s02 * s02 + s12 * s12)) / 6.0)
    if p == 0.0:  # S = qI
        return q
    a, b, c, s01, s02, s12 = a / p, b / p, c / p, s01 / p, s02 / p, s12 / p
    r = 0.5 * (a * (b * c - s12 * s12) - s01 * (s01 * c - s12 * s02) + s02 * (s01 * s12 - b * s02))
    return q + 2.0 * p * math.cos(math.acos(min(1.0, max(-1.0, r))) / 3.0)


@numba.njit(cache=True)
def _decoupling_law(x, desired, p_WE, J, Jdot_v, M, Cv, K, B, result, G) -> float:
    """Writes result = [u, e, ė, cond₂(Ḡ)] and G = Ḡ, from the estimated state x = [q; v], the
    desired [y_d; ẏ_d; ÿ_d], the plant's p_WE (3x1), J (3 x nv), J̇v (3x1), M, C v and B at x,
    and K = [Kp, Kd]:

        e = [p_WE - y_d; J v - ẏ_d],   w = ÿ_d - K e - J̇v + J M⁻¹ C v,
        Ḡ = J M⁻¹ B,   u = Ḡ⁻¹ w.

    J M⁻¹ by Cholesky of M (symmetric positive definite); u = adj(Ḡ) w / det(Ḡ) with the
    cofactors; cond₂(Ḡ) = ‖Ḡ‖₂ ‖Ḡ⁻¹‖₂ from the largest eigenvalues of ḠᵀḠ and of adj adjᵀ
    (:func:`_lambda_max`): the accuracy of an SVD, O(ε cond), except where the two largest
    singular values of Ḡ or of Ḡ⁻¹ nearly coincide, where the trigonometric formula loses up
    to half the digits (measured: at most 4.5e-9 relative). A singular Ḡ gives u = NaN and
    cond = inf; an M that is not positive definite, NaN everywhere. Returns cond₂(Ḡ), or NaN if
    any entry of the result is not finite: one comparison checks everything.
    """
    n = M.shape[0]
    nq = x.shape[0] - n
    L = np.empty((n, n))  # M = L Lᵀ
    for j in range(n):
        s = M[j, j]
        for k in range(j):
            s -= L[j, k] * L[j, k]
        if not s > 0.0:
            result[:] = np.nan
            G[:] = np.nan
            return np.nan
        L[j, j] = math.sqrt(s)
        for i in range(j + 1, n):
            s = M[i, j]
            for k in range(j):
                s -= L[i, k] * L[j, k]
            L[i, j] = s / L[j, j]
    X = np.empty((3, n))  # J M⁻¹, row r by solving L Lᵀ xᵣ = Jᵣᵀ
    z = np.empty(n)
    for r in range(3):
        for i in range(n):
            s = J[r, i]
            for k in range(i):
                s -= L[i, k] * z[k]
            z[i] = s / L[i, i]
        for i in range(n - 1, -1, -1):
            s = z[i]
            for k in range(i + 1, n):
                s -= L[k, i] * X[r, k]
            X[r, i] = s / L[i, i]
    e = result[3:9]
    w = np.empty(3)
    for r in range(3):
        y_dot = 0.0
        X_Cv = 0.0
        for i in range(n):
            y_dot += J[r, i] * x[nq + i]
            X_Cv += X[r, i] * Cv[i]
        e[r] = p_WE[r, 0] - desired[r]
        e[3 + r] = y_dot - desired[3 + r]
        w[r] = desired[6 + r] - Jdot_v[r, 0] + X_Cv
        for c in range(3):
            s = 0.0
            for i in range(n):
                s += X[r, i] * B[i, c]
            G[r, c] = s
    for r in range(3):
        for c in range(6):
            w[r] -= K[r, c] * e[c]
    a, b, c = G[0, 0], G[0, 1], G[0, 2]
    d, e_, f = G[1, 0], G[1, 1], G[1, 2]
    g, h, i = G[2, 0], G[2, 1], G[2, 2]
    # Cofactors: adj(Ḡ) = Cᵀ.
    c00, c01, c02 = e_ * i - f * h, f * g - d * i, d * h - e_ * g
    c10, c11, c12 = c * h - b * i, a * i - c * g, b * g - a * h
    c20, c21, c22 = b * f - c * e_, c * d - a * f, a * e_ - b * d
    det = a * c00 + b * c01 + c * c02
    if det == 0.0:
        result[0:3] = np.nan
        result[9] = np.inf
        return np.nan
    result[0] = (c00 * w[0] + c10 * w[1] + c20 * w[2]) / det
    result[1] = (c01 * w[0] + c11 * w[1] + c21 * w[2]) / det
    result[2] = (c02 * w[0] + c12 * w[1] + c22 * w[2]) / det
    norm2_G = _lambda_max(
        a * a + d * d + g * g,
        a * b + d * e_ + g * h,
        a * c + d * f + g * i,
        b * b + e_ * e_ + h * h,
        b * c + e_ * f + h * i,
        c * c + f * f + i * i,
    )
    norm2_adj = _lambda_max(
        c00 * c00 + c01 * c01 + c02 * c02,
        c00 * c10 + c01 * c11 + c02 * c12,
        c00 * c20 + c01 * c21 + c02 * c22,
        c10 * c10 + c11 * c11 + c12 * c12,
        c10 * c20 + c11 * c21 + c12 * c22,
        c20 * c20 + c21 * c21 + c22 * c22,
    )
    result[9] = math.sqrt(norm2_G * norm2_adj) / abs(det)
    for value in result:
        if not math.isfinite(value):
            return np.nan
    return result[9]
