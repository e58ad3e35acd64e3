"""Identifying a held payload by momentum conservation (``ffsat_drake.identification``): the
regressor against the momentum of a Drake plant holding the payload, the parameters against the
parallel-axis theorem, the physical projection against random physical candidates, the
excitation against its own finite differences, observability, and the estimator in closed-loop
simulations of the paper's robot, noiseless (the truth to 1e-6) and with seeded sensor noise
(within its covariance)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.common import RandomGenerator
from pydrake.math import RigidTransform, RollPitchYaw
from pydrake.multibody.tree import RotationalInertia, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.controllers import PidController
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import (
    Adder,
    ConstantVectorSource,
    LogVectorOutput,
    TrajectorySource,
)
from pydrake.trajectories import PiecewisePolynomial

from ffsat_drake.config import Robot
from ffsat_drake.excitation import ExcitationSource, JointExcitation, planned_states
from ffsat_drake.identification import (
    PARAMETER_NAMES,
    IdentificationError,
    MomentumPayloadEstimator,
    MomentumRegressor,
    check_observable,
    is_physical,
    parameters_of,
    payload_parameters,
    project_to_physical,
    pseudo_inertia,
    spatial_inertia_of,
    unobservable_parameters,
)
from ffsat_drake.noise import make_measurement_noise
from ffsat_drake.plant import (
    add_satellite,
    attach_payload,
    joint_position_indices,
    joint_state_indices,
    joint_velocity_indices,
    make_satellite_plant,
    set_default_joint_positions,
)
from ffsat_drake.sensors import BaseSensor

FRAME = "end_effector"
#: The issue's scenario 90: 8.75 kg (a quarter of the base), 5 cm out along E's x.
PAYLOAD = {"mass": 8.75, "inertia": [0.05, 0.05, 0.05], "offset": [0.05, 0.0, 0.0]}
EXCITATION = {"start": 0.0, "duration": 10.0, "amplitude": 0.05}


def _random_state(plant, rng) -> np.ndarray:
    x = rng.normal(size=plant.num_multibody_states())
    x[:4] /= np.linalg.norm(x[:4])
    return x


def _paper_context(plant):
    """A context of the paper's robot at its initial joint positions (at rest), the payload
    held."""
    context = plant.CreateDefaultContext()
    q = plant.GetPositions(context)
    q[joint_position_indices(plant)] = list(Robot().initial_joint_positions.values())
    plant.SetPositions(context, q)
    attach_payload(plant, context, frame=FRAME, **PAYLOAD)
    return context


def test_parameters_are_the_parallel_axis_theorem():
    """π of the payload against numpy: I about Fo = I_cm + m (|c|² 1 − c cᵀ); the products are
    Drake's (I_xy = −Σ m x y), checked on a point mass; spatial_inertia_of inverts it."""
    mass, inertia, offset = 3.0, np.array([0.3, 0.5, 0.6]), np.array([0.15, -0.05, 0.02])
    pi = payload_parameters(mass=mass, inertia=inertia, offset=offset)
    I_o = np.diag(inertia) + mass * (offset @ offset * np.eye(3) - np.outer(offset, offset))
    expected = [mass, *(mass * offset), *np.diag(I_o), I_o[0, 1], I_o[0, 2], I_o[1, 2]]
    np.testing.assert_allclose(pi, expected, rtol=1e-14, atol=1e-16)
    assert I_o[0, 1] == pytest.approx(-mass * offset[0] * offset[1])
    np.testing.assert_allclose(parameters_of(spatial_inertia_of(pi)), pi, rtol=1e-14, atol=1e-16)
    # The pseudo-inertia of a point mass m at r is m [r; 1][r; 1]ᵀ (its second moments).
    point = payload_parameters(mass=mass, inertia=[0.0] * 3, offset=offset)
    r1 = np.append(offset, 1.0)
    np.testing.assert_allclose(pseudo_inertia(point), mass * np.outer(r1, r1), atol=1e-15)


def _check_against_plant(plant, model, true, pi, rng, count=20) -> float:
    regressor = MomentumRegressor(plant=plant, frame=FRAME, model_context=model)
    worst = 0.0
    for _ in range(count):
        x = _random_state(plant, rng)
        Y, h = regressor.calc(x)
        plant.SetPositionsAndVelocities(true, x)
        h_true = plant.CalcSpatialMomentumInWorldAboutPoint(true, np.zeros(3)).get_coeffs()
        worst = max(worst, np.abs(h + Y @ pi - h_true).max() / max(1.0, np.abs(h_true).max()))
    return worst


def test_regressor_is_the_momentum_of_the_plant_holding_the_payload():
    """At 20 random states each: h + Y π is the spatial momentum about Wo of the same plant with
    the payload in its mass properties (≤ 1e-10 relative): held by ``plant.attach_payload``, and
    a payload with products of inertia, turned axes, composed by Drake's SpatialInertia; h is
    the robot's alone."""
    plant = make_satellite_plant()
    model = plant.CreateDefaultContext()
    rng = np.random.default_rng(7)
    true = plant.CreateDefaultContext()
    attach_payload(plant, true, frame=FRAME, **PAYLOAD)
    assert _check_against_plant(plant, model, true, payload_parameters(**PAYLOAD), rng) <= 1e-10
    # A general payload: central inertia along axes turned from F's, centre of mass off axis.
    R_FP = RollPitchYaw(0.3, -0.5, 1.1).ToRotationMatrix()
    M_PFo_F = SpatialInertia.MakeFromCentralInertia(
        2.5, [0.1, -0.2, 0.3], RotationalInertia(0.2, 0.3, 0.4).ReExpress(R_FP)
    )
    frame = plant.GetFrameByName(FRAME)
    X_BF: RigidTransform = frame.GetFixedPoseInBodyFrame()
    body = frame.body()
    general = plant.CreateDefaultContext()
    M_BBo_B = body.CalcSpatialInertiaInBodyFrame(general)
    M_BBo_B += M_PFo_F.ReExpress(X_BF.rotation()).Shift(-X_BF.translation())
    body.SetSpatialInertiaInBodyFrame(general, M_BBo_B)
    pi = parameters_of(M_PFo_F)
    assert np.abs(pi[7:]).min() > 1e-3  # the products are there
    assert _check_against_plant(plant, model, general, pi, rng) <= 1e-10
    # Without the payload in the plant, the momentum is not h + Y π.
    assert _check_against_plant(plant, model, model.Clone(), pi, rng, count=1) > 1e-3


def test_projection_is_the_nearest_physical_payload():
    """A physical π is kept; one breaking the triangle inequality (central moments 1, 0.1, 0.1)
    becomes physical, and no random physical π (seeded) is nearer in J; no mass at all (−π) is
    refused."""
    pi = payload_parameters(**PAYLOAD)
    assert is_physical(pi)
    np.testing.assert_array_equal(project_to_physical(pi), pi)
    bad = payload_parameters(mass=2.0, inertia=[0.1, 0.1, 0.1], offset=[0.1, 0.0, 0.0])
    bad[4] += 0.9  # central moments (1, 0.1, 0.1)
    assert not is_physical(bad)
    projected = project_to_physical(bad)
    assert is_physical(projected, tolerance=1e-9)
    # Its central moments keep the triangle inequality (numpy's parallel axes).
    m, c = projected[0], projected[1:4] / projected[0]
    I_o = pseudo_inertia(projected)[:3, :3]
    I_o = np.trace(I_o) * np.eye(3) - I_o
    moments = np.linalg.eigvalsh(I_o - m * (c @ c * np.eye(3) - np.outer(c, c)))
    assert moments[2] <= moments[0] + moments[1] + 1e-9
    distance = np.linalg.norm(pseudo_inertia(projected) - pseudo_inertia(bad))
    rng = np.random.default_rng(11)
    for _ in range(200):
        L = rng.normal(size=(4, 4))
        candidate = pseudo_inertia(bad) + 0.5 * rng.normal() * (L @ L.T)
        eigenvalues, V = np.linalg.eigh(candidate)
        J = (V * np.abs(eigenvalues)) @ V.T  # a physical J (⪰ 0)
        assert np.linalg.norm(J - pseudo_inertia(bad)) >= distance - 1e-12
    assert np.isnan(project_to_physical(-pi)).all()
    assert np.isnan(project_to_physical(np.full(10, np.nan))).all()


def test_excitation_starts_and_ends_at_rest_and_is_its_own_derivative():
    """Δq, Δq̇, Δq̈ are 0 at and outside both ends, |Δq| ≤ a, and Δq̇, Δq̈ are Δq's and Δq̇'s
    central differences (1e-6 relative)."""
    excitation = JointExcitation(num_joints=3, start=2.0, duration=10.0, amplitude=0.05)
    for t in (0.0, 2.0, 12.0, 20.0):
        assert all(np.abs(a).max() < 1e-15 for a in excitation(t))
    times = np.linspace(2.0, 12.0, 2001)
    q, v, a = (np.array([excitation(t)[i] for t in times]) for i in range(3))
    assert np.abs(q).max() <= 0.05 and np.abs(q).max() > 0.03
    dt = 1e-5
    for t in np.linspace(2.5, 11.5, 13):
        (q0, v0, _), (q1, v1, _) = excitation(t - dt), excitation(t + dt)
        _, v_t, a_t = excitation(t)
        np.testing.assert_allclose(v_t, (q1 - q0) / (2 * dt), rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(a_t, (v1 - v0) / (2 * dt), rtol=1e-6, atol=1e-8)
    with pytest.raises(ValueError, match=r"amplitude = -0.1; expected a finite number > 0"):
        JointExcitation(num_joints=3, start=0.0, duration=1.0, amplitude=-0.1)


def test_excitation_makes_every_parameter_observable_on_the_paper_robot():
    """The issue's excitation (10 s, 0.05 rad) planned on the paper's robot with the payload at
    the end effector: every parameter observable; the planned states keep zero momentum
    (Y π + h = 0 to 1e-12: the base moves as the joints push it) and their least squares is π.
    Joint 1 alone leaves directions of π 1e-5 weaker than the strongest: refused."""
    plant = make_satellite_plant()
    context = _paper_context(plant)
    regressor = MomentumRegressor(plant=plant, frame=FRAME)
    excitation = JointExcitation(num_joints=3, **EXCITATION)
    times = np.arange(0.0, 10.0 + 1e-9, 0.05)
    Y, h = regressor.stack(planned_states(plant, context, excitation, times))
    pi = payload_parameters(**PAYLOAD)
    assert np.abs(Y @ pi + h).max() <= 1e-12 * np.abs(h).max()
    assert unobservable_parameters(Y) == []
    check_observable(Y)
    np.testing.assert_allclose(np.linalg.lstsq(Y, -h, rcond=None)[0], pi, atol=1e-12)

    def joint_1_only(t):
        return tuple(a * [1.0, 0.0, 0.0] for a in excitation(t))

    Y1, _ = regressor.stack(planned_states(plant, context, joint_1_only, times))
    s = np.linalg.svd(Y1 / np.linalg.norm(Y1, axis=0), compute_uv=False)
    assert s[-1] / s[0] < 1e-4
    with pytest.raises(IdentificationError, match=r"^the excitation leaves \S.* unobservable"):
        check_observable(Y1)


def test_unobservable_parameters_are_named():
    """The robot at rest sees no parameter; a base translating alone carries the payload
    without turning it, so its momentum says nothing of the inertia (the six I_* named, the
    mass and first moments not); one line names them."""
    plant = make_satellite_plant()
    context = _paper_context(plant)
    regressor = MomentumRegressor(plant=plant, frame=FRAME)
    x = plant.GetPositionsAndVelocities(context)
    Y, _ = regressor.stack([x])
    assert unobservable_parameters(Y) == list(PARAMETER_NAMES)
    rng = np.random.default_rng(5)
    states = []
    for _ in range(10):
        state = x.copy()
        state[plant.num_positions() + 3 : plant.num_positions() + 6] = rng.normal(size=3)
        state[4:7] = rng.normal(size=3)  # the base's position
        states.append(state)
    Y, _ = regressor.stack(states)
    assert unobservable_parameters(Y) == ["I_xx", "I_yy", "I_zz", "I_xy", "I_xz", "I_yz"]
    with pytest.raises(IdentificationError) as error:
        check_observable(Y)
    message = str(error.value)
    assert "\n" not in message and message.startswith(
        "the excitation leaves I_xx, I_yy, I_zz, I_xy, I_xz, I_yz unobservable"
    )


def _identify(*, noise: float = 0.0, seed: int = 0):
    """The paper's robot holding the payload (unknown to the estimator), its joints driven by a
    joint PD (Drake's PidController) to the initial pose plus the excitation, the estimator on
    the measured state (noise: uniform joint noise δ0 = noise rad, δ1 = noise / 10 rad/s, and a
    star tracker and gyro of the same amplitudes, every 1 ms). Returns (times, estimates,
    final covariance)."""
    builder = DiagramBuilder()
    plant, _ = add_satellite(builder)
    set_default_joint_positions(plant, Robot().initial_joint_positions)
    n = plant.num_actuators()
    projection = np.zeros((2 * n, plant.num_multibody_states()))
    projection[np.arange(2 * n), joint_state_indices(plant)] = 1.0
    servo = builder.AddSystem(PidController(projection, [200.0] * n, [0.0] * n, [100.0] * n))
    excitation = builder.AddSystem(
        ExcitationSource(excitation=JointExcitation(num_joints=n, **EXCITATION))
    )
    q_r0 = plant.GetDefaultPositions()[joint_position_indices(plant)]
    rest = builder.AddSystem(ConstantVectorSource(np.concatenate([q_r0, np.zeros(n)])))
    reference = builder.AddSystem(Adder(2, 2 * n))
    builder.Connect(rest.get_output_port(), reference.get_input_port(0))
    builder.Connect(excitation.get_joint_offset_output_port(), reference.get_input_port(1))
    builder.Connect(reference.get_output_port(), servo.get_input_port_desired_state())
    builder.Connect(plant.get_state_output_port(), servo.get_input_port_estimated_state())
    builder.Connect(servo.get_output_port_control(), plant.get_actuation_input_port())
    measured = plant.get_state_output_port()
    if noise:
        joints = builder.AddSystem(
            make_measurement_noise(plant, delta_q=noise, delta_v=noise / 10, sample_period=1e-3)
        )
        builder.Connect(measured, joints.get_signal_input_port())
        base = builder.AddSystem(
            BaseSensor(
                plant=plant,
                attitude=noise,
                rate=noise / 10,
                distribution="uniform",
                sample_period=1e-3,
            )
        )
        builder.Connect(joints.get_noisy_signal_output_port(), base.GetInputPort("signal"))
        measured = base.GetOutputPort("noisy_signal")
    estimator = builder.AddSystem(
        MomentumPayloadEstimator(
            plant=plant, frame=FRAME, period=0.01, lag=1, angle_variance=noise**2 / 3, **_window()
        )
    )
    builder.Connect(measured, estimator.get_measured_state_input_port())
    estimates = LogVectorOutput(estimator.get_payload_estimate_output_port(), builder, 0.5)
    covariance = LogVectorOutput(estimator.get_payload_covariance_output_port(), builder, 0.5)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    diagram.SetRandomContext(context, RandomGenerator(seed))
    attach_payload(plant, plant.GetMyMutableContextFromRoot(context), frame=FRAME, **PAYLOAD)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    simulator.AdvanceTo(EXCITATION["duration"] + 0.5)
    log = estimates.FindLog(context)
    return log.sample_times(), log.data().T, covariance.FindLog(context).data()[:, -1]


def _window():
    return {"start": EXCITATION["start"], "duration": EXCITATION["duration"]}


@pytest.mark.slow
def test_noiseless_run_identifies_the_payload():
    """The issue's done-when: in a noiseless run the estimate is the truth to 1e-6 relative
    (each nonzero parameter; the zero ones within 1e-6 of |π|). Measured: 4.5e-10 (I_xx) at
    worst, 3e-12 of |π|. NaN before the samples determine π."""
    _, estimates, _ = _identify()
    pi = payload_parameters(**PAYLOAD)
    assert np.isnan(estimates[0]).all()
    final = estimates[-1]
    nonzero = pi != 0
    assert np.all(np.abs(final - pi)[nonzero] <= 1e-6 * np.abs(pi)[nonzero])
    assert np.all(np.abs(final - pi)[~nonzero] <= 1e-6 * np.linalg.norm(pi))


@pytest.mark.slow
def test_noisy_run_is_within_its_covariance():
    """With seeded sensor noise (Table 1's scenario 1 joint noise, 1e-4 rad and 1e-5 rad/s, and
    a star tracker and gyro of the same amplitudes): every parameter within 3 standard
    deviations of the truth (the covariance's own), and those deviations small: the mass to
    0.1 %. Measured: |z| ≤ 0.55 (seed 1; seeds 2, 3: 1.81, 1.22), mass σ 1.3e-3 kg. Least
    squares needed 4 σ here: over seeds 1-7 its |z| reached 3.3, the rates' noise in the
    regressor (errors in variables) biasing it; the instrumental variables are not."""
    _, estimates, covariance = _identify(noise=1e-4, seed=1)
    pi = payload_parameters(**PAYLOAD)
    sigma = np.sqrt(np.diag(covariance.reshape(10, 10)))
    assert np.all(np.abs(estimates[-1] - pi) <= 3 * sigma)
    assert 4 * sigma[0] < 1e-3 * pi[0]
    assert np.abs(estimates[-1] - pi)[0] > 1e-8  # the noise did reach the estimate


def _estimate_from_samples(plant, samples, *, period: float, lag: int, angle_variance=0.0):
    """The estimator fed ``samples`` (K x nx, sample k at t = k period, held around it by a
    zero-order hold) over [0, (K − 1) period]: (its estimate, its covariance 10 x 10)."""
    builder = DiagramBuilder()
    K = len(samples)
    breaks = (np.arange(K + 1) - 0.5) * period
    held = PiecewisePolynomial.ZeroOrderHold(breaks, np.vstack([samples, samples[-1]]).T)
    source = builder.AddSystem(TrajectorySource(held))
    estimator = builder.AddSystem(
        MomentumPayloadEstimator(
            plant=plant,
            frame=FRAME,
            start=0.0,
            duration=(K - 1) * period,
            period=period,
            lag=lag,
            angle_variance=angle_variance,
        )
    )
    builder.Connect(source.get_output_port(), estimator.get_measured_state_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.AdvanceTo((K - 0.75) * period)
    context = estimator.GetMyContextFromRoot(simulator.get_context())
    return (
        estimator.get_payload_estimate_output_port().Eval(context),
        estimator.get_payload_covariance_output_port().Eval(context).reshape(10, 10),
    )


def test_instrumental_variables_remove_the_errors_in_variables_bias():
    """The issue's payload on the planned excitation (2 s, 0.1 rad, sampled every 5 ms), with
    Table 1's scenario 4 joint noise (uniform, 1e-2 rad and 1e-3 rad/s, a fresh draw per
    sample) added to the true states, 20 seeds. Against numpy on the same samples (the point
    from the plant's frame pose, the shift written out): the system's estimate is
    −(ΣZᵀY)⁻¹ΣZᵀh, Z the previous sample's regressor, both about the previous sample's frame
    origin, each sample corrected for the angles' second-order bias (1e-9). Over the seeds
    least squares (numpy, about Wo) is biased, the mass many standard errors low; the
    instrumental variables are not (every parameter's mean error
    within 3.9 standard errors: 99.9 % for 19 degrees of freedom), the logged σ is the seeds'
    scatter (their ratio within the 99.9 % chi-square interval for 20 seeds, [0.47, 1.6];
    measured 0.97-1.34, and 0.86-1.09 over 60 seeds). Without noise: the truth to 1e-9 of
    |π|."""
    plant = make_satellite_plant()
    context = _paper_context(plant)
    excitation = JointExcitation(num_joints=3, start=0.0, duration=2.0, amplitude=0.1)
    period = 5e-3
    states = np.array(planned_states(plant, context, excitation, np.arange(401) * period))
    pi = payload_parameters(**PAYLOAD)
    estimate, _ = _estimate_from_samples(plant, states, period=period, lag=1)
    np.testing.assert_allclose(estimate, pi, rtol=0, atol=1e-9 * np.linalg.norm(pi))
    regressor = MomentumRegressor(plant=plant, frame=FRAME)
    joint_q = joint_position_indices(plant)
    joint_v = plant.num_positions() + joint_velocity_indices(plant)
    frame, frame_context = plant.GetFrameByName(FRAME), plant.CreateDefaultContext()
    rng = np.random.default_rng(32)
    variance = (1e-2) ** 2 / 3  # of the uniform angle noise
    iv, ls, sigma = [], [], []
    for seed in range(20):
        noisy = states.copy()
        noisy[:, joint_q] += rng.uniform(-1e-2, 1e-2, (len(states), 3))
        noisy[:, joint_v] += rng.uniform(-1e-3, 1e-3, (len(states), 3))
        estimate, covariance = _estimate_from_samples(
            plant, noisy, period=period, lag=1, angle_variance=variance
        )
        Yw, hw = regressor.stack(noisy)
        ls.append(np.linalg.lstsq(Yw, -hw, rcond=None)[0])
        corrected = [regressor.calc(x, angle_variance=variance) for x in noisy]
        Yw, hw = np.array([Y for Y, _ in corrected]), np.array([h for _, h in corrected])
        Z, Yk, hk = [], [], []  # equation k + 1 and its instrument, about p_k
        for k in range(len(noisy) - 1):
            plant.SetPositions(frame_context, noisy[k, : plant.num_positions()])
            p = frame.CalcPoseInWorld(frame_context).translation()
            Z.append(np.vstack([Yw[k, :3] - np.cross(p, Yw[k, 3:].T).T, Yw[k, 3:]]))
            Yk.append(np.vstack([Yw[k + 1, :3] - np.cross(p, Yw[k + 1, 3:].T).T, Yw[k + 1, 3:]]))
            hk.append(np.concatenate([hw[k + 1, :3] - np.cross(p, hw[k + 1, 3:]), hw[k + 1, 3:]]))
        Z, Yk, hk = np.vstack(Z), np.vstack(Yk), np.concatenate(hk)
        expected = -np.linalg.solve(Z.T @ Yk, Z.T @ hk)
        if seed < 3:
            np.testing.assert_allclose(estimate, project_to_physical(expected), rtol=1e-9)
        iv.append(expected)
        sigma.append(np.sqrt(np.diag(covariance)))
    iv, ls, sigma = np.array(iv) - pi, np.array(ls) - pi, np.array(sigma)
    standard_error = iv.std(axis=0, ddof=1) / np.sqrt(20)
    assert np.all(np.abs(iv.mean(axis=0)) <= 3.9 * standard_error)
    assert ls.mean(axis=0)[0] < -10 * ls.std(axis=0, ddof=1)[0] / np.sqrt(20)
    ratio = iv.std(axis=0, ddof=1) / sigma.mean(axis=0)
    assert np.all((0.47 <= ratio) & (ratio <= 1.6)), ratio


def test_corrected_regressor_is_unbiased_over_the_angle_noise():
    """The mean of the corrected (Y, h) over uniform joint-angle noise (δ0 = 0.01 rad, Table 1's
    scenario 4; the exact mean by Gauss-Legendre quadrature, 5 points per joint) is the
    true state's to O(σ⁴) (σ² = 3.3e-5: within 1e-9 of its size; measured 5.7e-11), where the
    uncorrected one is off by the second-order bias (over 1e-6 of it; measured 1.6e-6): at a
    random state of the paper's robot."""
    plant = make_satellite_plant()
    regressor = MomentumRegressor(plant=plant, frame=FRAME)
    x = _random_state(plant, np.random.default_rng(3))
    joint_q = joint_position_indices(plant)
    delta = 1e-2
    nodes, weights = np.polynomial.legendre.leggauss(5)
    true_Y, true_h = regressor.calc(x)
    size = np.abs(true_Y).max() + np.abs(true_h).max()
    for variance, tolerance, at_least in ((delta**2 / 3, 1e-9, None), (0.0, None, 1e-6)):
        mean_Y, mean_h = np.zeros_like(true_Y), np.zeros_like(true_h)
        for i, j, k in np.ndindex(5, 5, 5):
            moved = x.copy()
            moved[joint_q] += delta * nodes[[i, j, k]]
            Y, h = regressor.calc(moved, angle_variance=variance)
            w = weights[i] * weights[j] * weights[k] / 8
            mean_Y, mean_h = mean_Y + w * Y, mean_h + w * h
        error = max(np.abs(mean_Y - true_Y).max(), np.abs(mean_h - true_h).max()) / size
        if tolerance is not None:
            assert error <= tolerance, error
        else:
            assert error >= at_least, error


def test_estimator_arguments():
    plant = make_satellite_plant()
    with pytest.raises(ValueError, match=r"frame = 'gripper': the plant has no such frame"):
        MomentumPayloadEstimator(
            plant=plant,
            frame="gripper",
            start=0.0,
            duration=1,
            period=0.1,
            lag=1,
            angle_variance=0.0,
        )
    with pytest.raises(ValueError, match=r"duration = 0.0; expected a finite number > 0"):
        MomentumPayloadEstimator(
            plant=plant, frame=FRAME, start=0.0, duration=0.0, period=0.1, lag=1, angle_variance=0.0
        )
    with pytest.raises(ValueError, match=r"period = -1; expected a finite number > 0"):
        MomentumPayloadEstimator(
            plant=plant, frame=FRAME, start=0.0, duration=1, period=-1, lag=1, angle_variance=0
        )
    with pytest.raises(ValueError, match=r"lag = 0; expected an integer >= 1"):
        MomentumPayloadEstimator(
            plant=plant, frame=FRAME, start=0.0, duration=1, period=1, lag=0, angle_variance=0
        )
