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

    Modes: ``"continuous"`` (the paper's ideal: outputs follow the current inputs) or
    ``"sampled"`` (zero-order hold: [u, e, ė, cond] are discrete state, refreshed from the inputs
    at initialization and every ``control_period`` seconds, offset 0).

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
        nx = plant.num_multibody_states()
        nu = plant.num_actuators()
        # Layout of the computed result (and of the discrete state in sampled mode).
        self._u = slice(0, nu)
        self._err = slice(nu, nu + TRACKING_ERROR_SIZE)
        self._cond = slice(nu + TRACKING_ERROR_SIZE, nu + TRACKING_ERROR_SIZE + 1)
        nresult = nu + TRACKING_ERROR_SIZE + 1

        self._estimated_state_input = self.DeclareVectorInputPort("estimated_state", nx)
        self._desired_trajectory_input = self.DeclareVectorInputPort(
            "desired_trajectory", DESIRED_TRAJECTORY_SIZE
        )
        state_ticket = self._estimated_state_input.ticket()
        desired_ticket = self._desired_trajectory_input.ticket()

        # The controller's own plant context, one per root context (as Drake's C++
        # InverseDynamics does), holding the estimated state.
        plant_context = plant.CreateDefaultContext()
        self._plant_context_cache = self.DeclareCacheEntry(
            "plant context at the estimated state",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(plant_context.Clone()),
                calc=self._calc_plant_context,
            ),
            prerequisites_of_calc={state_ticket},
        )
        # [u, e, ė, cond], computed once per change of either input.
        self._result_cache = self.DeclareCacheEntry(
            "u, e, edot, cond(Gbar)",
            ValueProducer(
                allocate=lambda: AbstractValue.Make(np.zeros(nresult)),
                calc=self._calc_result,
            ),
            prerequisites_of_calc={state_ticket, desired_ticket},
        )

        if mode == "continuous":
            source = {self._result_cache.ticket()}
            calc_actuation, calc_error, calc_cond = (
                self._calc_actuation_continuous,
                self._calc_tracking_error_continuous,
                self._calc_condition_number_continuous,
            )
        else:
            self._held_state_index = self.DeclareDiscreteState(nresult)
            self.DeclareInitializationDiscreteUpdateEvent(self._calc_held_update)
            self.DeclarePeriodicDiscreteUpdateEvent(
                period_sec=self._control_period, offset_sec=0.0, update=self._calc_held_update
            )
            source = {self.discrete_state_ticket(self._held_state_index)}
            calc_actuation, calc_error, calc_cond = (
                self._calc_actuation_sampled,
                self._calc_tracking_error_sampled,
                self._calc_condition_number_sampled,
            )
        self._actuation_output = self.DeclareVectorOutputPort(
            "actuation", nu, calc_actuation, prerequisites_of_calc=source
        )
        self._tracking_error_output = self.DeclareVectorOutputPort(
            "tracking_error", TRACKING_ERROR_SIZE, calc_error, prerequisites_of_calc=source
        )
        self._condition_number_output = self.DeclareVectorOutputPort(
            "condition_number", 1, calc_cond, prerequisites_of_calc=source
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
    def _calc_plant_context(self, context: Context, value: AbstractValue) -> None:
        """Writes the estimated state into the controller's plant context."""
        x = self._estimated_state_input.Eval(context)
        if not math.isfinite(x.sum()):  # Drake would abort on a non-finite state.
            self._raise(context, x[self._q_r_indices], f"non-finite estimated state {x.tolist()}")
        self._plant.SetPositionsAndVelocities(value.get_mutable_value(), x)

    def _calc_result(self, context: Context, value: AbstractValue) -> None:
        """Computes [u, e, ė, cond(Ḡ)] (eqs. 28-39) from the two inputs."""
        plant = self._plant
        plant_context = self._plant_context_cache.Eval(context)
        desired = self._desired_trajectory_input.Eval(context)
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
        v = plant.GetVelocities(plant_context)
        # One LU factorisation of M (Eigen's, through pydrake.math.inv: a third of the cost of
        # numpy.linalg.solve's wrapper at this size) serves both B and C v.
        JMinv = J @ inv(M)
        G_bar = JMinv @ self._B
        e = np.concatenate((p_WE, J @ v)) - desired[:6]
        # u = Ḡ⁻¹(v_cmd - F), v_cmd = ÿ_d - Kd ė - Kp e, F = J̇v - J M⁻¹ C v.
        w = desired[6:9] - self._K @ e - Jdot_v + JMinv @ Cv
        try:
            s = np.linalg.svd(G_bar, compute_uv=False)
            cond = s[0] / s[2] if s[2] > 0.0 else math.inf
        except np.linalg.LinAlgError:  # NaN in Ḡ
            cond = math.nan
        if not cond <= self._max_condition_number:
            self._raise(
                context,
                plant.GetPositions(plant_context)[self._q_r_indices],
                f"dynamic singularity: cond(Gbar) = {cond:.6g} exceeds max_condition_number = "
                f"{self._max_condition_number:.6g}"
                if cond > self._max_condition_number
                else f"non-finite Gbar = {G_bar.tolist()}",
            )
        result = value.get_mutable_value()
        result[self._u] = inv(G_bar) @ w
        result[self._err] = e
        result[self._cond] = cond
        # Any NaN or inf makes the sum non-finite (cheaper than np.isfinite(result).all()).
        if not math.isfinite(result.sum()):
            self._raise(
                context,
                plant.GetPositions(plant_context)[self._q_r_indices],
                f"non-finite result [u, e, edot, cond(Gbar)] = {result.tolist()} (desired "
                f"trajectory {desired.tolist()})",
            )

    @staticmethod
    def _raise(context: Context, q_r: np.ndarray, what: str) -> None:
        raise SingularityError(
            f"InputOutputDecouplingController at t = {context.get_time():.9g} s: {what}; "
            f"estimated joint angles q_r = [{', '.join(f'{angle:.6f}' for angle in q_r)}] rad"
        )

    def _calc_actuation_continuous(self, context, output) -> None:
        output.SetFromVector(self._result_cache.Eval(context)[self._u])

    def _calc_tracking_error_continuous(self, context, output) -> None:
        output.SetFromVector(self._result_cache.Eval(context)[self._err])

    def _calc_condition_number_continuous(self, context, output) -> None:
        output.SetFromVector(self._result_cache.Eval(context)[self._cond])

    def _calc_held_update(self, context: Context, discrete_state: DiscreteValues) -> None:
        """The zero-order hold: samples [u, e, ė, cond] from the current inputs."""
        discrete_state.set_value(self._held_state_index, self._result_cache.Eval(context))

    def _held(self, context: Context) -> np.ndarray:
        return context.get_discrete_state(self._held_state_index).value()

    def _calc_actuation_sampled(self, context, output) -> None:
        output.SetFromVector(self._held(context)[self._u])

    def _calc_tracking_error_sampled(self, context, output) -> None:
        output.SetFromVector(self._held(context)[self._err])

    def _calc_condition_number_sampled(self, context, output) -> None:
        output.SetFromVector(self._held(context)[self._cond])
