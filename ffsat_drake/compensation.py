"""Noise compensation in the measurement path: systems between the noisy joint measurements and
the controller's ``estimated_state`` (GitHub issue 9).

The paper (abstract, section 8) names the noisy joint measurements as what hurts the control
most, and evaluates no compensation. Two are here, selected per scenario by
``Scenario.compensation`` (``"none"``, the paper's setting and the default; ``"lowpass"``;
``"kalman"``) and inserted by ``simulation.build_diagram`` as the system named
``"compensation"``::

    plant.state ─► measurement_noise ─(measured_state)─► compensation ─(estimated_state)► controller
                                                           ▲                                    │
                                                           └───────────── actuation ────────────┘
                                                                         (kalman only)

- :class:`StateLowPassFilter` (``"lowpass"``): a first-order discrete low-pass filter on the
  measured state (the joint angles and rates, and the base state with them: filtering the joints
  alone destabilises the loop). It adds a pole inside the loop; :func:`lowpass_loop_analysis`
  gives the phase margin, the closed-loop poles, the noise gains and the tracking lag it causes.
- :class:`JointKalmanFilter` (``"kalman"``): a Kalman filter of the joint angles and rates that
  predicts the joint acceleration from the commanded torque through the known dynamics,
  M⁻¹(B u − C v), with covariances derived from the uniform noise bounds (variance a²/3).

The Kalman filter passes the base state (measured without noise in the paper's model, eq. 40)
through; the low-pass filter cannot (:class:`StateLowPassFilter`).

What they do (20 seeds per scenario, 30 s runs, ``docs/images/compensation.png``): with the
paper's gains the tracking loop crosses over at ≈ 50 rad/s, but its position loop
(Kp/Kd = 0.2 rad/s) passes the low-frequency part of the position noise into e, averaged over
its ~5 s memory. A filter of the sensors alone cannot remove noise below 0.2 rad/s without
delaying the signal too: the low-pass filter leaves the noise-induced error unchanged (to first
order, for any cut-off; measured x0.92-0.94 in scenarios 4-6) and adds a tracking lag ∝ 1/ω_c
(2.1e-4 m at 200 rad/s, which dominates every scenario: x1.5 in 4-6, x11-139 elsewhere), while it
smooths the commanded torque (x0.31). The Kalman filter adds what the sensors lack — the torque
is known, hence the acceleration — and has no lag; but with the motion known up to the initial
angles and rates, its error is that of a line fit through the samples so far, which beats the
loop's own averaging only slowly (steady state, scenario 4: 4.2e-5 rad against the loop's
~6.5e-5 rad; measured x0.86 in the tracking deviation of scenario 4, 95 % interval 0.69-1.07,
x0.92-1.12 elsewhere, worse in scenario 2; over the paper's 100 s, 6 seeds of scenario 4:
x0.375, 0.31-0.46). What it removes at once is the torque jitter: x4e-4 in scenario 4.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt
from pydrake.math import inv
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, DiscreteValues, EventStatus, LeafSystem, State

from ffsat_drake.plant import (
    joint_state_indices,
    joint_velocity_indices,
    make_satellite_plant,
)

if TYPE_CHECKING:  # scenarios imports this module for its names and defaults
    from ffsat_drake.scenarios import Scenario

COMPENSATIONS = ("none", "lowpass", "kalman")
"""The values of ``Scenario.compensation``: none (the paper), lowpass, kalman."""

DEFAULT_LOWPASS_CUTOFF = 200.0
"""ω_c [rad/s] of :class:`StateLowPassFilter`: 4·Kd for the paper's Kd = 50 1/s.

With both e and ė filtered, the loop's characteristic polynomial is (continuous approximation,
per axis) s³ + ω_c s² + ω_c Kd s + ω_c Kp ≈ (s + Kp/Kd)(s² + ω_c s + ω_c Kd): the slow pole
(−0.2 1/s) stays and the fast one (−49.8 1/s, which sets the loop's 50 rad/s bandwidth) becomes a
pair of damping ζ = √(ω_c / (4 Kd)). ω_c = 4 Kd is the smallest cut-off that keeps that pair
real (ζ = 1, no ringing): phase margin 76° (88° without the filter), closed-loop poles −0.2,
−96, −103, −200 1/s (sampled, 1 ms; :func:`lowpass_loop_analysis`). Stable for any
ω_c > Kp/Kd (Routh). Lower cut-offs smooth the torque more but lag more: ω_c = 2 Kd gives
ζ = 0.71 and a 65° margin, 20 rad/s rings at ζ = 0.2."""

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


def _is_real(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(
        value, (bool, np.bool_)
    )


def _check(name: str, value, *, minimum: float, inclusive: bool, unit: str) -> float:
    ok = _is_real(value) and math.isfinite(value)
    ok = ok and (value >= minimum if inclusive else value > minimum)
    if not ok:
        relation = ">=" if inclusive else ">"
        raise ValueError(
            f"{name} = {value!r}; expected a finite number {relation} {minimum:g}{unit}"
        )
    return float(value)


def _check_plant(plant) -> MultibodyPlant:
    if not isinstance(plant, MultibodyPlant):
        raise ValueError(f"plant = {plant!r}; expected a MultibodyPlant")
    if not plant.is_finalized():
        raise ValueError("plant is not finalised; call plant.Finalize() first")
    return plant


def lowpass_alpha(cutoff: float, period: float) -> float:
    """The smoothing factor α = 1 − exp(−ω_c h) of the first-order filter
    y_k = y_(k−1) + α (z_k − y_(k−1)): the exact zero-order-hold discretisation of
    τ ẏ = z − y with τ = 1/ω_c, so its step response is 1 − exp(−(k + 1) ω_c h) at sample k."""
    cutoff = _check("cutoff", cutoff, minimum=0.0, inclusive=False, unit=" rad/s")
    period = _check("period", period, minimum=0.0, inclusive=False, unit=" s")
    return -math.expm1(-cutoff * period)


class StateLowPassFilter(LeafSystem):
    """A first-order discrete low-pass filter on the measured state: the joint angles and rates
    and, with them, the base pose and twist.

    .. pydrake_system::

        name: StateLowPassFilter
        input_ports:
        - measured_state
        output_ports:
        - estimated_state

    Both ports have the plant's state size x = [q; v]. On every filtered entry the output at
    sample k is

        y_k = y_(k−1) + α (z_k − y_(k−1)),   α = 1 − exp(−ω_c h)   (:func:`lowpass_alpha`),

    time constant τ = 1/ω_c; the base quaternion of the output is renormalised. The discrete
    state holds y_(k−1) and is updated every ``period`` from t = h on; the output uses the
    current input z (direct feedthrough of the measurement, never of the torque: no algebraic
    loop), hence a sampled controller ticking with the filter reads y_k, with no extra sample of
    delay. An initialization event sets y_(−1) = z_0, the first measurement (no start-up
    transient).

    Why the base state is filtered too, although it is measured without noise (eq. 40): the
    controller forms ė = J(q) v − ẏ_d from one velocity vector, and in free flight the base
    twist and the joint rates are tied by momentum conservation (the base recoils against the
    arm). Lagging the joint rates but not the base twist makes the measured ẏ feel the recoil
    before the arm motion that causes it — a positive velocity feedback: with the joints alone
    filtered at 200 rad/s the loop diverges within 0.1 s (``joints_only=True``, kept to show
    it). Filtering the base twist as well is stable but, with the base pose unfiltered, lags
    twice as much as filtering everything alike, which is what the linear analysis
    (:func:`lowpass_loop_analysis`) describes: with the whole state filtered, the measured e is
    the filtered e (to first order), and the measured steady-window error of the noiseless loop
    matches the analysis' tracking lag within 2 %.

    The velocity is the filtered *measured* rate, not a derivative of the filtered angles: the
    measured rate's noise (δ1 = δ0/10 in Table 1) is far smaller than that of a derivative of
    the angles — a first-order "dirty derivative" at ω_c of white angle noise has a standard
    deviation ≈ ω_c σ_q ≈ 1.2 rad/s at ω_c = 200 rad/s, δ0 = 1e-2 rad, against
    σ_v = 5.8e-4 rad/s measured.

    See :data:`DEFAULT_LOWPASS_CUTOFF` for the choice of ω_c.
    """

    def __init__(
        self,
        *,
        plant: MultibodyPlant,
        cutoff: float = DEFAULT_LOWPASS_CUTOFF,
        period: float = 1e-3,
        joints_only: bool = False,
    ):
        """Args:
        plant: a finalised MultibodyPlant, the model whose state layout the ports take.
        cutoff: ω_c [rad/s] (finite, > 0).
        period: the sample period h [s] (finite, > 0): the noise and control period.
        joints_only: filter the joint angles and rates only, the base state passing through
            (unstable in the closed loop, see above; for tests and analysis).

        Raises:
            ValueError: an argument is out of range (the message names it and its value).
        """
        super().__init__()
        plant = _check_plant(plant)
        self._cutoff = _check("cutoff", cutoff, minimum=0.0, inclusive=False, unit=" rad/s")
        self._period = _check("period", period, minimum=0.0, inclusive=False, unit=" s")
        if not isinstance(joints_only, (bool, np.bool_)):
            raise ValueError(f"joints_only = {joints_only!r}; expected True or False")
        self._alpha = lowpass_alpha(self._cutoff, self._period)
        nx = plant.num_multibody_states()
        self._channels = joint_state_indices(plant) if joints_only else np.arange(nx)
        self._quaternions = [
            plant.get_body(index).floating_positions_start()
            for index in plant.GetFloatingBaseBodies()
            if plant.get_body(index).has_quaternion_dofs() and not joints_only
        ]
        self._measured_input = self.DeclareVectorInputPort("measured_state", nx)
        self._state_index = self.DeclareDiscreteState(len(self._channels))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update
        )
        self._estimated_output = self.DeclareVectorOutputPort(
            "estimated_state",
            nx,
            self._calc_estimated_state,
            prerequisites_of_calc={
                self.discrete_state_ticket(self._state_index),
                self._measured_input.ticket(),
            },
        )

    def get_measured_state_input_port(self):
        return self._measured_input

    def get_estimated_state_output_port(self):
        return self._estimated_output

    @property
    def cutoff(self) -> float:
        """ω_c [rad/s]."""
        return self._cutoff

    @property
    def period(self) -> float:
        """h [s]."""
        return self._period

    @property
    def alpha(self) -> float:
        """α = 1 − exp(−ω_c h)."""
        return self._alpha

    def _filtered(self, context: Context) -> np.ndarray:
        z = self._measured_input.Eval(context)[self._channels]
        y = context.get_discrete_state(self._state_index).value()
        return y + self._alpha * (z - y)

    def _initialize(self, context: Context, state: State) -> EventStatus:
        z = self._measured_input.Eval(context)[self._channels]
        state.get_mutable_discrete_state(self._state_index).set_value(z)
        return EventStatus.Succeeded()

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        discrete_state.set_value(self._state_index, self._filtered(context))

    def _calc_estimated_state(self, context: Context, output) -> None:
        x = self._measured_input.Eval(context).copy()
        x[self._channels] = self._filtered(context)
        for start in self._quaternions:
            x[start : start + 4] /= np.linalg.norm(x[start : start + 4])
        output.SetFromVector(x)


class JointKalmanFilter(LeafSystem):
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
        accel_std: float = DEFAULT_KALMAN_ACCEL_STD,
        period: float = 1e-3,
        torque: str = "held",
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

        Raises:
            ValueError: an argument is out of range (the message names it and its value).
        """
        super().__init__()
        plant = _check_plant(plant)
        if torque not in TORQUE_MODELS:
            raise ValueError(f"torque = {torque!r}; expected one of {', '.join(TORQUE_MODELS)}")
        self._torque = torque
        if plant.time_step() != 0.0:
            raise ValueError(
                f"plant has time_step = {plant.time_step()}; expected a continuous plant "
                "(time_step = 0) as the filter's model"
            )
        self._delta_q = _check("delta_q", delta_q, minimum=0.0, inclusive=True, unit=" rad")
        self._delta_v = _check("delta_v", delta_v, minimum=0.0, inclusive=True, unit=" rad/s")
        self._delta_u = _check("delta_u", delta_u, minimum=0.0, inclusive=True, unit=" N m")
        self._accel_std = _check(
            "accel_std", accel_std, minimum=0.0, inclusive=False, unit=" rad/s^2"
        )
        self._period = _check("period", period, minimum=0.0, inclusive=False, unit=" s")
        self._plant = plant
        self._plant_context = plant.CreateDefaultContext()  # scratch: set before every use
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
        nx = plant.num_multibody_states()
        nu = plant.num_actuators()

        # Discrete state: [x̂ (nx) | a_r (n) | u read at t_k (nu) | t_k (1) | P | P⁻ of the next
        # tick | its K], the three 2n x 2n matrices row-major.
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

        self._measured_input = self.DeclareVectorInputPort("measured_state", nx)
        self._actuation_input = self.DeclareVectorInputPort("actuation", nu)
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update
        )
        self._estimated_output = self.DeclareVectorOutputPort(
            "estimated_state",
            nx,
            self._calc_estimated_state,
            prerequisites_of_calc={
                self.discrete_state_ticket(self._state_index),
                self._measured_input.ticket(),
                self.time_ticket(),
            },
        )

    # Accessors.
    def get_measured_state_input_port(self):
        return self._measured_input

    def get_actuation_input_port(self):
        return self._actuation_input

    def get_estimated_state_output_port(self):
        return self._estimated_output

    @property
    def period(self) -> float:
        return self._period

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


def make_compensation(scenario: Scenario) -> LeafSystem | None:
    """The compensation system ``scenario.compensation`` names, built for the scenario's model,
    noise bounds and noise period, or None for ``"none"``. ValueError for an unknown name."""
    name = scenario.compensation
    if name == "none":
        return None
    plant = make_satellite_plant(model_file=scenario.model_file or None)
    if name == "lowpass":
        return StateLowPassFilter(
            plant=plant, cutoff=scenario.lowpass_cutoff, period=scenario.noise_period
        )
    if name == "kalman":
        return JointKalmanFilter(
            plant=plant,
            delta_q=scenario.delta_q,
            delta_v=scenario.delta_v,
            delta_u=scenario.delta_u,
            accel_std=scenario.kalman_accel_std,
            period=scenario.noise_period,
            torque="held" if scenario.controller == "sampled" else "linear",
        )
    raise ValueError(f"compensation = {name!r}; expected one of {', '.join(COMPENSATIONS)}")


# ---------------------------------------------------------------------------------------------
# The low-pass filter inside the loop: linear analysis.


def lowpass_loop_analysis(
    *,
    cutoff: float | None,
    kp: float = 10.0,
    kd: float = 50.0,
    period: float = 1e-3,
    omega: float = 0.03 * math.pi,
) -> dict:
    """The feedback-linearised loop ÿ = v (one axis, eq. 38) sampled every ``period`` with a
    zero-order hold, v_k = ÿ_d − Kd (g_k − ẏ_d) − Kp (f_k − y_d), where f_k, g_k are the measured
    y and ẏ through :class:`StateLowPassFilter` (``cutoff = None``: no filter, f = y, g = ẏ).
    Exact for the linear loop; for the satellite it holds to first order in the filter's lag
    (the map q → y is nearly linear over one time constant). Returns:

    - ``alpha``: the filter's α;
    - ``poles``: the closed-loop poles as continuous-time rates ln(λ)/h [1/s], sorted; stable
      iff all have a negative real part (``stable``);
    - ``crossover`` [rad/s], ``phase_margin`` [deg]: of the loop broken at v;
    - ``position_noise_gain``, ``rate_noise_gain``: the variance of e per unit variance of white
      noise on the measured y (resp. ẏ), one sample per period;
    - ``torque_position_noise_gain``, ``torque_rate_noise_gain``: the same for v (∝ the torque);
    - ``tracking_gain``: |e| / |y_d| for the sinusoid y_d = sin(ω t) (ω = ``omega``, the paper's
      circle): the lag's steady tracking error per metre of circle radius.
    """
    from scipy.linalg import solve_discrete_lyapunov

    h = _check("period", period, minimum=0.0, inclusive=False, unit=" s")
    a = 1.0 if cutoff is None else lowpass_alpha(cutoff, h)
    # State s_k = [y_k, ẏ_k, f_(k-1), g_(k-1)]; f_k = (1 - a) f_(k-1) + a (y_k + n_k).
    filt = np.array([[a, 0.0, 1.0 - a, 0.0], [0.0, a, 0.0, 1.0 - a]])
    v_row = -kp * filt[0] - kd * filt[1]
    hold = np.array([0.5 * h * h, h])
    A = np.zeros((4, 4))
    A[:2, :2] = [[1.0, h], [0.0, 1.0]]
    A[:2] += np.outer(hold, v_row)
    A[2:] = filt
    eigenvalues = np.linalg.eigvals(A).astype(complex)
    # Without a filter (α = 1) its two states are dead (eigenvalues 0: no pole).
    rates = np.log(eigenvalues[np.abs(eigenvalues) > 0]) / h
    poles = rates[np.argsort(rates.real)[::-1]]
    result = {"alpha": a, "poles": poles, "stable": bool(np.all(np.abs(eigenvalues) < 1))}
    for name, column, gain in (("position", 0, kp), ("rate", 1, kd)):
        noise = np.zeros(4)
        noise[:2] = hold * (-gain * a)
        noise[2 + column] = a
        S = solve_discrete_lyapunov(A, np.outer(noise, noise))
        result[f"{name}_noise_gain"] = float(S[0, 0])
        result[f"torque_{name}_noise_gain"] = float(v_row @ S @ v_row + (gain * a) ** 2)
    z = np.exp(1j * omega * h)
    forcing = np.zeros(4, dtype=complex)
    forcing[:2] = hold * (-omega * omega + kd * 1j * omega + kp)
    s = np.linalg.solve(z * np.eye(4) - A, forcing)
    result["tracking_gain"] = float(abs(s[0] - 1.0))
    # The loop broken at v: L = (Kp P_y + Kd P_ẏ) F, P the ZOH double integrator.
    w = np.logspace(-2, math.log10(0.999 * math.pi / h), 20000)
    zw = np.exp(1j * w * h)
    loop = (kp * 0.5 * h * h * (zw + 1) / (zw - 1) ** 2 + kd * h / (zw - 1)) * (
        a * zw / (zw - (1 - a))
    )
    i = int(np.argmin(np.abs(np.log(np.abs(loop)))))
    result["crossover"] = float(w[i])
    result["phase_margin"] = float(180.0 + np.degrees(np.angle(loop[i])))
    return result


def lowpass_is_stable(*, cutoff: float, kp, kd, period: float) -> bool:
    """Whether the sampled, feedback-linearised loop with gains ``kp``, ``kd`` (3x3 SPD
    matrices, or anything ``np.broadcast_to`` makes diagonal) stays stable with
    :class:`StateLowPassFilter` at ``cutoff`` (closed-loop eigenvalues inside the unit
    circle). Used by ``scenarios.validate``."""
    a = lowpass_alpha(cutoff, period)
    h = period
    Kp, Kd = (np.asarray(k, dtype=float) for k in (kp, kd))
    Kp = np.diag(np.broadcast_to(Kp, (3,))) if Kp.ndim < 2 else Kp
    Kd = np.diag(np.broadcast_to(Kd, (3,))) if Kd.ndim < 2 else Kd
    eye, zero = np.eye(3), np.zeros((3, 3))
    filt = np.block([[a * eye, zero, (1 - a) * eye, zero], [zero, a * eye, zero, (1 - a) * eye]])
    v_rows = -Kp @ filt[:3] - Kd @ filt[3:]
    A = np.zeros((12, 12))
    A[:6, :6] = np.block([[eye, h * eye], [zero, eye]])
    A[:3] += 0.5 * h * h * v_rows
    A[3:6] += h * v_rows
    A[6:] = filt
    return bool(np.max(np.abs(np.linalg.eigvals(A))) < 1.0)


# ---------------------------------------------------------------------------------------------
# Comparing the approaches over seeded runs (issue 9).


def run_record(results: Mapping[str, np.ndarray]) -> dict:
    """The parts of one run's results (``simulation.simulate``, or a saved ``.npz``) that a
    comparison needs: scenario id, seed, compensation, noise bounds, steady fraction (from
    ``meta``), t, e, u_cmd."""
    s = json.loads(str(results["meta"]))["scenario"]
    return {
        "scenario": s["id"],
        "seed": s["seed"],
        "compensation": s.get("compensation", "none"),
        "delta": (s["delta_q"], s["delta_v"], s["delta_u"]),
        "steady_fraction": s["steady_fraction"],
        "t": results["t"],
        "e": results["e"],
        "u_cmd": results["u_cmd"],
    }


def saved_runs(folder: str | Path) -> list[dict]:
    """:func:`run_record` of every run saved by ``python -m ffsat_drake.sweep --save-runs`` in
    ``folder`` (its ``runs/`` subfolder)."""
    from ffsat_drake.run import load_results

    paths = sorted((Path(folder) / "runs").glob("scenario_*.npz"))
    return [run_record(load_results(path)) for path in paths]


def _steady_rms(run: dict, reference: dict, key: str) -> float:
    if run["t"].shape != reference["t"].shape or not np.allclose(run["t"], reference["t"]):
        raise ValueError(
            f"scenario {run['scenario']} seed {run['seed']} ({run['compensation']}) was logged "
            "at other times than its reference: use the same duration and log period"
        )
    steady = reference["t"] >= reference["steady_fraction"] * reference["t"][-1]
    d = (run[key] - reference[key])[steady]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def compare(runs: Iterable[dict], references: Mapping[str, dict]) -> list[dict]:
    """Per scenario and compensation, over the seeds (:func:`run_record` values):

    - ``deviation``: RMS over the steady window of e − e_ref, e_ref the noiseless run without
      compensation (``references["none"]``): the noise's effect plus the compensation's own
      distortion (lag), without the start-up transient every run shares;
    - ``noise_part``: the same against the noiseless run with the same compensation
      (``references[name]``): the noise's effect alone;
    - ``torque``: RMS of u_cmd − u_cmd of that same-compensation reference: the noise in the
      commanded torque (actuator chatter);
    - for each, the geometric mean over the seeds (``*_gmean``) and, against ``"none"`` on the
      same seeds (same noise streams: the compensations are not random), the geometric mean of
      the per-seed ratios with its Student-t 95 % interval (``*_ratio``, ``*_ratio_low``,
      ``*_ratio_high``).

    Rows sorted by scenario, then in the order of COMPENSATIONS."""
    from ffsat_drake import statistics

    values: dict[tuple[int, str], dict[int, dict]] = {}
    delta = {}
    for run in runs:
        name = run["compensation"]
        values.setdefault((run["scenario"], name), {})[run["seed"]] = {
            "deviation": _steady_rms(run, references["none"], "e"),
            "noise_part": _steady_rms(run, references[name], "e"),
            "torque": _steady_rms(run, references[name], "u_cmd"),
        }
        delta[run["scenario"]] = run["delta"]
    rows = []
    order = {name: i for i, name in enumerate(COMPENSATIONS)}
    for scenario, name in sorted(values, key=lambda k: (k[0], order.get(k[1], 99))):
        by_seed = values[(scenario, name)]
        baseline = values.get((scenario, "none"), {})
        row = {"scenario": scenario, "compensation": name, "seeds": len(by_seed)}
        row["delta_q"], row["delta_v"], row["delta_u"] = delta[scenario]
        for metric in ("deviation", "noise_part", "torque"):
            row[f"{metric}_gmean"] = statistics.geometric_mean(
                [v[metric] for v in by_seed.values()]
            )
            common = [seed for seed in by_seed if seed in baseline]
            logs = [
                math.log(by_seed[seed][metric] / baseline[seed][metric])
                for seed in common
                if by_seed[seed][metric] > 0 and baseline[seed][metric] > 0
            ]
            d = statistics.describe(logs)
            row[f"{metric}_ratio"] = math.exp(d["mean"]) if logs else math.nan
            row[f"{metric}_ratio_low"] = math.exp(d["ci_low"]) if len(logs) > 1 else math.nan
            row[f"{metric}_ratio_high"] = math.exp(d["ci_high"]) if len(logs) > 1 else math.nan
        rows.append(row)
    return rows


def comparison_markdown(rows: Iterable[dict]) -> str:
    """The :func:`compare` rows as a Markdown table: per scenario and compensation, the
    geometric means of the deviation, its noise part and the torque noise, with the ratios to
    no compensation (95 % interval, paired over the seeds)."""

    def ratio(row, metric):
        r = row[f"{metric}_ratio"]
        if row["compensation"] == "none" or not math.isfinite(r):
            return "–"
        low, high = row[f"{metric}_ratio_low"], row[f"{metric}_ratio_high"]
        interval = f" ({low:.3g}–{high:.3g})" if math.isfinite(low) else ""
        return f"{r:.3g}{interval}"

    lines = [
        "| scenario | δ0, δ1, δu | compensation | seeds | deviation [m] | × none | noise part [m] "
        "| × none | torque noise [N·m] | × none |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['scenario']} | {r['delta_q']:g}, {r['delta_v']:g}, {r['delta_u']:g} "
            f"| {r['compensation']} | {r['seeds']} | {r['deviation_gmean']:.2e} "
            f"| {ratio(r, 'deviation')} | {r['noise_part_gmean']:.2e} | {ratio(r, 'noise_part')} "
            f"| {r['torque_gmean']:.2e} | {ratio(r, 'torque')} |"
        )
    return "\n".join(lines)


def plot_comparison(rows: Iterable[dict], path: str | Path, *, title: str = "") -> Path:
    """Bars of the :func:`compare` rows per scenario and compensation (geometric means, log
    scale): the steady-window deviation from the ideal noiseless run (left) and the noise in
    the commanded torque (right). Saved as PNG at ``path``."""
    from matplotlib.figure import Figure

    rows = list(rows)
    scenarios = sorted({r["scenario"] for r in rows})
    names = [n for n in COMPENSATIONS if any(r["compensation"] == n for r in rows)]
    fig = Figure(figsize=(12, 4.5))
    axes = fig.subplots(1, 2)
    width = 0.8 / max(len(names), 1)
    for ax, metric, label in (
        (axes[0], "deviation", "steady RMS |e − e_noiseless| [m]"),
        (axes[1], "torque", "steady RMS |u_cmd − u_cmd,noiseless| [N·m]"),
    ):
        for j, name in enumerate(names):
            by_id = {r["scenario"]: r for r in rows if r["compensation"] == name}
            x = [i + (j - (len(names) - 1) / 2) * width for i in range(len(scenarios))]
            heights = [by_id[s][f"{metric}_gmean"] if s in by_id else np.nan for s in scenarios]
            ax.bar(x, heights, width, label=name)
        ax.set_xticks(range(len(scenarios)), [str(s) for s in scenarios])
        ax.set_yscale("log")
        ax.set(xlabel="scenario (Table 1)", ylabel=label)
        ax.grid(True, which="both", axis="y", alpha=0.3)
    axes[0].legend(title="compensation")
    seeds = sorted({r["seeds"] for r in rows})
    fig.suptitle(title or f"Noise compensation, geometric means over {seeds[-1]} seed(s)")
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=120)
    return path
