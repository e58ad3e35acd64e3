"""A first-order low-pass filter on the measured state. It adds a pole inside the loop; the
loop's analysis with it (phase margin, poles, noise gains, tracking lag, the stability check the
configuration uses) is ``loop_analysis``'s.
"""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, DiscreteValues, EventStatus, State

from ffsat_drake.estimators.base import Estimator
from ffsat_drake.plant import joint_state_indices
from ffsat_drake.util import check_number

DEFAULT_LOWPASS_CUTOFF = 200.0
"""ω_c [rad/s] of :class:`StateLowPassFilter`: 4·Kd for the paper's Kd = 50 1/s.

With both e and ė filtered, the loop's characteristic polynomial is (continuous approximation,
per axis) s³ + ω_c s² + ω_c Kd s + ω_c Kp ≈ (s + Kp/Kd)(s² + ω_c s + ω_c Kd): the slow pole
(−0.2 1/s) stays and the fast one (−49.8 1/s, which sets the loop's 50 rad/s bandwidth) becomes a
pair of damping ζ = √(ω_c / (4 Kd)). ω_c = 4 Kd is the smallest cut-off that keeps that pair
real (ζ = 1, no ringing): phase margin 76° (88° without the filter), closed-loop poles −0.2,
−96, −103, −200 1/s (sampled, 1 ms; ``loop_analysis.lowpass_loop_analysis``). Stable for any
ω_c > Kp/Kd (Routh). Lower cut-offs smooth the torque more but lag more: ω_c = 2 Kd gives
ζ = 0.71 and a 65° margin, 20 rad/s rings at ζ = 0.2."""


def lowpass_alpha(cutoff: float, period: float) -> float:
    """The smoothing factor α = 1 − exp(−ω_c h) of the first-order filter
    y_k = y_(k−1) + α (z_k − y_(k−1)): the exact zero-order-hold discretisation of
    τ ẏ = z − y with τ = 1/ω_c, so its step response is 1 − exp(−(k + 1) ω_c h) at sample k."""
    cutoff = check_number("cutoff", cutoff, minimum=0.0, inclusive=False, unit=" rad/s")
    period = check_number("period", period, minimum=0.0, inclusive=False, unit=" s")
    return -math.expm1(-cutoff * period)


class StateLowPassFilter(Estimator):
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
    (``loop_analysis.lowpass_loop_analysis``) describes: with the whole state filtered, the
    measured e is the filtered e (to first order), and the measured steady-window error of the
    noiseless loop matches the analysis' tracking lag within 2 %.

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
        cutoff: float,
        period: float,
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
        super().__init__(plant=plant, period=period)
        self._cutoff = check_number("cutoff", cutoff, minimum=0.0, inclusive=False, unit=" rad/s")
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
        self._state_index = self.DeclareDiscreteState(len(self._channels))
        self.DeclareInitializationUnrestrictedUpdateEvent(self._initialize)
        self.DeclarePeriodicDiscreteUpdateEvent(
            period_sec=self._period, offset_sec=0.0, update=self._update
        )
        self._declare_estimated_state(
            self._calc_estimated_state, {self.discrete_state_ticket(self._state_index)}
        )

    @property
    def cutoff(self) -> float:
        """ω_c [rad/s]."""
        return self._cutoff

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
