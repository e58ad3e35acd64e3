"""A Kalman filter of the joint angles and rates that predicts the joint acceleration from the
commanded torque through the known dynamics, M⁻¹(B u − C v), with covariances derived from the
uniform noise bounds (variance a²/3); and its steady-state gain.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from pydrake.math import inv
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, DiscreteValues, EventStatus, State

from ffsat_drake.estimators.base import Estimator
from ffsat_drake.payload_model import PayloadModelInput
from ffsat_drake.plant import joint_state_indices, joint_velocity_indices, new_model_context
from ffsat_drake.util import check_number

DEFAULT_KALMAN_ACCEL_STD = 1e-5
"""σ_m [rad/s²]: the model error of the predicted joint acceleration, per joint (the process
noise the Kalman filter assumes besides the torque noise's share). Without it a scenario without
torque noise would have Q = 0, and the filter would stop listening to the sensors.

Measured: in the noiseless closed loop the filter's one-step prediction from the true state
(:meth:`JointKalmanFilter.step`, second order) misses the true joint rates by 3.7e-7 rad/s²
(RMS, as an acceleration over the 1 ms step) during the first second (the start-up transient,
when the filter's gains are still large anyway), 3.5e-11 over 1-5 s and 4.8e-12 after 5 s; the
larger model error of a noisy run is that of the acceleration evaluated at the estimate instead
of the true state: 1.1e-6-5.2e-6 rad/s² per 1e-4 rad of error in the angles (to first order
in the covariance through the linearisation, :meth:`JointKalmanFilter.jacobian`). On scenario 4
(30 s, seeds 1004-6004, RMS deviation from the noiseless run over t >= 18 s, geometric mean of
the reduction against no compensation) σ_m = 1e-4 gives x1.12, 1e-5 x1.19, 1e-6 x1.27 (the
smallest single-seed values 0.66, 0.42, 0.44): a smaller σ_m lengthens the filter's memory
(the steady state of the Riccati equation for scenario 4 at σ_m = 1e-5: angle errors of
4.2e-5 rad, a memory of ~19 s), which few 30 s runs use, at the price of trusting the model
more. 1e-5 stays 2-10 times above the model errors measured above."""

JACOBIAN_TICKS = 10
""":class:`JointKalmanFilter` refreshes its linearisation every this many ticks (10 ms): it
changes over seconds along the paper's path."""
_JACOBIAN_STEP = 1e-6

TORQUE_MODELS = ("held", "linear")
"""How :class:`JointKalmanFilter` models the torque between two ticks."""


class JointKalmanFilter(Estimator):
    """A Kalman filter of the joint angles and rates driven by the commanded torque through the
    known dynamics; the base state passes through from the measurement.

    .. pydrake_system::

        name: JointKalmanFilter
        input_ports:
        - measured_state
        - actuation
        output_ports:
        - estimated_state

    ``measured_state`` and ``estimated_state`` have the plant's state size x = [q; v];
    ``actuation`` is the commanded torque u (``plant.num_actuators()``), the controller's
    ``actuation`` output.

    Model, per sample period h (state x_r = (q_r, q̇_r), measured directly: C = I), an extended
    Kalman filter:

        x_r(k+1) = f(x(k), u_k) + w_k,   z_r(k) = x_r(k) + n_k,
        cov w_k = Q = Γ (δu²/3) G_r G_rᵀ Γᵀ + σ_m² diag(h⁴/4 I, h² I),   Γ = [h²/2 I; h I],
        cov n_k = R = diag(δ0²/3 I, δ1²/3 I),   G_r = [M⁻¹ B]_r,

    the uniform noise of section 6 (U[−a, a] has variance a²/3): the torque noise δu, held
    over each period like the torque itself, reaches the joint accelerations through G_r
    (:meth:`process_covariance`); σ_m is the model error of the predicted acceleration
    (:data:`DEFAULT_KALMAN_ACCEL_STD`), taken as independent errors of the predicted angles and
    rates so that Q is positive definite. f is the controller's model,
    a = [M⁻¹(B u − C v)]_r at the estimate (base state from the measurement), integrated over
    the period with the midpoint rule (:meth:`step`: two evaluations per tick). The covariance
    follows the linearisation: P⁻ = Φ P Φᵀ + Q, Φ = I + A h + A² h²/2, A = [[0, I], [F]],
    F = [∂a/∂q_r, ∂a/∂q̇_r] by finite differences every :data:`JACOBIAN_TICKS` ticks
    (:meth:`jacobian`; along the paper's path the error dynamics have modes of −0.1 to +0.1 1/s
    that a double-integrator covariance would ignore: with that covariance the 100 s runs of
    scenario 4 kept x0.53 of the uncompensated error instead of x0.375, 6 seeds, while the 30 s
    campaign could not tell the two apart); K = P⁻ (P⁻ + R)⁻¹, P = (I − K) P⁻, from
    P_0 = R: the first gains average the first samples (K = 1/(k + 1) on the angles while Q is
    negligible) and, with Φ and Q frozen, the gains converge to the steady state of the
    discrete algebraic Riccati equation (:func:`steady_state_gain`).

    What it can do: with the torque known, the motion is known up to the initial angles and
    rates, which the filter estimates from all the samples so far — its error falls like the
    standard error of a line fit, ≈ 2 σ_q / √N after N samples (1e-4 rad after 10 s at
    δ0 = 1e-2), while the uncompensated loop averages the position noise over its ~5 s memory
    (Kp/Kd = 0.2 rad/s). The gain in tracking error is therefore modest and grows slowly with
    the run: scenario 4, x0.86 at 30 s (not significant over 20 seeds), x0.375 at 100 s
    (:mod:`ffsat_drake.compensation` module docstring); the commanded torque, which the
    raw noise makes jitter by 0.3 N·m at δ0 = 1e-2, becomes smooth. Torque noise (δu) makes the
    acceleration uncertain and the filter lean on the sensors again.

    Timing (Drake updates every discrete system at a tick from the same pre-tick values): at
    tick k the filter reads z_k and the torque u_(k−1) that acted on [t_(k−1), t_k), predicts
    from its estimate at t_(k−1) with a(x̂_(k−1), u_(k−1)) and corrects with z_k. Its output at
    time t ∈ (t_k, t_(k+1)] is the current-estimator form

        x̂_r(t) = x⁻(t) + K_(k+1) (z_r(t) − x⁻(t)),   x⁻(t) = Φ(t − t_k) x̂_r(k) + Γ(t − t_k) a_(k−1),

    a prediction from the last estimate, with the last acceleration standing in for the one of
    the torque the controller is about to compute, corrected with the current measurement, so a
    sampled controller ticking with the filter reads an estimate of the present state, not one
    period old. The output depends on the discrete state, the time and ``measured_state`` — not
    on ``actuation``: the loop controller → filter → controller has no direct feedthrough, in
    sampled or continuous controller mode. With exact sensors (δ0 = δ1 = 0, R = 0) K = I and the
    output is the measurement itself.

    An initialization event (unrestricted, so it runs before the controller's discrete one) sets
    the estimate to the first measurement z_0 and P_0 = R; the first prediction uses a = 0 (the
    first torque is not known yet), corrected at the first tick.
    """

    def __init__(
        self,
        *,
        plant: MultibodyPlant,
        delta_q: float,
        delta_v: float,
        delta_u: float,
        accel_std: float,
        period: float,
        torque: str,
        plant_context: Context | None = None,
        payload_frame: str | None = None,
    ):
        """Args:
        plant: a finalised continuous MultibodyPlant, the filter's own model (as the
            controller's: keep it alive, do not share the simulated one).
        delta_q, delta_v, delta_u: the half-widths δ0 [rad], δ1 [rad/s], δu [N m] of the
            uniform noise the filter is designed for (finite, >= 0).
        accel_std: σ_m [rad/s²], the model error of the predicted joint acceleration (finite,
            > 0: it keeps the filter listening to the sensors).
        period: the sample period h [s] (finite, > 0): the noise and control period.
        torque: how the torque varies between two ticks: "held" (a sampled controller whose
            period is a multiple of ``period``: the value read at a tick acted since the last
            one) or "linear" (a continuous controller: interpolated between the values read at
            the last tick and this one; an approximation — without noise the loop then leaves
            the closed-form error dynamics by up to 1.3e-4 m from the paper's start and
            9.7e-4 m from a 1.7 m offset, against 2.2e-5 and 1.4e-4 m with a sampled controller).
        plant_context: the model's mass properties, a context of ``plant`` (the controller's
            model; None: ``plant``'s own).
        payload_frame: if given, a ``payload_model`` input port (π, 10): the model carries
            its payload, held at this frame, from the tick it changes (``payload_model``).

        Raises:
            ValueError: an argument is out of range (the message names it and its value).
        """
        super().__init__(plant=plant, period=period)
        if torque not in TORQUE_MODELS:
            raise ValueError(f"torque = {torque!r}; expected one of {', '.join(TORQUE_MODELS)}")
        self._torque = torque
        if plant.time_step() != 0.0:
            raise ValueError(
                f"plant has time_step = {plant.time_step()}; expected a continuous plant "
                "(time_step = 0) as the filter's model"
            )
        self._delta_q = check_number("delta_q", delta_q, minimum=0.0, inclusive=True, unit=" rad")
        self._delta_v = check_number("delta_v", delta_v, minimum=0.0, inclusive=True, unit=" rad/s")
        self._delta_u = check_number("delta_u", delta_u, minimum=0.0, inclusive=True, unit=" N m")
        self._accel_std = check_number(
            "accel_std", accel_std, minimum=0.0, inclusive=False, unit=" rad/s^2"
        )
        self._plant = plant
        # Scratch, set before every use; its parameters are the model's.
        self._plant_context = new_model_context(plant, plant_context)
        self._B = plant.MakeActuationMatrix()
        self._joints = joint_state_indices(plant)
        self._joint_v = joint_velocity_indices(plant)
        self._nq = plant.num_positions()
        n = len(self._joint_v)
        self._n = n
        self._R = np.diag([self._delta_q**2 / 3.0] * n + [self._delta_v**2 / 3.0] * n)
        self._gamma = self.noise_input(self._period)
        self._model_Q = self._accel_std**2 * np.diag(
            [0.25 * self._period**4] * n + [self._period**2] * n
        )
        self._declare_state(plant.num_multibody_states(), n, plant.num_actuators())
        self._actuation_input = self.DeclareVectorInputPort("actuation", plant.num_actuators())
        self._payload_model = payload_frame and PayloadModelInput(
            self, plant=plant, frame=payload_frame, model_context=plant_context
        )
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update
        )
        self._declare_estimated_state(
            self._calc_estimated_state,
            {self.discrete_state_ticket(self._state_index), self.time_ticket()},
        )

    def _declare_state(self, nx: int, n: int, nu: int) -> None:
        """The one discrete state: [x̂ (nx) | a_r (n) | u read at t_k (nu) | t_k (1) | P | P⁻ of
        the next tick | its K | F], the 2n x 2n matrices (and F, n x 2n) row-major."""
        m = 2 * n
        self._x = slice(0, nx)
        self._a = slice(nx, nx + n)
        self._u = slice(nx + n, nx + n + nu)
        self._t = nx + n + nu
        self._P = slice(self._t + 1, self._t + 1 + m * m)
        self._P_next = slice(self._P.stop, self._P.stop + m * m)
        self._K = slice(self._P_next.stop, self._P_next.stop + m * m)
        self._F = slice(self._K.stop, self._K.stop + n * m)
        self._state_index = self.DeclareDiscreteState(self._F.stop)

    # Accessors.
    def get_actuation_input_port(self):
        return self._actuation_input

    @property
    def accel_std(self) -> float:
        return self._accel_std

    @property
    def measurement_covariance(self) -> np.ndarray:
        """R = diag(δ0²/3 I, δ1²/3 I) (a copy)."""
        return self._R.copy()

    def transition(self, dt: float, F: np.ndarray | None = None) -> np.ndarray:
        """Φ(dt) = [[I, dt I], [0, I]] (the double integrator), or with the Jacobian
        F = [∂a/∂q_r, ∂a/∂q̇_r] (n x 2n) of the joint accelerations, the second-order
        expansion I + A dt + A² dt²/2 of exp(A dt), A = [[0, I], [F]]."""
        n = self._n
        if F is None:
            return np.block([[np.eye(n), dt * np.eye(n)], [np.zeros((n, n)), np.eye(n)]])
        A = np.block([[np.zeros((n, n)), np.eye(n)], [F]])
        return np.eye(2 * n) + dt * A + (0.5 * dt * dt) * (A @ A)

    def jacobian(self, x: np.ndarray, u: np.ndarray) -> np.ndarray:
        """F = [∂a/∂q_r, ∂a/∂q̇_r] (n x 2n): the joint accelerations' sensitivity to the joint
        angles and rates at the state x under the torque u, by forward differences (steps of
        1e-6 rad, rad/s: truncation ~1e-6 of the second derivatives, rounding ~1e-10 of |a|)."""
        vdot, _, _ = self._evaluate(x, u)
        a = vdot[self._joint_v]
        F = np.empty((self._n, 2 * self._n))
        for column, index in enumerate(self._joints):
            shifted = x.copy()
            shifted[index] += _JACOBIAN_STEP
            F[:, column] = (self._evaluate(shifted, u)[0][self._joint_v] - a) / _JACOBIAN_STEP
        return F

    def noise_input(self, dt: float) -> np.ndarray:
        """Γ(dt) = [dt²/2 I; dt I]: a held acceleration's effect over dt."""
        n = self._n
        return np.vstack([0.5 * dt * dt * np.eye(n), dt * np.eye(n)])

    def process_covariance(self, G_r: np.ndarray, dt: float | None = None) -> np.ndarray:
        """Q over one period (or ``dt``): Γ (δu²/3) G_r G_rᵀ Γᵀ, the torque noise held over the
        period and reaching the joints through G_r = [M⁻¹B]_r, plus σ_m² diag(dt⁴/4 I, dt² I),
        the model error as independent errors of the predicted angles and rates (positive
        definite, so that exact sensors give K = I)."""
        nominal = dt is None or self._is_nominal(dt)
        if nominal:
            gamma, Q = self._gamma, self._model_Q.copy()
        else:
            gamma, n = self.noise_input(dt), self._n
            Q = self._accel_std**2 * np.diag([0.25 * dt**4] * n + [dt * dt] * n)
        if self._delta_u > 0.0:
            gamma_G = gamma @ G_r
            Q += (self._delta_u**2 / 3.0) * (gamma_G @ gamma_G.T)
        return Q

    def dynamics(self, x: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(a_r, G_r): the joint accelerations [M⁻¹(B u − C v)]_r and the joint rows of M⁻¹B of
        the filter's model at the state x."""
        vdot, G_r, _ = self._evaluate(x, u)
        return vdot[self._joint_v], G_r

    def _evaluate(self, x: np.ndarray, u: np.ndarray):
        """v̇ = M⁻¹(B u − C v) (all of v), G_r and q̇ = N(q) v at the state x."""
        plant, context = self._plant, self._plant_context
        plant.SetPositionsAndVelocities(context, x)
        Minv = inv(plant.CalcMassMatrix(context))
        vdot = Minv @ (self._B @ u - plant.CalcBiasTerm(context))
        qdot = plant.MapVelocityToQDot(context, x[self._nq :])
        return vdot, Minv[self._joint_v] @ self._B, qdot

    def step(self, x: np.ndarray, u_start: np.ndarray, u_end: np.ndarray, dt: float):
        """The model's prediction over dt from the full state x under a torque going linearly
        from ``u_start`` to ``u_end`` (equal for a held torque): (x_r after dt, the joint
        acceleration at the end of the step, G_r at x). Second order (the midpoint rule, with
        the angles exact for an acceleration linear in time): the joint acceleration changes
        within a step through the velocity-dependent terms C v, and holding it constant biases
        the predicted rates by (dt/2) ȧ per step — 5e-4 rad/s² in a fast transient, 50 times
        the model error the filter assumes."""
        nq, joints_v = self._nq, self._joint_v
        vdot0, G_r, qdot0 = self._evaluate(x, u_start)
        x_mid = x.copy()
        x_mid[:nq] += (0.5 * dt) * qdot0
        x_mid[nq:] += (0.5 * dt) * vdot0
        vdot_mid, _, _ = self._evaluate(x_mid, 0.5 * (u_start + u_end))
        a0, a_mid = vdot0[joints_v], vdot_mid[joints_v]
        n = self._n
        x_r = x[self._joints]
        q, v = x_r[:n], x_r[n:]
        predicted = np.concatenate(
            (q + dt * v + (dt * dt / 6.0) * (a0 + 2.0 * a_mid), v + dt * a_mid)
        )
        return predicted, 2.0 * a_mid - a0, G_r

    def _is_nominal(self, dt: float) -> bool:
        return abs(dt - self._period) <= 1e-9 * self._period

    def _predict(self, x_r: np.ndarray, a_r: np.ndarray, dt: float) -> np.ndarray:
        """Φ(dt) x_r + Γ(dt) a_r: angles and rates after dt under the held acceleration."""
        n = self._n
        q, v = x_r[:n], x_r[n:]
        return np.concatenate((q + dt * v + (0.5 * dt * dt) * a_r, v + dt * a_r))

    def _gain(self, P_minus: np.ndarray) -> np.ndarray:
        # K = P⁻ S⁻¹ with S = P⁻ + R symmetric: K = (S⁻¹ P⁻)ᵀ.
        return np.linalg.solve(P_minus + self._R, P_minus).T

    # Events and output.
    def _store_covariance(self, s: np.ndarray, P: np.ndarray, G_r: np.ndarray) -> None:
        """Writes P, the next tick's prior P⁻ = Φ P Φᵀ + Q (Φ with the Jacobian in s) and its
        gain into the state s."""
        phi = self.transition(self._period, s[self._F].reshape(self._n, 2 * self._n))
        P_next = phi @ P @ phi.T + self.process_covariance(G_r)
        s[self._P] = P.ravel()
        s[self._P_next] = P_next.ravel()
        s[self._K] = self._gain(P_next).ravel()

    def _initialize(self, context: Context, state: State) -> EventStatus:
        z = self._measured_input.Eval(context)
        _, G_r = self.dynamics(z, np.zeros(self._B.shape[1]))
        s = np.zeros(self._F.stop)
        s[self._x] = z
        s[self._u] = np.nan  # not read yet: the controller is not initialised
        s[self._t] = context.get_time()
        s[self._F] = self.jacobian(z, np.zeros(self._B.shape[1])).ravel()
        self._store_covariance(s, self._R.copy(), G_r)
        state.get_mutable_discrete_state(self._state_index).set_value(s)
        return EventStatus.Succeeded()

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        """One Kalman step at tick k: predict from the estimate at t_(k−1) under the torque that
        acted since, correct with z_k, and prepare the covariance and gain of the next tick (Q
        at the configuration of this tick's prediction: it changes little in one period)."""
        s = context.get_discrete_state(self._state_index).value()
        z = self._measured_input.Eval(context)
        u = self._actuation_input.Eval(context)
        if self._payload_model:
            self._payload_model.apply(context, self._plant_context)
        t = context.get_time()
        dt = t - s[self._t]
        if dt <= 0.0:  # the periodic event at t = 0, right after the initialization: z_0 is in
            return  # already (discrete_state holds the current values)
        m, joints = 2 * self._n, self._joints
        x_prev = s[self._x]
        u_start = u
        if self._torque == "linear" and np.isfinite(s[self._u][0]):
            u_start = s[self._u]  # the torque read at the last tick
        x_minus, a_r, G_r = self.step(x_prev, u_start, u, dt)
        F = s[self._F].reshape(self._n, m)
        if self._is_nominal(dt):  # always, in a simulation: prepared at the last tick
            P_minus, K = s[self._P_next].reshape(m, m), s[self._K].reshape(m, m)
        else:
            phi = self.transition(dt, F)
            P_minus = phi @ s[self._P].reshape(m, m) @ phi.T + self.process_covariance(G_r, dt)
            K = self._gain(P_minus)
        P = P_minus - K @ P_minus  # (I − K) P⁻, symmetrised below
        new = np.empty_like(s)
        x = z.copy()
        x[joints] = x_minus + K @ (z[joints] - x_minus)
        new[self._x] = x
        new[self._a] = a_r
        new[self._u] = u
        new[self._t] = t
        if round(t / self._period) % JACOBIAN_TICKS == 0:
            F = self.jacobian(x, u)
        new[self._F] = F.ravel()
        self._store_covariance(new, 0.5 * (P + P.T), G_r)
        discrete_state.set_value(self._state_index, new)

    def _calc_estimated_state(self, context: Context, output) -> None:
        """x̂ at the present time: the last estimate predicted to now, corrected with the current
        measurement by the gain of the next tick; the base state is the measurement's."""
        s = context.get_discrete_state(self._state_index).value()
        z = self._measured_input.Eval(context)
        joints, m = self._joints, 2 * self._n
        x_minus = self._predict(s[self._x][joints], s[self._a], context.get_time() - s[self._t])
        x = z.copy()
        x[joints] = x_minus + s[self._K].reshape(m, m) @ (z[joints] - x_minus)
        output.SetFromVector(x)

    # Inspection (tests, notebooks).
    def estimate_covariance(self, context: Context) -> np.ndarray:
        """P, the covariance of the joint estimate after the last tick, from ``context``."""
        m = 2 * self._n
        return context.get_discrete_state(self._state_index).value()[self._P].reshape(m, m)

    def gain(self, context: Context) -> np.ndarray:
        """K, the gain of the next tick, from ``context``."""
        m = 2 * self._n
        return context.get_discrete_state(self._state_index).value()[self._K].reshape(m, m)


def steady_state_gain(
    *, R: npt.ArrayLike, Q: npt.ArrayLike, period: float, transition: npt.ArrayLike | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """(K, P⁻): the steady-state Kalman gain and prior covariance of the joint model
    x(k+1) = Φ x(k) + w, z = x + n (cov w = Q, cov n = R; Φ = ``transition``, by default the
    double integrator [[I, hI], [0, I]] with h = ``period``), from the discrete algebraic
    Riccati equation (``pydrake.math.DiscreteAlgebraicRiccatiEquation`` on the dual problem:
    A = Φᵀ, B = Cᵀ = I). R must be positive definite."""
    from pydrake.math import DiscreteAlgebraicRiccatiEquation

    R, Q = np.asarray(R, dtype=float), np.asarray(Q, dtype=float)
    m = R.shape[0]
    n = m // 2
    if transition is None:
        phi = np.block([[np.eye(n), period * np.eye(n)], [np.zeros((n, n)), np.eye(n)]])
    else:
        phi = np.asarray(transition, dtype=float)
    P_minus = DiscreteAlgebraicRiccatiEquation(A=phi.T, B=np.eye(m), Q=Q, R=R)
    return np.linalg.solve(P_minus + R, P_minus).T, P_minus
