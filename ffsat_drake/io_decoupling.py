"""The paper's input-output decoupling (feedback-linearising) controller, eqs. (28)-(39).

The end-effector position y = p_WE obeys ÿ = F + Ḡ u (eqs. 34-36); the law u = Ḡ⁻¹(v - F)
(eq. 37) turns it into ÿ = v (eq. 38), and v = ÿ_d - Kd ė - Kp e (eq. 39) makes the error obey
ë + Kd ė + Kp e = 0. All terms come from the controller's own copy of the plant, in Drake's
generalized velocities v (base angular and translational velocity in world, then joint rates).
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt
from pydrake.common.value import AbstractValue
from pydrake.math import inv
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem, ValueProducer

from ffsat_drake.plant import end_effector_frame, joint_position_indices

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


def _gain_matrix(name: str, value: npt.ArrayLike) -> np.ndarray:
    """A gain as a 3x3 symmetric positive-definite matrix, from a positive scalar, three positive
    diagonal entries, or a 3x3 SPD matrix; ValueError otherwise."""
    allowed = "a positive scalar, 3 positive diagonal entries, or a 3x3 symmetric positive-definite"
    try:
        K = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name} = {value!r} is not numeric; expected {allowed} matrix") from None
    if not np.all(np.isfinite(K)):
        raise ValueError(f"{name} = {value!r} is not finite; expected {allowed} matrix")
    if K.shape == ():
        K = K * np.eye(_NY)
    elif K.shape == (_NY,):
        K = np.diag(K)
    elif K.shape != (_NY, _NY):
        raise ValueError(f"{name} has shape {K.shape} ({value!r}); expected {allowed} matrix")
    if not np.allclose(K, K.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(K).max())):
        raise ValueError(f"{name} = {K.tolist()} is not symmetric; expected {allowed} matrix")
    K = 0.5 * (K + K.T)
    eigenvalues = np.linalg.eigvalsh(K)
    if eigenvalues.min() <= 0.0:
        raise ValueError(
            f"{name} = {K.tolist()} is not positive definite (eigenvalues {eigenvalues.tolist()}); "
            f"expected {allowed} matrix"
        )
    return K


def _check_finite_above(name: str, value: float, bound: float, unit: str) -> None:
    try:
        ok = math.isfinite(value) and value > bound
    except TypeError:
        ok = False
    if not ok:
        raise ValueError(f"{name} = {value!r}; expected a finite value > {bound:g}{unit}")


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

    cond₂(Ḡ) = σ_max/σ_min is computed in closed form (:func:`_solve_3x3`), to the accuracy of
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
        if not isinstance(plant, MultibodyPlant):
            raise ValueError(f"plant = {plant!r}; expected a MultibodyPlant")
        if not plant.is_finalized():
            raise ValueError("plant is not finalised; call plant.Finalize() first")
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
        _check_finite_above("control_period", control_period, 0.0, " s")
        _check_finite_above("max_condition_number", max_condition_number, 1.0, "")
        self._plant = plant
        self._Kp = _gain_matrix("kp", kp)
        self._Kd = _gain_matrix("kd", kd)
        self._K = np.hstack([self._Kp, self._Kd])  # v_cmd = ÿ_d - K [e; ė].
        self._mode = mode
        self._control_period = float(control_period)
        self._max_condition_number = float(max_condition_number)

        self._B = plant.MakeActuationMatrix()
        self._frame_E = end_effector_frame(plant)
        self._frame_W = plant.world_frame()
        self._p_EoE = np.zeros((3, 1))
        self._q_r_indices = joint_position_indices(plant)
        self._v = slice(plant.num_positions(), plant.num_multibody_states())
        nx = plant.num_multibody_states()
        nu = plant.num_actuators()
        # Layout of the computed result [u, e, ė, cond].
        self._u = slice(0, nu)
        self._err = slice(nu, nu + TRACKING_ERROR_SIZE)
        self._cond = slice(nu + TRACKING_ERROR_SIZE, nu + TRACKING_ERROR_SIZE + 1)
        nresult = nu + TRACKING_ERROR_SIZE + 1

        self._estimated_state_input = self.DeclareVectorInputPort("estimated_state", nx)
        self._desired_trajectory_input = self.DeclareVectorInputPort(
            "desired_trajectory", DESIRED_TRAJECTORY_SIZE
        )

        # [u, e, ė, cond] and the controller's own plant context they are computed in, one
        # pair per root context (as Drake's C++ InverseDynamics keeps its plant context),
        # recomputed only when either input changes (not when only time does).
        self._result_cache = self.DeclareCacheEntry(
            "u, e, edot, cond(Gbar) and the plant context at the estimated state",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(
                    _Workspace(plant.CreateDefaultContext(), np.zeros(nresult))
                ),
                calc=self._calc_result,
            ),
            prerequisites_of_calc={
                self._estimated_state_input.ticket(),
                self._desired_trajectory_input.ticket(),
            },
        )

        if mode == "continuous":
            source = {self._result_cache.ticket()}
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
        """Computes [u, e, ė, cond(Ḡ)] (eqs. 28-39) from the two inputs."""
        workspace = value.get_mutable_value()
        x = self._estimated_state_input.Eval(context)
        # Drake aborts on a non-finite state; a sum is non-finite iff an entry is (sum of a list:
        # cheaper than numpy's reductions at this size).
        if not math.isfinite(sum(x.tolist())):
            self._raise(context, x[self._q_r_indices], f"non-finite estimated state {x.tolist()}")
        desired = self._desired_trajectory_input.Eval(context)
        plant, plant_context = self._plant, workspace.plant_context
        plant.SetPositionsAndVelocities(plant_context, x)
        frame_E, frame_W, p_EoE, kV = self._frame_E, self._frame_W, self._p_EoE, _KV
        p_WE = plant.CalcPointsPositions(plant_context, frame_E, p_EoE, frame_W)[:, 0]
        J = plant.CalcJacobianTranslationalVelocity(
            plant_context, kV, frame_E, p_EoE, frame_W, frame_W
        )
        Jdot_v = plant.CalcBiasTranslationalAcceleration(
            plant_context, kV, frame_E, p_EoE, frame_W, frame_W
        )[:, 0]
        M = plant.CalcMassMatrix(plant_context)
        Cv = plant.CalcBiasTerm(plant_context)
        # One LU factorisation of M (Eigen's, through pydrake.math.inv: a third of the cost of
        # numpy.linalg.solve's wrapper at this size) serves both B and C v. (ndarray.dot, not
        # @: at these sizes the matmul ufunc's dispatch costs more than the product.)
        JMinv = J.dot(inv(M))
        e = np.concatenate((p_WE, J.dot(x[self._v])))
        e -= desired[:6]
        # u = Ḡ⁻¹ w, w = v_cmd - F, v_cmd = ÿ_d - Kd ė - Kp e, F = J̇v - J M⁻¹ C v.
        w = desired[6:9] - self._K.dot(e) - Jdot_v + JMinv.dot(Cv)
        u, cond = _solve_3x3(JMinv.dot(self._B), w)
        if not cond <= self._max_condition_number:
            self._raise(
                context,
                x[self._q_r_indices],
                f"dynamic singularity: cond(Gbar) = {cond:.6g} exceeds max_condition_number = "
                f"{self._max_condition_number:.6g}"
                if cond > self._max_condition_number
                else f"non-finite Gbar = {JMinv.dot(self._B).tolist()}",
            )
        result = workspace.result
        result[self._u] = u
        result[self._err] = e
        result[self._cond] = cond
        if not math.isfinite(sum(result.tolist())):
            self._raise(
                context,
                x[self._q_r_indices],
                f"non-finite result [u, e, edot, cond(Gbar)] = {result.tolist()} (desired "
                f"trajectory {desired.tolist()})",
            )

    @staticmethod
    def _raise(context: Context, q_r: np.ndarray, what: str) -> None:
        raise SingularityError(
            f"InputOutputDecouplingController at t = {context.get_time():.9g} s: {what}; "
            f"estimated joint angles q_r = [{', '.join(f'{angle:.6f}' for angle in q_r)}] rad"
        )

    def _result(self, context: Context) -> np.ndarray:
        return self._result_cache.Eval(context).result

    def _calc_actuation(self, context, output) -> None:
        output.SetFromVector(self._result(context)[self._u])

    def _calc_error(self, context, output) -> None:
        output.SetFromVector(self._result(context)[self._err])

    def _calc_cond(self, context, output) -> None:
        output.SetFromVector(self._result(context)[self._cond])

    def _calc_held_update(self, context: Context, discrete_state: DiscreteValues) -> None:
        """The zero-order hold: samples u, [e; ė] and cond from the current inputs."""
        result = self._result(context)
        u, err, cond = self._held
        discrete_state.set_value(u, result[self._u])
        discrete_state.set_value(err, result[self._err])
        discrete_state.set_value(cond, result[self._cond])


class _Workspace:
    """A controller's per-context cache value: its plant context and the last result."""

    def __init__(self, plant_context: Context, result: np.ndarray):
        self.plant_context = plant_context
        self.result = result

    def __deepcopy__(self, memo):  # the Clone of a context clones its cache value
        return _Workspace(self.plant_context.Clone(), self.result.copy())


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


def _solve_3x3(G: np.ndarray, w: np.ndarray) -> tuple[list[float], float]:
    """u = G⁻¹ w and the 2-norm condition number cond₂(G) = ‖G‖₂ ‖G⁻¹‖₂ of a 3x3 G, in
    closed form on Python floats (at this size, cheaper than numpy.linalg's solve and svd,
    whose wrappers alone cost ~5 us each).

    G⁻¹ = Cᵀ/det(G) with C the cofactor matrix; ‖G‖₂² and ‖G⁻¹‖₂² are the largest eigenvalues
    of GᵀG and of C Cᵀ / det² (:func:`_lambda_max`). The relative error of cond is that of an
    SVD, O(ε cond), except when the two largest singular values of G or of G⁻¹ nearly coincide:
    there the trigonometric formula loses up to half the digits (measured: at most 4.5e-9
    relative, on matrices with two equal singular values). A singular G gives cond = inf; a
    non-finite one, NaN.
    """
    (a, b, c), (d, e, f), (g, h, i) = G.tolist()
    # Cofactors: adj(G) = Cᵀ.
    c00, c01, c02 = e * i - f * h, f * g - d * i, d * h - e * g
    c10, c11, c12 = c * h - b * i, a * i - c * g, b * g - a * h
    c20, c21, c22 = b * f - c * e, c * d - a * f, a * e - b * d
    det = a * c00 + b * c01 + c * c02
    if det == 0.0:
        return [math.nan] * 3, math.inf
    w0, w1, w2 = w.tolist()
    u = [
        (c00 * w0 + c10 * w1 + c20 * w2) / det,
        (c01 * w0 + c11 * w1 + c21 * w2) / det,
        (c02 * w0 + c12 * w1 + c22 * w2) / det,
    ]
    norm2_G = _lambda_max(
        a * a + d * d + g * g,
        a * b + d * e + g * h,
        a * c + d * f + g * i,
        b * b + e * e + h * h,
        b * c + e * f + h * i,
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
    return u, math.sqrt(norm2_G * norm2_adj) / abs(det)
