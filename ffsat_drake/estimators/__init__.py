"""Estimators: systems between the noisy measurement and the controller's ``estimated_state``
(systems layer, ``docs/architecture.md``).

The paper (abstract, section 8) names the noisy joint measurements as what hurts the control
most, and evaluates no compensation. Two are here, selected per scenario by
``Scenario.compensation`` (``!NoCompensation``, the paper's setting and the default;
``!LowPass``; ``!Kalman``) and inserted by ``simulation.build_diagram`` as the system named
``"compensation"``::

    plant.state ─► measurement_noise ─► [base_sensor] ─► [measurement_delay]
        ─(measured_state)─► compensation ─(estimated_state)─► controller
                              ▲                                  │
                              └──────────── actuation ───────────┘
                                           (kalman only)

(``parts.add_compensation``; ``[...]``: when the scenario has them.)

- :class:`StateLowPassFilter` (``lowpass``): a first-order discrete low-pass filter on the
  measured state (the joint angles and rates, and the base state with them: filtering the joints
  alone destabilises the loop). It adds a pole inside the loop;
  ``loop_analysis.lowpass_loop_analysis`` gives the phase margin, the closed-loop poles, the
  noise gains and the tracking lag it causes.
- :class:`JointKalmanFilter` (``kalman``): a Kalman filter of the joint angles and rates that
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

from ffsat_drake.estimators.kalman import (
    DEFAULT_KALMAN_ACCEL_STD,
    JACOBIAN_TICKS,
    TORQUE_MODELS,
    JointKalmanFilter,
    steady_state_gain,
)
from ffsat_drake.estimators.lowpass import (
    DEFAULT_LOWPASS_CUTOFF,
    StateLowPassFilter,
    lowpass_alpha,
)

__all__ = [
    "DEFAULT_KALMAN_ACCEL_STD",
    "DEFAULT_LOWPASS_CUTOFF",
    "JACOBIAN_TICKS",
    "TORQUE_MODELS",
    "JointKalmanFilter",
    "StateLowPassFilter",
    "lowpass_alpha",
    "steady_state_gain",
]
