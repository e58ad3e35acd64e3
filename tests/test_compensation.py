"""Noise compensation in the measurement path (issue 9): the low-pass filter against its closed
form and its linear loop analysis, the Kalman filter against the Riccati equation and, without
noise, against the controller's closed-form error dynamics; the seeded effect on scenario 4;
the wiring (no algebraic loop, pass-through of exact sensors) and bad input."""

import dataclasses
import math

import numpy as np
import pytest
from law_helpers import paper_controller
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from ffsat_drake import run as R
from ffsat_drake import simulation
from ffsat_drake import sweep as W
from ffsat_drake.analysis.metrics import summarize
from ffsat_drake.builders import make_compensation
from ffsat_drake.campaigns.plan import Campaign, plan
from ffsat_drake.config import (
    COMPENSATIONS,
    ConfigError,
    Kalman,
    LowPass,
    NoCompensation,
    load_scenarios,
    validate,
    with_changes,
)
from ffsat_drake.estimators import (
    DEFAULT_LOWPASS_CUTOFF,
    JointKalmanFilter,
    StateLowPassFilter,
    lowpass_alpha,
    steady_state_gain,
)
from ffsat_drake.extras.notebook import noise_induced_error, run_variants
from ffsat_drake.loop_analysis import lowpass_loop_analysis, sampled_loop_is_stable
from ffsat_drake.parts import PARTS, add_compensation
from ffsat_drake.plant import (
    JOINT_NAMES,
    add_satellite,
    end_effector_frame,
    joint_state_indices,
    make_satellite_plant,
)
from ffsat_drake.results import load_results, scenario_of
from ffsat_drake.trajectory import CircleTrajectorySource

H = 1e-3  # the noise and control period
KP, KD = 10.0, 50.0
SCENARIO_4 = dict(delta_q=1e-2, delta_v=1e-3, delta_u=0.0)  # Table 1
#: The Kalman filter's other settings, from the dataclass's defaults (sampled law: torque held).
KALMAN = dict(accel_std=Kalman().accel_std, period=H, torque="held")


# ---------------------------------------------------------------------------------------------
# The low-pass filter
# ---------------------------------------------------------------------------------------------


def _default_state(plant):
    return plant.GetPositionsAndVelocities(plant.CreateDefaultContext())


@pytest.mark.parametrize("joints_only", [False, True])
def test_lowpass_step_response_is_the_first_order_closed_form(joints_only):
    """A unit step on every entry but the base quaternion, applied right after the
    initialization (which sets the filter to the first measurement): the output at t = k h is
    x0 + (1 − exp(−ω_c (k + 1) h)) Δ — the first-order response with τ = 1/ω_c sampled, the
    current sample included — to rounding (1e-12), crossing 1 − 1/e at (k + 1) h = τ; the
    quaternion stays the identity; with ``joints_only`` the base entries pass through."""
    plant = make_satellite_plant()
    lowpass = StateLowPassFilter(
        plant=plant, cutoff=DEFAULT_LOWPASS_CUTOFF, period=H, joints_only=joints_only
    )
    assert lowpass.alpha == pytest.approx(1 - math.exp(-0.2), rel=1e-15)
    x0 = _default_state(plant)
    step = np.ones_like(x0)
    step[:4] = 0.0  # the base quaternion (identity) does not move
    simulator = Simulator(lowpass)
    context = simulator.get_mutable_context()
    port = lowpass.get_measured_state_input_port()
    port.FixValue(context, x0)
    simulator.Initialize()
    port.FixValue(context, x0 + step)
    filtered = joint_state_indices(plant) if joints_only else np.arange(4, len(x0))
    passed = np.setdiff1d(np.arange(4, len(x0)), filtered)
    tau = 1.0 / DEFAULT_LOWPASS_CUTOFF
    response = []
    for k in range(int(5 * tau / H)):
        if k:  # to the tick k h, before its update (AdvanceTo(0) would run the one at 0)
            simulator.AdvanceTo(k * H)
        y = lowpass.get_estimated_state_output_port().Eval(context)
        expected = 1.0 - math.exp(-DEFAULT_LOWPASS_CUTOFF * (k + 1) * H)
        np.testing.assert_allclose(y[filtered] - x0[filtered], expected, rtol=0, atol=5e-15)
        np.testing.assert_array_equal(y[passed], (x0 + step)[passed])
        np.testing.assert_array_equal(y[:4], x0[:4])
        response.append(expected)
    k_tau = round(tau / H) - 1  # (k + 1) h = τ
    assert response[k_tau] == pytest.approx(1 - math.exp(-1), abs=2e-15)
    assert response[k_tau - 1] < 1 - math.exp(-1)


def test_lowpass_cutoff_design():
    """The design of DEFAULT_LOWPASS_CUTOFF (ω_c = 4 Kd = 200 rad/s), from the sampled linear
    loop (``lowpass_loop_analysis``): the fast pair of s³ + ω_c s² + ω_c Kd s + ω_c Kp is real
    (ζ = 1 in the continuous approximation; sampled: −96 and −103 1/s), the slow pole stays at
    −0.2008 1/s, the phase margin drops from 88° to 76° (the lag atan(50/200) = 14° at the 50 rad/s
    crossover, minus the shift of the crossover); the noise reaching e is unchanged (±1 %), the
    noise reaching the torque falls to α/(2 − α) = 0.0997 of its variance (the filter's own
    ratio, ±5 % for the loop), and the circle is tracked with a lag of r·0.00043 m. Halving the
    cut-off gives ζ = 0.71 (complex pair); below Kp/Kd (Routh) the loop is unstable."""
    none = lowpass_loop_analysis(cutoff=None)
    chosen = lowpass_loop_analysis(cutoff=DEFAULT_LOWPASS_CUTOFF)
    assert none["stable"] and chosen["stable"]
    assert none["phase_margin"] == pytest.approx(88.3, abs=0.2)
    assert chosen["phase_margin"] == pytest.approx(76.1, abs=0.2)
    poles = chosen["poles"]
    # simple real eigenvalues come out exactly real (measured 0); 1e-11 is ~200 ulp of |λ| <= 200
    assert np.all(np.abs(poles.imag) < 1e-11), poles
    np.testing.assert_allclose(
        np.sort(poles.real)[::-1], [-0.2008, -96.47, -103.33, -200.0], rtol=1e-3
    )
    for name in ("position", "rate"):
        assert chosen[f"{name}_noise_gain"] / none[f"{name}_noise_gain"] == pytest.approx(
            1, abs=0.01
        )
        alpha = chosen["alpha"]
        ratio = chosen[f"torque_{name}_noise_gain"] / none[f"torque_{name}_noise_gain"]
        assert ratio == pytest.approx(alpha / (2 - alpha), rel=0.05)
    assert 0.5 * chosen["tracking_gain"] == pytest.approx(2.13e-4, rel=2e-3)
    assert none["tracking_gain"] < 1e-6
    half = lowpass_loop_analysis(cutoff=DEFAULT_LOWPASS_CUTOFF / 2)
    fast = half["poles"][np.abs(half["poles"].imag) > 1]
    assert len(fast) == 2 and -fast[0].real / abs(fast[0]) == pytest.approx(0.707, abs=1e-3)
    assert not sampled_loop_is_stable(cutoff=0.1, kp=KP, kd=KD, period=H)
    assert sampled_loop_is_stable(cutoff=1.0, kp=KP, kd=KD, period=H)
    assert sampled_loop_is_stable(
        cutoff=DEFAULT_LOWPASS_CUTOFF, kp=[5.0, 10.0, 20.0], kd=KD, period=H
    )


def _noiseless(scenario, duration):
    return with_changes(scenario, duration=duration, noise_scale=0.0)


@pytest.mark.slow
def test_lowpass_lag_in_the_closed_loop_matches_the_analysis(paper, tmp_path):
    """Without noise, the only effect of the filter is its lag: the RMS deviation from the
    unfiltered run over the steady window (t >= 12 s of 20 s) equals the analysis' tracking lag
    r·|e/y_d| = 2.13e-4 m within 3 % (measured 30 s runs: 2.128e-4 m); the lag of the linear
    analysis holds because the whole measured state is filtered alike."""
    base = _noiseless(paper[0], 20.0)
    lowpass = dataclasses.replace(base, compensation=LowPass())
    runs = run_variants(
        {"none": base, "lowpass": lowpass},
        out=tmp_path,
        jobs=2,
        progress=lambda _: None,
    )
    lag = noise_induced_error(runs, reference="none")["lowpass"]
    cutoff = lowpass.compensation.cutoff
    assert cutoff == DEFAULT_LOWPASS_CUTOFF
    radius = base.robot.end_effectors[0].trajectory.radius
    expected = radius * lowpass_loop_analysis(cutoff=cutoff)["tracking_gain"]
    assert lag == pytest.approx(expected, rel=0.03)


def test_joint_only_lowpass_destabilises_the_loop(paper):
    """Why the base state is filtered too: lagging the joint rates but not the base twist (which
    recoils against the arm, momentum conservation) is a positive velocity feedback. The joint
    rates of the paper's start-up stay below 0.3 rad/s with the whole state filtered and exceed
    5 rad/s within 0.15 s with the joints alone filtered."""
    scenario = dataclasses.replace(paper[0], duration=0.15, compensation=LowPass())

    def joints_only(scenario, *, builder, wiring):  # the compensation part, joints alone
        lowpass = StateLowPassFilter(
            plant=make_satellite_plant(),
            cutoff=DEFAULT_LOWPASS_CUTOFF,
            period=1e-3,
            joints_only=True,
        )
        lowpass = builder.AddNamedSystem("compensation", lowpass)
        builder.Connect(wiring.measured_state, lowpass.GetInputPort("measured_state"))
        wiring.measured_state = lowpass.GetOutputPort("estimated_state")

    def peak_rate(parts=PARTS):
        v = simulation.simulate(scenario, parts=parts)["v"][:, 6:]
        return np.abs(v).max()

    assert peak_rate() < 0.3
    assert peak_rate([joints_only if p is add_compensation else p for p in PARTS]) > 5.0


# ---------------------------------------------------------------------------------------------
# The Kalman filter
# ---------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_kalman_covariances_and_steady_gain_match_the_riccati_equation():
    """R = diag(δ0²/3, δ1²/3) (variance of U[−a, a]). With the arm at rest in a fixed
    configuration Q and the linearisation Φ are constant; the filter's gain after 1000 of its
    own discrete updates equals the Riccati recursion P⁻ = Φ P Φᵀ + Q, K = P⁻ (P⁻ + R)⁻¹,
    P = (I − K) P⁻ from P_0 = R (1e-10 relative), and that recursion converges to the steady
    state of the discrete algebraic Riccati equation (pydrake's, on the dual problem) to 1e-9
    relative within 1e5 ticks (measured 7e-12). Scenario 6's bounds (torque noise) with
    σ_m = 1e-3: the default σ_m = 1e-5 without torque noise needs ~4e5 ticks."""
    plant = make_satellite_plant()
    kalman = JointKalmanFilter(
        plant=plant, delta_q=1e-2, delta_v=1e-3, delta_u=1e-2, **{**KALMAN, "accel_std": 1e-3}
    )
    R = kalman.measurement_covariance
    np.testing.assert_allclose(np.diag(R), [1e-4 / 3] * 3 + [1e-6 / 3] * 3, rtol=1e-15)
    x = _default_state(plant)
    x[7:10] = [0.6, -1.0, -0.3]
    simulator = Simulator(kalman)
    context = simulator.get_mutable_context()
    kalman.get_measured_state_input_port().FixValue(context, x)
    kalman.get_actuation_input_port().FixValue(context, np.zeros(3))
    simulator.Initialize()
    np.testing.assert_array_equal(kalman.estimate_covariance(context), R)
    ticks = 1000
    simulator.AdvanceTo(ticks * H + H / 2)  # the updates at h, ..., 1000 h
    _, G_r = kalman.dynamics(x, np.zeros(3))
    Q = kalman.process_covariance(G_r)
    phi = kalman.transition(H, kalman.jacobian(x, np.zeros(3)))
    P = R.copy()
    for k in range(1, 100001):
        P_minus = phi @ P @ phi.T + Q
        K = np.linalg.solve(P_minus + R, P_minus).T
        if k == ticks + 1:  # the gain the filter holds for its next tick
            np.testing.assert_allclose(kalman.gain(context), K, rtol=0, atol=1e-10 * abs(K).max())
        P = P_minus - K @ P_minus
        P = 0.5 * (P + P.T)
    K_dare, _ = steady_state_gain(R=R, Q=Q, period=H, transition=phi)
    np.testing.assert_allclose(K, K_dare, rtol=0, atol=1e-9 * np.abs(K_dare).max())


def _kalman_closed_loop(*, kalman: bool, duration: float, offset: float = 0.0):
    """Plant (joints at (0.2, -1.3, 0.4), |e(0)| = 1.7 m, as in test_io_decoupling) ->
    [JointKalmanFilter designed for scenario 4's bounds, fed the EXACT state] -> sampled
    controller; returns t, the true e and ė, the true state and the filter's output (1 ms)."""
    builder = DiagramBuilder()
    plant, _ = add_satellite(builder)
    for name, angle in zip(JOINT_NAMES, (0.2, -1.3, 0.4), strict=True):
        plant.GetJointByName(name).set_default_angle(angle)
    controller = builder.AddSystem(paper_controller(plant=make_satellite_plant(), mode="sampled"))
    circle = builder.AddSystem(
        CircleTrajectorySource(
            radius=0.5, omega=0.03 * math.pi, center=[2.3, 0.1, 0.0], normal=[0.0, 0.0, 1.0]
        )
    )
    builder.Connect(circle.get_output_port(), controller.GetInputPort("desired_trajectory"))
    estimate = plant.get_state_output_port()
    if kalman:
        kf = builder.AddSystem(
            JointKalmanFilter(plant=make_satellite_plant(), **SCENARIO_4, **KALMAN)
        )
        builder.Connect(estimate, kf.GetInputPort("measured_state"))
        builder.Connect(controller.GetOutputPort("actuation"), kf.GetInputPort("actuation"))
        estimate = kf.GetOutputPort("estimated_state")
    builder.Connect(estimate, controller.GetInputPort("estimated_state"))
    builder.Connect(controller.GetOutputPort("actuation"), plant.get_actuation_input_port())
    state_log = LogVectorOutput(plant.get_state_output_port(), builder, H)
    estimate_log = LogVectorOutput(estimate, builder, H)
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(
        SimulatorConfig(
            integration_scheme="runge_kutta3",
            accuracy=1e-6,
            max_step_size=0.1,
            use_error_control=True,
        ),
        simulator,
    )
    simulator.Initialize()
    root = simulator.get_context()
    if offset:  # an initial estimation error on the joint angles
        kf_context = kf.GetMyMutableContextFromRoot(root)
        s = kf_context.get_discrete_state(0).value().copy()
        s[joint_state_indices(plant)[:3]] += offset
        kf_context.SetDiscreteState(0, s)
    simulator.AdvanceTo(duration)
    t = state_log.FindLog(root).sample_times()
    X = state_log.FindLog(root).data().T
    context = plant.CreateDefaultContext()
    frame_E, frame_W = end_effector_frame(plant), plant.world_frame()
    desired = circle.evaluate(t)
    e, e_dot = np.empty((len(t), 3)), np.empty((len(t), 3))
    for k, x in enumerate(X):
        plant.SetPositionsAndVelocities(context, x)
        J = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, frame_E, np.zeros(3), frame_W, frame_W
        )
        e[k] = frame_E.CalcPoseInWorld(context).translation() - desired[k, :3]
        e_dot[k] = J @ x[10:] - desired[k, 3:6]
    return t, e, e_dot, X, estimate_log.FindLog(root).data().T


def _closed_form(e0, e_dot0, t):
    """e(t) of ë + Kd ė + Kp e = 0 (as in test_io_decoupling)."""
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-KP * np.eye(3), -KD * np.eye(3)]])
    lam, V = np.linalg.eig(A)
    c = np.linalg.solve(V, np.concatenate([e0, e_dot0]))
    return np.real((V[:3] * c) @ np.exp(np.outer(lam, t))).T


@pytest.mark.slow
def test_kalman_without_noise_tracks_the_state_and_keeps_the_error_dynamics():
    """Exact measurements, a filter designed for scenario 4's noise (so it leans on its model):
    the estimate stays on the true state and the loop keeps the controller's error dynamics.

    Tolerances (5 s from |e(0)| = 1.7 m, sampled 1 ms controller):
    - e against the closed form of ë + Kd ė + Kp e = 0: 2e-4 m. The sampled loop without the
      filter is off by up to 1.9e-4 m (the zero-order hold's O(h) effect, derived in
      test_io_decoupling); measured with the filter 1.4e-4 m.
    - e against the same loop without the filter: 1e-4 m. The filter's output predicts the
      present state with the last tick's acceleration, the controller's next torque being
      unknown: an O(h) velocity error while the torque changes fast. Measured 5.2e-5 m.
    - the estimate after 1 s: 1e-6 rad, 1e-6 rad/s (measured 1.9e-7 rad, 2.9e-7 rad/s; the
      first-order held-acceleration predictor, before the midpoint rule, drifted to 1e-4).
    """
    t, e, e_dot, X, estimate = _kalman_closed_loop(kalman=True, duration=5.0)
    _, e_none, _, _, _ = _kalman_closed_loop(kalman=False, duration=5.0)
    assert np.linalg.norm(e[0]) > 1.0
    exact = _closed_form(e[0], e_dot[0], t)
    assert np.linalg.norm(e - exact, axis=1).max() < 2e-4
    assert np.linalg.norm(e - e_none, axis=1).max() < 1e-4
    joints = joint_state_indices(make_satellite_plant())
    error = np.abs(estimate - X)[t >= 1.0][:, joints]
    assert error[:, :3].max() < 1e-6 and error[:, 3:].max() < 1e-6


@pytest.mark.slow  # 4-5 s: keeps the fast set near 90 s
def test_kalman_converges_from_an_initial_error():
    """An error δ = 1e-3 rad added to the estimated angles right after the initialization
    (P_0 = R), in the 1.7 m start-up transient. At first the filter averages the measurements:
    the gain on the angles is 1/(k + 1) at tick k, so the error at t = k h is δ/(k + 1)
    (measured ratio 1.000/1.000/0.999 at 0.01 s, asserted within 5 %). Then the angle errors
    make the predicted accelerations wrong (the linearisation's modes mix angles and rates) and
    the decay is slower on joint 3: the largest error is 1.8e-2 δ at 0.1 s, 6.3e-3 δ at 1 s,
    1.4e-3 δ at 3 s (asserted decreasing, < 3e-3 δ at 3 s), the rates within 6.3e-7 rad/s
    after 0.3 s (asserted < 2e-6)."""
    t, _, _, X, estimate = _kalman_closed_loop(kalman=True, duration=3.0, offset=1e-3)
    joints = joint_state_indices(make_satellite_plant())

    def error(time):
        k = int(np.argmin(np.abs(t - time)))
        return np.abs(estimate[k, joints] - X[k, joints]), round(t[k] / H)

    angles, k = error(0.01)
    np.testing.assert_allclose(angles[:3] * (k + 1) / 1e-3, 1.0, atol=0.05)
    largest = [error(time)[0][:3].max() / 1e-3 for time in (0.1, 1.0, 3.0)]
    assert largest[0] > largest[1] > largest[2] and largest[2] < 3e-3, largest
    for time in (0.3, 1.0, 2.0, 3.0):
        assert error(time)[0][3:].max() < 2e-6


def test_kalman_passes_exact_sensors_through(paper):
    """δ0 = δ1 = 0 (scenario 8: torque noise only): R = 0, K = I and the filter's output is the
    measurement, so the run equals the uncompensated one (same noise streams: the filter is not
    random) to rounding."""
    scenario = dataclasses.replace(paper[8], duration=1.0)
    none = simulation.simulate(scenario)
    kalman = simulation.simulate(dataclasses.replace(scenario, compensation=Kalman()))
    np.testing.assert_allclose(kalman["e"], none["e"], rtol=0, atol=5e-14)
    np.testing.assert_array_equal(kalman["noise_u"], none["noise_u"])


def test_no_algebraic_loop_and_feedthrough(paper):
    """The filter's output depends on the measurement (current-estimator form) but not on the
    torque: no algebraic loop through the controller, in continuous mode too (where the
    controller's torque depends on its input at once)."""
    kalman = make_compensation(dataclasses.replace(paper[4], compensation=Kalman()))
    measured = kalman.get_measured_state_input_port().get_index()
    actuation = kalman.get_actuation_input_port().get_index()
    assert kalman.HasDirectFeedthrough(measured, 0)
    assert not kalman.HasDirectFeedthrough(actuation, 0)
    for name in ("lowpass", "kalman"):
        scenario = with_changes(paper[4], duration=0.05, mode="continuous", compensation=name)
        assert isinstance(scenario.compensation, COMPENSATIONS[name])
        built = simulation.build_diagram(scenario)
        assert built.diagram.HasSubsystemNamed("compensation")
        results = simulation.simulate(scenario)
        assert np.all(np.isfinite(results["e"]))


# ---------------------------------------------------------------------------------------------
# The effect on the paper's scenario 4 (seeded)
# ---------------------------------------------------------------------------------------------


@pytest.mark.slow
def test_compensation_on_scenario_4(paper, tmp_path):
    """Scenario 4 (δ0 = 1e-2 rad, δ1 = 1e-3 rad/s), 20 s, seeds 1004 and 2004, steady window
    t >= 12 s, against the noiseless uncompensated run (which removes the shared start-up
    transient): what holds for every seed, with margin.

    - kalman: the noise in the commanded torque (RMS of u_cmd − u_cmd of the noiseless run)
      falls from 0.37 N·m to ~1.4e-4 N·m: x3.5e-4 and x4.1e-4 (asserted < 1e-2);
    - lowpass: it falls x0.31 and x0.32 (the linear analysis: √0.0975 = 0.31; asserted
      < 0.45), while the lag raises the tracking deviation x2.07 and x1.67 (asserted > 1.3).

    The Kalman filter's effect on the tracking deviation is not a per-seed property: over the 20
    seeds of the 30 s campaign the geometric mean changes x0.86 (95 % interval 0.69-1.07), single
    seeds x0.48-2.4 — what remains of its error is one draw of a slowly varying offset per run
    (the standard error of a line fit through all samples so far, see JointKalmanFilter). Here
    it is x1.51 and x1.07; asserted only not to exceed 2.5x the uncompensated deviation. It
    becomes one over longer runs: test_kalman_on_scenario_4_at_100_s.
    """
    base = dataclasses.replace(paper[4], duration=20.0)
    seeds = (1004, 2004)
    variants = {"reference": _noiseless(paper[0], 20.0)}
    for seed in seeds:
        for name in COMPENSATIONS:
            variants[(name, seed)] = with_changes(base, seed=seed, compensation=name)
    runs = run_variants(variants, out=tmp_path, jobs=2, progress=lambda _: None)
    deviation = noise_induced_error(runs, reference="reference")
    steady = runs["reference"]["t"] >= 12.0

    def torque_noise(key):
        d = (runs[key]["u_cmd"] - runs["reference"]["u_cmd"])[steady]
        return np.sqrt(np.mean(np.sum(d * d, axis=1)))

    for seed in seeds:
        none = deviation[("none", seed)]
        assert 5e-5 < none < 5e-4, deviation  # measured 1.1e-4 and 1.9e-4 m
        assert torque_noise(("kalman", seed)) / torque_noise(("none", seed)) < 1e-2
        assert torque_noise(("lowpass", seed)) / torque_noise(("none", seed)) < 0.45
        assert deviation[("lowpass", seed)] / none > 1.3, deviation
        assert deviation[("kalman", seed)] / none < 2.5, deviation


@pytest.mark.slow
def test_kalman_on_scenario_4_at_100_s(paper, tmp_path):
    """The paper's protocol (100 s, steady window t >= 60 s, where the start-up transient has
    decayed to < 1e-6 m), scenario 4, seed 2004: the Kalman filter lowers the steady-window RMS
    error from 1.67e-4 m to 6.3e-5 m, x2.65 (seed 1004: 1.84e-4 to 4.8e-5 m, x3.85; one seed
    here, the weaker, because two 100 s runs are the suite's longest test). Over the 6 seeds
    1004-6004 (``python -m ffsat_drake.sweep --scenarios 4 --seeds 6``) the reduction is
    x1.74-3.85, geometric mean x2.7 (deviation from the noiseless run: x0.375, 95 % interval
    0.31-0.46); asserted > 1.6, the least of the six less a margin. (At 30 s it is x1.16 on the
    geometric mean of 20 seeds and not significant: the filter's memory needs the long run.)"""
    variants = {
        name: with_changes(paper[4], seed=2004, compensation=name) for name in ("none", "kalman")
    }
    runs = run_variants(variants, out=tmp_path, jobs=2, progress=lambda _: None)
    rms = {
        name: summarize(runs[name], steady_fraction=0.6)["rms_e_steady"]
        for name in ("none", "kalman")
    }
    assert 1e-4 < rms["none"] < 3e-4, rms
    assert rms["none"] / rms["kalman"] > 1.6, rms


# ---------------------------------------------------------------------------------------------
# Configuration and command line
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "compensation, key, value",
    [
        ("median", "compensation", "median"),
        (1, "compensation", 1),
        (LowPass(cutoff=0.0), "compensation.cutoff", 0.0),
        (LowPass(cutoff=math.nan), "compensation.cutoff", math.nan),
        (LowPass(cutoff=0.1), "compensation.cutoff", 0.1),  # finite, > 0, but unstable
        (Kalman(accel_std=-1e-5), "compensation.accel_std", -1e-5),
    ],
)
def test_bad_scenario_values_are_config_errors(paper, compensation, key, value):
    with pytest.raises(ConfigError) as info:
        validate(dataclasses.replace(paper[4], compensation=compensation))
    assert info.value.key == key
    assert f"{key} = {value!r}" in str(info.value)


def test_the_cutoff_is_checked_against_the_loop_only_with_the_filter(paper):
    """The low-pass filter's stability check relates the cut-off to the gains (the loop needs
    ω_c above Kp/Kd): gains for which the default 200 rad/s is unstable (Kp/Kd = 500 1/s) are
    refused with !LowPass and accepted, unchanged, without it or with the Kalman filter; a
    slower cut-off (0.1 rad/s) is refused with the paper's gains (Kp/Kd = 0.2) and accepted
    with Kp/Kd = 0.02."""
    stiff = with_changes(paper[4], kp=1000.0, kd=2.0)
    assert not sampled_loop_is_stable(cutoff=DEFAULT_LOWPASS_CUTOFF, kp=1000.0, kd=2.0, period=H)
    with pytest.raises(ConfigError, match="unstable") as info:
        validate(dataclasses.replace(stiff, compensation=LowPass()))
    assert info.value.key == "compensation.cutoff" and info.value.value == DEFAULT_LOWPASS_CUTOFF
    for compensation in (NoCompensation(), Kalman()):
        scenario = dataclasses.replace(stiff, compensation=compensation)
        assert validate(scenario) is scenario
    slow = LowPass(cutoff=0.1)
    with pytest.raises(ConfigError, match="unstable"):
        validate(dataclasses.replace(paper[4], compensation=slow))
    relaxed = dataclasses.replace(with_changes(paper[4], kp=1.0), compensation=slow)
    assert validate(relaxed) is relaxed


def test_yaml_selects_compensation(tmp_path):
    config = tmp_path / "c.yaml"
    config.write_text("scenario_4:\n  compensation: !Kalman {accel_std: 2.0e-5}\n")
    assert load_scenarios(config)[4].compensation == Kalman(accel_std=2e-5)
    config.write_text("scenario_4:\n  compensation: !LowPass {}\n")
    assert load_scenarios(config)[4].compensation == LowPass(cutoff=DEFAULT_LOWPASS_CUTOFF)


def test_yaml_rejects_unknown_and_old_compensations(tmp_path):
    config = tmp_path / "c.yaml"
    config.write_text("scenario_4:\n  compensation: wiener\n")
    with pytest.raises(ConfigError, match="compensation = 'wiener'"):
        load_scenarios(config)
    config.write_text("scenario_4:\n  compensation: kalman\n")  # the old flat form
    with pytest.raises(ConfigError, match=r"compensation = 'kalman': write .*!Kalman \{\}"):
        load_scenarios(config)
    config.write_text("scenario_4:\n  kalman_accel_std: 2.0e-5\n")
    with pytest.raises(ConfigError, match=r"it moved: write compensation: !Kalman \{accel_std"):
        load_scenarios(config)


@pytest.mark.parametrize(
    "make, message",
    [
        (lambda p: StateLowPassFilter(plant=p, cutoff=-1.0, period=H), "cutoff = -1.0"),
        (lambda p: StateLowPassFilter(plant=p, cutoff=200.0, period=0.0), "period = 0.0"),
        (
            lambda p: StateLowPassFilter(plant=p, cutoff=200.0, period=H, joints_only="yes"),
            "joints_only = 'yes'",
        ),
        (
            lambda p: JointKalmanFilter(plant=p, **{**SCENARIO_4, "delta_q": -1.0}, **KALMAN),
            "delta_q",
        ),
        (
            lambda p: JointKalmanFilter(plant=p, **SCENARIO_4, **{**KALMAN, "accel_std": 0.0}),
            "accel_std = 0.0",
        ),
        (
            lambda p: JointKalmanFilter(plant=p, **SCENARIO_4, **{**KALMAN, "torque": "zoh"}),
            "torque = 'zoh'",
        ),
        (lambda p: JointKalmanFilter(plant="plant", **SCENARIO_4, **KALMAN), "plant = 'plant'"),
        (lambda p: lowpass_alpha(math.inf, H), "cutoff = inf"),
    ],
)
def test_bad_arguments_are_value_errors(make, message):
    with pytest.raises(ValueError, match=message.replace("(", r"\(")):
        make(make_satellite_plant())


@pytest.mark.parametrize("main", [R.main, W.main], ids=["run", "sweep"])
def test_cli_bad_compensation_exits_2_with_one_line(main, tmp_path, capsys):
    args = ["--scenarios", "4", "--compensation", "median", "--out", str(tmp_path)]
    if main is W.main:
        args += ["--seeds", "1"]
    assert main(args) == 2
    out, err = capsys.readouterr()
    assert len(err.strip().splitlines()) == 1
    assert "argument --compensation: invalid choice: 'median'" in err and "'kalman'" in err


@pytest.mark.slow  # 4-5 s: keeps the fast set near 90 s
def test_cli_compensation_reaches_the_runs(tmp_path, capsys):
    args = ["--scenarios", "4", "--duration", "0.05", "--compensation", "kalman"]
    assert R.main([*args, "--out", str(tmp_path), "--jobs", "1"]) == 0
    recorded = scenario_of(load_results(tmp_path / "scenario_4.npz"))["compensation"]
    assert recorded == {"_tag": "!Kalman", "accel_std": Kalman().accel_std}
    runs = plan(Campaign(scenarios=[4], seeds=2, compensation="lowpass"))
    assert {r.scenario.compensation.__class__ for r in runs} == {LowPass}
    keys = {r.key for r in plan(Campaign(scenarios=[4], seeds=2))}
    assert keys.isdisjoint(r.key for r in runs)
