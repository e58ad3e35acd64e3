"""The linear analysis of the sampled control loop, every model of it in one place: the
feedback-linearised loop ÿ = v (eq. 38) sampled every control period h with a zero-order hold,
and what sits in it (the state low-pass of ``estimators.lowpass``, the encoders' joint-rate
filter of ``sensors.JointEncoders``, a measurement delay, a baseline law's joint servo).

Every function here takes the *control* period (``Scenario.controller.period``): that is the
hold the loop runs at, whatever the noise's own sample period. The checks before a run
(``config.checks`` for the gains alone, ``simulation.check_scenario`` for those that need the
robot) call these:

- :func:`lowpass_loop_analysis`: poles, phase margin, noise gains and tracking lag with the
  low-pass (or none); :func:`sampled_loop_is_stable`: the check for a cut-off and an integral
  gain;
- :func:`joint_rate_filter_is_stable`, :func:`smallest_stable_joint_rate_cutoff`: the same loop
  when only the joint rates are filtered, which the base's recoil can destabilise;
- :func:`joint_servo_spectral_radius`: a baseline's joint PD servo on the joints' inertia with
  the base free;
- :func:`delay_margin`: the largest measurement delay the decoupled loop takes.
"""

from __future__ import annotations

import math

import numpy as np
import numpy.typing as npt

from ffsat_drake.estimators.lowpass import lowpass_alpha
from ffsat_drake.util import check_number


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
    y and ẏ through ``estimators.lowpass.StateLowPassFilter`` (``cutoff = None``: no filter,
    f = y, g = ẏ).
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
    from scipy.linalg import solve_discrete_lyapunov  # here: ~0.5 s to import

    h = check_number("period", period, minimum=0.0, inclusive=False, unit=" s")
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


def _gain_matrices(*gains, size: int | None = None) -> list[np.ndarray]:
    """The gains as m x m matrices: a matrix as it is, a number or m numbers on the diagonal;
    m is ``size``, else the first dimension any gain has (3 if all are numbers)."""
    arrays = [np.asarray(k, dtype=float) for k in gains]
    n = size or max(sum((k.shape[:1] for k in arrays), ()), default=3)
    return [np.diag(np.broadcast_to(k, (n,))) if k.ndim < 2 else k for k in arrays]


def sampled_loop_is_stable(*, kp, kd, period: float, ki=0.0, cutoff: float | None = None) -> bool:
    """Whether the sampled, feedback-linearised loop with gains ``kp``, ``kd`` and ``ki`` (m x m
    SPD matrices, or anything ``np.broadcast_to`` makes diagonal; Ki >= 0) stays stable, the
    measured state through ``estimators.lowpass.StateLowPassFilter`` at ``cutoff`` (None:
    unfiltered): closed-loop eigenvalues inside the unit circle. Per tick k the controller
    reads the filtered e_f, ė_f and the integral z_k, applies v_k = -K_p e_f - K_d ė_f - K_i z_k
    over the period and sets z_(k+1) = z_k + h e_f (``InputOutputDecouplingController``'s
    sampled z). In continuous time, unfiltered, that is stable iff K_i < K_p K_d (Routh, per
    axis). Used by ``config.checks.validate``."""
    h = period
    a = 1.0 if cutoff is None else lowpass_alpha(cutoff, period)
    Kp, Kd, Ki = _gain_matrices(kp, kd, ki)
    n = Kp.shape[0]
    eye, zero = np.eye(n), np.zeros((n, n))
    # State [e_k, ė_k, f_(k-1), g_(k-1), z_k]: f, g the filter's held e and ė.
    filt = np.block([
        [a * eye, zero, (1 - a) * eye, zero, zero],
        [zero, a * eye, zero, (1 - a) * eye, zero],
    ])  # fmt: skip
    v_rows = -Kp @ filt[:n] - Kd @ filt[n:] - Ki @ np.block([[zero, zero, zero, zero, eye]])
    A = np.zeros((5 * n, 5 * n))
    A[: 2 * n, : 2 * n] = np.block([[eye, h * eye], [zero, eye]])
    A[:n] += 0.5 * h * h * v_rows
    A[n : 2 * n] += h * v_rows
    A[2 * n : 4 * n] = filt
    A[4 * n :] = np.block([[zero, zero, zero, zero, eye]]) + h * filt[:n]
    # An output without an integral gain (a zero column of Ki: ki = 0, or one of a vector's
    # entries): its z feeds nothing back, so its eigenvalue 1 is not a mode of the loop.
    keep = np.concatenate([np.arange(4 * n), 4 * n + np.flatnonzero(np.any(Ki != 0, axis=0))])
    A = A[np.ix_(keep, keep)]
    return bool(np.max(np.abs(np.linalg.eigvals(A))) < 1.0)


def joint_rate_filter_is_stable(*, cutoff: float, kp, kd, period: float, amplification) -> bool:
    """Whether the sampled, feedback-linearised loop stays stable when only the *joint* rates
    are differentiated encoder readings through a first-order filter at ``cutoff`` (Drake's
    DiscreteDerivative, then r_k = r_(k-1) + α (d_k - r_(k-1)): ``sensors.JointEncoders``'s
    ``velocity_cutoff``) while the base twist is true.

    Near a configuration, with zero momentum, q̇ = J*⁻¹ ẏ and the base twist is the recoil of
    the true joint rates, so the rate the controller forms is ẏ + J_m (q̇_est − q̇), i.e.

        ẏ_est = (I − G) ẏ + G r,   G = J_m J*⁻¹ (``amplification``, m x m),

    r the filtered difference of the outputs: the joints' lag is felt through the base's
    recoil multiplied by G (the same positive feedback as the state low-pass filter's
    ``joints_only``). Per tick k: d_k = (y_(k-1) − y_(k-2)) / h (the derivative's state, read at
    the tick), v_k = −K_p y_k − K_d ẏ_est, held over the period; stable iff the closed loop's
    eigenvalues lie inside the unit circle. ``cutoff`` 0 is the unfiltered difference."""
    h = check_number("period", period, minimum=0.0, inclusive=False, unit=" s")
    a = 1.0 if cutoff == 0 else lowpass_alpha(cutoff, h)
    G = np.atleast_2d(np.asarray(amplification, dtype=float))
    n = G.shape[0]
    Kp, Kd = _gain_matrices(kp, kd, size=n)
    eye, zero = np.eye(n), np.zeros((n, n))
    # State [y_k, ẏ_k, y_(k-1), y_(k-2), r_(k-1)].
    r = np.block([[zero, zero, a / h * eye, -a / h * eye, (1 - a) * eye]])
    v = -np.block([[Kp, zero, zero, zero, zero]]) - Kd @ (
        np.block([[zero, eye - G, zero, zero, zero]]) + G @ r
    )
    A = np.zeros((5 * n, 5 * n))
    A[:n] = np.block([[eye, h * eye, zero, zero, zero]]) + 0.5 * h * h * v
    A[n : 2 * n] = np.block([[zero, eye, zero, zero, zero]]) + h * v
    A[2 * n : 3 * n, :n] = eye
    A[3 * n : 4 * n, 2 * n : 3 * n] = eye
    A[4 * n :] = r
    return bool(np.max(np.abs(np.linalg.eigvals(A))) < 1.0)


def smallest_stable_joint_rate_cutoff(*, kp, kd, period: float, amplification) -> float | None:
    """The smallest ``cutoff`` [rad/s] that :func:`joint_rate_filter_is_stable` accepts, to 1 %
    (bisection on a log scale up to 100/period, where the filter is all but gone); None if even
    the unfiltered difference is unstable."""

    def stable(c):
        return joint_rate_filter_is_stable(
            cutoff=c, kp=kp, kd=kd, period=period, amplification=amplification
        )

    high = 100.0 / period
    if not stable(high):
        return None
    low = 1e-3 / period
    if stable(low):
        return low
    while high / low > 1.01:
        middle = math.sqrt(low * high)
        low, high = (low, middle) if stable(middle) else (middle, high)
    return high


def joint_servo_spectral_radius(
    *, inertia: np.ndarray, stiffness: np.ndarray, damping: np.ndarray, period: float
) -> float:
    """The spectral radius of a joint PD servo's sampled loop, linearised: H q̈ = −P q − D q̇
    (``inertia`` H, n x n; ``stiffness`` P, ``damping`` D, n x n) with the torque held over each
    ``period`` h. Stable iff it is below 1 (a neutral mode, a joint position the law leaves free,
    has 1 to rounding). The lightest mode of H sets the bound: a rate gain d needs d h / I < 2."""
    n, h = inertia.shape[0], period
    eye = np.eye(n)
    H_inv = np.linalg.inv(inertia)
    A = np.block([[eye, h * eye], [np.zeros((n, n)), eye]])
    A -= np.vstack([0.5 * h * h * H_inv, h * H_inv]) @ np.hstack([stiffness, damping])
    return float(np.abs(np.linalg.eigvals(A)).max())


def delay_margin(*, kp: npt.ArrayLike, kd: npt.ArrayLike, period: float) -> float:
    """The largest measurement delay [s] the decoupled loop takes, from its gains alone. Each
    output is ë = -K_d ė - K_p e seen through a delay τ, the loop L(s) = (K_d s + K_p) e^(-sτ)/s²:
    |L| = 1 at ω² = (K_d² + √(K_d⁴ + 4 K_p²)) / 2, where the phase margin is atan(K_d ω / K_p),
    so τ < atan(K_d ω / K_p) / ω; the controller's sample and hold of ``period`` uses half a
    period of that. ``kp``, ``kd``: numbers or the diagonals of diagonal gains (the smallest
    output's margin)."""
    kp, kd = np.broadcast_arrays(np.asarray(kp, dtype=float), np.asarray(kd, dtype=float))
    w = np.sqrt((kd**2 + np.sqrt(kd**4 + 4 * kp**2)) / 2)
    return float(np.min(np.arctan2(kd * w, kp) / w)) - period / 2


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "lowpass_loop_analysis",
    "sampled_loop_is_stable",
    "joint_rate_filter_is_stable",
    "smallest_stable_joint_rate_cutoff",
    "joint_servo_spectral_radius",
    "delay_margin",
]
