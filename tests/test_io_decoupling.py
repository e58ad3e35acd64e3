"""The input-output decoupling controller (eqs. 28-39): exact linearisation against the plant's
own forward dynamics, the paper's torque from the independent reference model, the closed-loop
error against the closed-form solution of ë + Kd ė + Kp e = 0, the zero-order hold against a
derived bound, ports, caching, the singularity guard and argument validation."""

import time

import numpy as np
import paper_reference
import pytest
from law_helpers import paper_controller
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder, EventStatus, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput

from ffsat_drake.builders import io_decoupling_arguments
from ffsat_drake.config import IoDecoupling
from ffsat_drake.control import SingularityError, gain_matrix
from ffsat_drake.io_decoupling import InputOutputDecouplingController
from ffsat_drake.plant import (
    JOINT_NAMES,
    add_satellite,
    end_effector_frame,
    joint_position_indices,
    make_satellite_plant,
)

KP, KD = 10.0, 50.0  # The paper's gains (section 7).
NX = 19  # nq = 10 (quaternion base) + nv = 9.


def _rotation(rng) -> np.ndarray:
    Q, R = np.linalg.qr(rng.normal(size=(3, 3)))
    Q = Q * np.sign(np.diag(R))
    return Q * np.linalg.det(Q)


def _spd(rng, eigenvalues) -> np.ndarray:
    R = _rotation(rng)
    return R @ np.diag(eigenvalues) @ R.T


# A non-diagonal, anisotropic, non-commuting SPD pair (so the error modes do not decouple).
_ANISO_RNG = np.random.default_rng(8)
KP_ANISO = _spd(_ANISO_RNG, [4.0, 10.0, 25.0])
KD_ANISO = _spd(_ANISO_RNG, [12.0, 30.0, 60.0])


class _Model:
    """The test's own plant (not the controller's) and the quantities it checks with."""

    def __init__(self):
        self.plant = make_satellite_plant()
        self.context = self.plant.CreateDefaultContext()
        self.E = end_effector_frame(self.plant)
        self.W = self.plant.world_frame()
        self.B = self.plant.MakeActuationMatrix()

    def set_state(self, x):
        self.plant.SetPositionsAndVelocities(self.context, x)

    def y_ydot(self):
        p, c, E, W = self.plant, self.context, self.E, self.W
        J = p.CalcJacobianTranslationalVelocity(c, JacobianWrtVariable.kV, E, np.zeros(3), W, W)
        y = p.CalcPointsPositions(c, E, np.zeros(3), W)[:, 0]
        return y, J @ p.GetVelocities(c)

    def yddot(self, u):
        """ÿ = J v̇ + J̇ v with v̇ from the plant's own forward dynamics under actuation u."""
        p, c, E, W = self.plant, self.context, self.E, self.W
        p.get_actuation_input_port().FixValue(c, u)
        vdot = p.get_generalized_acceleration_output_port().Eval(c)
        J = p.CalcJacobianTranslationalVelocity(c, JacobianWrtVariable.kV, E, np.zeros(3), W, W)
        Jdot_v = p.CalcBiasTranslationalAcceleration(
            c, JacobianWrtVariable.kV, E, np.zeros(3), W, W
        )[:, 0]
        return J @ vdot + Jdot_v

    def G_bar(self):
        p, c, E, W = self.plant, self.context, self.E, self.W
        J = p.CalcJacobianTranslationalVelocity(c, JacobianWrtVariable.kV, E, np.zeros(3), W, W)
        return J @ np.linalg.solve(p.CalcMassMatrix(c), self.B)

    def paper_coordinates(self, x):
        """The paper's (q, q̇) (Euler XYZ base) of the Drake state x."""
        self.set_state(x)
        p, c = self.plant, self.context
        X_WB = p.EvalBodyPoseInWorld(c, p.GetBodyByName("base"))
        v = x[10:]
        return paper_reference.paper_coordinates(
            X_WB.translation(), X_WB.rotation().matrix(), v[0:3], v[3:6], x[7:10], v[6:9]
        )


def _evaluate(controller, context, x, desired):
    controller.GetInputPort("estimated_state").FixValue(context, x)
    controller.GetInputPort("desired_trajectory").FixValue(context, desired)
    return (
        controller.GetOutputPort("actuation").Eval(context).copy(),
        controller.GetOutputPort("tracking_error").Eval(context).copy(),
        controller.GetOutputPort("condition_number").Eval(context)[0],
    )


def _random_states(rng, count, *, max_cond=1e3):
    """Random unit quaternion, base pose and twist, joint angles and rates; states with
    cond(Ḡ) > max_cond (near a dynamic singularity) are redrawn, so that rounding, amplified
    by cond(Ḡ), stays far below the tolerances."""
    model = _Model()
    states = []
    while len(states) < count:
        quaternion = rng.normal(size=4)
        x = np.concatenate(
            [
                quaternion / np.linalg.norm(quaternion),
                rng.uniform(-1.0, 1.0, 3),  # p_WB [m]
                rng.uniform(-np.pi, np.pi, 3),  # q_r [rad]
                rng.normal(0.0, 0.3, 3),  # w_WB [rad/s]
                rng.normal(0.0, 0.3, 3),  # v_WB [m/s]
                rng.normal(0.0, 0.5, 3),  # q̇_r [rad/s]
            ]
        )
        model.set_state(x)
        if np.linalg.cond(model.G_bar()) <= max_cond:
            states.append(x)
    return states


def _random_desired(rng, model):
    """A random desired [y_d; ẏ_d; ÿ_d] near the current output, and that output (y, ẏ) from
    the test's own plant, from which the test computes v_cmd (eq. 39) itself."""
    y, ydot = model.y_ydot()
    desired = np.concatenate(
        [y + rng.normal(0, 0.1, 3), ydot + rng.normal(0, 0.1, 3), rng.normal(0, 1.0, 3)]
    )
    return desired, y, ydot


@pytest.mark.parametrize("gains", [(KP, KD), (KP_ANISO, KD_ANISO)], ids=["paper", "aniso"])
def test_linearisation_exact(gains):
    """Eq. (38): with the controller's u, the plant's true ÿ equals v_cmd, at 60 random states.

    Tolerance 2e-11 m/s²: |v_cmd| <= 17 m/s² here; the two sides differ only by rounding in
    M⁻¹ and Ḡ⁻¹, amplified by cond(Ḡ) (6 to 480 here, redrawn above 1e3): ~1e3 · 1e-16 · 17.
    Measured 6.3e-13 (paper gains), 8.0e-13 (anisotropic): a margin of 25.
    """
    Kp, Kd = (np.eye(3) * g if np.isscalar(g) else g for g in gains)
    rng = np.random.default_rng(1)
    model = _Model()
    controller = paper_controller(plant=make_satellite_plant(), kp=gains[0], kd=gains[1])
    context = controller.CreateDefaultContext()
    worst = 0.0
    for x in _random_states(rng, 60):
        model.set_state(x)
        desired, y, ydot = _random_desired(rng, model)
        e, edot = y - desired[:3], ydot - desired[3:6]
        v_cmd = desired[6:9] - Kd @ edot - Kp @ e
        u, err, cond = _evaluate(controller, context, x, desired)
        np.testing.assert_allclose(err, np.concatenate([e, edot]), rtol=0, atol=1e-14)
        assert 1.0 <= cond <= 1e3
        worst = max(worst, np.abs(model.yddot(u) - v_cmd).max())
    assert worst < 2e-11, worst


def test_torque_matches_paper_reference():
    """u equals the paper's u = Ḡ⁻¹(v - F) (eqs. 36-37) computed by the numpy reference model
    (pseudoinertias, Christoffel C, Euler XYZ coordinates), and cond(Ḡ) agrees, at 60 random
    states mapped to the paper's coordinates.

    Tolerance 5e-13 relative: both are exact up to rounding; the Euler-angle coordinates add the
    conditioning of the Euler-rate matrix (states near gimbal lock, |cos β| < 0.1, would be
    skipped; none are with this seed). Measured 2.1e-14 (u) and 2.0e-14 (cond): a margin of 24.
    """
    rng = np.random.default_rng(2)
    model = _Model()
    controller = paper_controller(plant=make_satellite_plant(), kp=KP, kd=KD)
    context = controller.CreateDefaultContext()
    worst_u = worst_cond = 0.0
    checked = 0
    for x in _random_states(rng, 70):
        q, qdot = model.paper_coordinates(x)
        if abs(np.cos(q[4])) < 0.1:
            continue
        desired, y, ydot = _random_desired(rng, model)
        v_cmd = desired[6:9] - KD * (ydot - desired[3:6]) - KP * (y - desired[:3])
        u, _, cond = _evaluate(controller, context, x, desired)
        u_ref, G_bar_ref = paper_reference.decoupling_torque(q, qdot, v_cmd)
        worst_u = max(worst_u, np.linalg.norm(u - u_ref) / np.linalg.norm(u_ref))
        worst_cond = max(worst_cond, abs(cond / np.linalg.cond(G_bar_ref) - 1.0))
        checked += 1
    assert checked >= 50
    assert worst_u < 5e-13, worst_u
    assert worst_cond < 5e-13, worst_cond


# ---------------------------------------------------------------------------------------------
# Closed loop
# ---------------------------------------------------------------------------------------------


class _Circle(LeafSystem):
    """The paper's circle (section 7) as [y_d, ẏ_d, ÿ_d], analytically."""

    def __init__(self, radius=0.5, omega=0.03 * np.pi, center=(2.3, 0.1, 0.0)):
        super().__init__()
        self._r, self._w, self._c = radius, omega, np.array(center)
        self.DeclareVectorOutputPort(
            "y_d", 9, self._calc, prerequisites_of_calc={self.time_ticket()}
        )

    def evaluate(self, t):
        r, w = self._r, self._w
        cs = np.array([np.cos(w * t), np.sin(w * t), 0.0])
        sc = np.array([-np.sin(w * t), np.cos(w * t), 0.0])
        return np.concatenate([self._c + r * cs, r * w * sc, -r * w * w * cs])

    def _calc(self, context, output):
        output.SetFromVector(self.evaluate(context.get_time()))


# The arm starts at rest, off the path: |e(0)| = 1.7 m, a large transient; along it cond(Ḡ)
# stays <= 16 (paper gains) and <= 25 (anisotropic gains below).
# (Other anisotropic pairs drive this large transient through a dynamic singularity.)
Q_R0 = (0.2, -1.3, 0.4)
# RK3 with error control at accuracy 1e-6: integration error ~5e-9 m (measured), well under the
# 1e-6 m asserted; accuracy 1e-3 gives ~9e-6 m and fails (test_closed_loop_needs_...).
CONFIG = SimulatorConfig(
    integration_scheme="runge_kutta3", accuracy=1e-6, max_step_size=0.1, use_error_control=True
)


def _closed_loop(*, kp, kd, mode="continuous", duration, config=CONFIG, log_period=0.1, q_r0=Q_R0):
    """Plant ← controller (fed the TRUE state) ← circle; logs the controller's tracking error and
    the plant state and cond(Ḡ). Returns (t, [e; ė], x, cond)."""
    builder = DiagramBuilder()
    plant, _ = add_satellite(builder)
    for name, angle in zip(JOINT_NAMES, q_r0, strict=True):
        plant.GetJointByName(name).set_default_angle(angle)
    controller = builder.AddSystem(
        paper_controller(plant=make_satellite_plant(), kp=kp, kd=kd, mode=mode)
    )
    circle = builder.AddSystem(_Circle())
    builder.Connect(circle.get_output_port(), controller.GetInputPort("desired_trajectory"))
    builder.Connect(plant.get_state_output_port(), controller.GetInputPort("estimated_state"))
    builder.Connect(controller.GetOutputPort("actuation"), plant.get_actuation_input_port())
    error_log = LogVectorOutput(controller.GetOutputPort("tracking_error"), builder, log_period)
    cond_log = LogVectorOutput(controller.GetOutputPort("condition_number"), builder, log_period)
    state_log = LogVectorOutput(plant.get_state_output_port(), builder, log_period)
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(config, simulator)
    simulator.AdvanceTo(duration)
    context = simulator.get_context()
    errors, states = error_log.FindLog(context), state_log.FindLog(context)
    return errors.sample_times(), errors.data(), states.data(), cond_log.FindLog(context).data()[0]


def _error_closed_form(Kp, Kd, e0, edot0, t):
    """e(t) solving ë + Kd ė + Kp e = 0 exactly: z = [e; ė], ż = A z, z(t) = V exp(Λt) V⁻¹ z0
    (A is diagonalisable for these gains; general SPD pairs need not commute, so the
    second-order modes need not decouple). Returns shape (3, len(t))."""
    A = np.block([[np.zeros((3, 3)), np.eye(3)], [-Kp, -Kd]])
    lam, V = np.linalg.eig(A)
    c = np.linalg.solve(V, np.concatenate([e0, edot0]))
    return np.real((V[:3] * c) @ np.exp(np.outer(lam, t)))


def test_closed_form_helper_matches_scalar_solution():
    """The helper against the textbook overdamped solution (poles -0.2, -49.8 for 10, 50)."""
    l1, l2 = np.roots([1.0, KD, KP])
    t = np.linspace(0, 30, 301)
    e0, ed0 = np.array([0.3, -0.2, 0.1]), np.array([0.05, 0.0, -1.0])
    c1 = (ed0 - l2 * e0) / (l1 - l2)
    c2 = (l1 * e0 - ed0) / (l1 - l2)
    expected = np.outer(c1, np.exp(l1 * t)) + np.outer(c2, np.exp(l2 * t))
    actual = _error_closed_form(KP * np.eye(3), KD * np.eye(3), e0, ed0, t)
    np.testing.assert_allclose(actual, expected, rtol=0, atol=2e-14)


@pytest.mark.parametrize("gains", [(KP, KD), (KP_ANISO, KD_ANISO)], ids=["paper", "aniso"])
def test_closed_loop_error_follows_linear_dynamics(gains):
    """Continuous mode, no noise, true state fed back: e(t) = closed form to 1e-6 m over 30 s.

    Needs the integrator's global error well below 1e-6 m. Measured max |e - e_exact| with RK3
    and error control (paper gains / anisotropic): accuracy 1e-3: 9.0e-6 / 3.4e-6 m (fails,
    see the next test); 1e-4: 4.9e-7 / 4.1e-7 (a margin of only 2); 1e-5: 5.7e-8 / 5.5e-8;
    1e-6 (chosen): 4.7e-9 / 5.9e-9, a margin of 200 for ~0.5 s of simulation. RK5 buys
    nothing here (accuracy 1e-6: 2.5e-7 m, 50 times worse, for 1.1x the derivative evaluations).
    """
    kp, kd = gains
    if not np.isscalar(kp):  # the error modes do not decouple: a real test of matrix gains
        assert np.linalg.norm(kp @ kd - kd @ kp) > 1.0
    t, err, _, cond = _closed_loop(kp=kp, kd=kd, duration=30.0)
    assert cond.max() < 30  # well away from dynamic singularities (the guard is at 1e4)
    Kp, Kd = (np.eye(3) * g if np.isscalar(g) else g for g in gains)
    assert t[0] == 0.0 and t[-1] == pytest.approx(30.0)
    assert np.linalg.norm(err[:3, 0]) > 1.0  # a real transient
    exact = _error_closed_form(Kp, Kd, err[:3, 0], err[3:, 0], t)
    assert np.abs(err[:3] - exact).max() < 1e-6


def test_closed_loop_needs_the_chosen_accuracy():
    """The setting is not arbitrary: RK3 at accuracy 1e-3 misses the 1e-6 m bound (~9e-6 m)."""
    loose = SimulatorConfig(
        integration_scheme="runge_kutta3", accuracy=1e-3, max_step_size=0.1, use_error_control=True
    )
    t, err, _, _ = _closed_loop(kp=KP, kd=KD, duration=30.0, config=loose)
    exact = _error_closed_form(KP * np.eye(3), KD * np.eye(3), err[:3, 0], err[3:, 0], t)
    assert np.abs(err[:3] - exact).max() > 1e-6


def _trapezoid(y, x):
    """∫ y dx along the first axis (numpy 1.x has no np.trapezoid, 2.x no np.trapz)."""
    dx = np.diff(x).reshape((-1,) + (1,) * (np.ndim(y) - 1))
    return np.sum(0.5 * (y[1:] + y[:-1]) * dx, axis=0)


def _impulse_response(t):
    """g(τ) of ë + Kd ė + Kp e = δ for the paper's scalar gains: e = ∫ g(t - s) δ(s) ds,
    g >= 0 (overdamped) and ∫ g = 1/Kp."""
    l1, l2 = np.roots([1.0, KD, KP])
    return (np.exp(l1 * t) - np.exp(l2 * t)) / (l1 - l2)


@pytest.mark.slow
def test_sampled_agrees_with_continuous_within_derived_bound():
    """The 1 ms zero-order hold against the continuous law, over 5 s from the same state.

    Derivation. In a tick [t_k, t_k + h) the plant gets u_k = u_c(x(t_k), t_k), so
    ÿ = F + Ḡ u_k = v_c + δ with v_c = ÿ_d - Kd ė - Kp e (the continuous law at the current
    state) and δ(t) = Ḡ (u_k - u_c(t)) = -(t - t_k) a(t) + O(h²), a = Ḡ u̇_c. The difference
    Δ = e_sampled - e_continuous then obeys Δ̈ + Kd Δ̇ + Kp Δ = δ with Δ(0) = Δ̇(0) = 0, so
    Δ(t) = ∫ g(t - s) δ(s) ds and, as 0 <= t - t_k < h and g >= 0,

        |Δ(t)| <= B(t) = h ∫₀ᵗ g(t - s) |a(s)| ds   (to first order in h).

    The mean of the sawtooth t - t_k is h/2, so when a keeps its direction |Δ| ≈ B/2: the first
    -order prediction Δ ≈ -(h/2) ∫ g(t - s) a(s) ds. a is computed along the continuous run with
    the controller and the plant (u̇_c by central differences along ẋ). Measured:
    max|Δ| = 1.9e-4 m (at 0.15 s), max B = 3.8e-4 m, prediction error ~1e-6 m (0.5 %).
    (The cruder sup bound h sup|a| / Kp is 0.1 m: 500 times too loose to be a check.)
    """
    h = 1e-3
    duration = 5.0
    tc, _, xc, _ = _closed_loop(kp=KP, kd=KD, duration=duration, log_period=h)
    ts, _, xs, _ = _closed_loop(kp=KP, kd=KD, mode="sampled", duration=duration, log_period=h)
    np.testing.assert_array_equal(tc, ts)
    # Every sample in the fast transient, then every 10th: a(t) is smooth and small afterwards.
    keep = np.flatnonzero((tc < 0.5) | (np.arange(len(tc)) % 10 == 0))
    t = tc[keep]
    model = _Model()
    circle = _Circle()
    controller = paper_controller(plant=make_satellite_plant(), kp=KP, kd=KD)
    context = controller.CreateDefaultContext()

    def error(x, ti):
        model.set_state(x)
        return model.y_ydot()[0] - circle.evaluate(ti)[:3]

    def u_c(x, ti):
        return _evaluate(controller, context, x, circle.evaluate(ti))[0]

    delta = np.empty((len(t), 3))
    a = np.empty((len(t), 3))
    eps = 1e-6  # central differences: truncation ~eps² |u⃛|, rounding ~1e-16 |u| / eps.
    for i, k in enumerate(keep):
        x, ti = xc[:, k], tc[k]
        delta[i] = error(xs[:, k], ti) - error(x, ti)
        u = u_c(x, ti)
        model.set_state(x)
        model.plant.get_actuation_input_port().FixValue(model.context, u)
        xdot = model.plant.EvalTimeDerivatives(model.context).CopyToVector()
        udot = (u_c(x + eps * xdot, ti + eps) - u_c(x - eps * xdot, ti - eps)) / (2 * eps)
        model.set_state(x)
        a[i] = model.G_bar() @ udot
    bound = np.empty(len(t))
    predicted = np.empty((len(t), 3))
    for i in range(len(t)):
        g = _impulse_response(t[i] - t[: i + 1])
        bound[i] = h * _trapezoid(g * np.linalg.norm(a[: i + 1], axis=1), t[: i + 1])
        predicted[i] = -h / 2 * _trapezoid(g[:, None] * a[: i + 1], t[: i + 1])
    measured = np.linalg.norm(delta, axis=1)
    # O(h²) terms and the quadrature: 1 % of the peak, far below the factor 2 of slack.
    assert np.all(measured <= bound + 0.01 * bound.max())
    assert measured.max() > 0.4 * bound.max()  # ≈ 1/2: the bound is tight, not vacuous
    assert np.linalg.norm(delta - predicted, axis=1).max() < 0.05 * measured.max()
    assert 1e-5 < measured.max() < 1e-3  # an O(h) effect: (h/2) |a| ~ 1e3 m/s³ filtered by g


# ---------------------------------------------------------------------------------------------
# Sampled mode, ports, caching
# ---------------------------------------------------------------------------------------------


def _loop_with_fixed_desired(*, mode, q_r0=Q_R0, desired=None, max_condition_number=1e4):
    builder = DiagramBuilder()
    plant, _ = add_satellite(builder)
    for name, angle in zip(JOINT_NAMES, q_r0, strict=True):
        plant.GetJointByName(name).set_default_angle(angle)
    controller = builder.AddSystem(
        paper_controller(
            plant=make_satellite_plant(), mode=mode, max_condition_number=max_condition_number
        )
    )
    desired = _Circle().evaluate(0.0) if desired is None else desired
    source = builder.AddSystem(ConstantVectorSource(desired))
    builder.Connect(source.get_output_port(), controller.GetInputPort("desired_trajectory"))
    builder.Connect(plant.get_state_output_port(), controller.GetInputPort("estimated_state"))
    builder.Connect(controller.GetOutputPort("actuation"), plant.get_actuation_input_port())
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(CONFIG, simulator)
    return simulator, plant, controller, desired


def test_sampled_holds_from_initialization():
    """The initialization event fills the hold at t = 0 (no zero torque before the first tick),
    and the output stays constant inside a tick while the state moves."""
    simulator, plant, controller, desired = _loop_with_fixed_desired(mode="sampled")
    simulator.Initialize()
    root = simulator.get_context()
    x0 = plant.GetMyContextFromRoot(root).get_continuous_state_vector().CopyToVector()
    reference = paper_controller(plant=make_satellite_plant())
    reference_context = reference.CreateDefaultContext()
    u0, e0, cond0 = _evaluate(reference, reference_context, x0, desired)
    sigma0 = reference.GetOutputPort("min_singular_value").Eval(reference_context)[0]
    assert 0.0 < sigma0 < np.inf
    u_held = controller.GetOutputPort("actuation").Eval(controller.GetMyContextFromRoot(root))
    assert np.linalg.norm(u0) > 1.0
    np.testing.assert_array_equal(u_held, u0)
    simulator.AdvanceTo(0.6e-3)
    controller_context = controller.GetMyContextFromRoot(root)
    x = plant.GetMyContextFromRoot(root).get_continuous_state_vector().CopyToVector()
    assert np.abs(x - x0).max() > 1e-8
    u_now = _evaluate(reference, reference.CreateDefaultContext(), x, desired)[0]
    assert np.abs(u_now - u0).max() > 1e-6
    np.testing.assert_array_equal(
        controller.GetOutputPort("actuation").Eval(controller_context), u0
    )
    np.testing.assert_array_equal(
        controller.GetOutputPort("tracking_error").Eval(controller_context), e0
    )
    np.testing.assert_array_equal(
        controller.GetOutputPort("condition_number").Eval(controller_context), [cond0]
    )
    np.testing.assert_array_equal(
        controller.GetOutputPort("min_singular_value").Eval(controller_context), [sigma0]
    )


def test_ports_sized_from_plant():
    plant = make_satellite_plant()
    # The tests index x = [q; v] directly: quaternion, p_WB, q_r, then w_WB, v_WB, q̇_r.
    assert joint_position_indices(plant).tolist() == [7, 8, 9]
    controller = paper_controller(plant=plant)
    assert controller.num_input_ports() == 2 and controller.num_output_ports() == 4
    sizes = {
        "estimated_state": plant.num_multibody_states(),
        "desired_trajectory": 9,
    }
    for name, size in sizes.items():
        assert controller.GetInputPort(name).size() == size
    assert plant.num_multibody_states() == NX != 2 * plant.num_positions()
    assert controller.GetOutputPort("actuation").size() == plant.num_actuators() == 3
    assert controller.GetOutputPort("tracking_error").size() == 6
    assert controller.GetOutputPort("condition_number").size() == 1
    assert controller.GetOutputPort("min_singular_value").size() == 1
    assert controller.get_estimated_state_input_port().get_name() == "estimated_state"
    assert controller.get_actuation_output_port().get_name() == "actuation"
    assert controller.get_min_singular_value_output_port().get_name() == "min_singular_value"


def test_wrong_sized_inputs_are_refused():
    """Drake refuses them with messages naming the port and both sizes."""
    controller = paper_controller(plant=make_satellite_plant())
    context = controller.CreateDefaultContext()
    with pytest.raises(RuntimeError, match=r"size=19 for input port 'estimated_state'.*size=10"):
        controller.GetInputPort("estimated_state").FixValue(context, np.zeros(10))
    builder = DiagramBuilder()
    controller = builder.AddSystem(paper_controller(plant=make_satellite_plant()))
    source = builder.AddSystem(ConstantVectorSource(np.zeros(6)))
    with pytest.raises(
        RuntimeError,
        match=r"Mismatched vector sizes.*\(size 6\) to input port desired_traj.*size 9",
    ):
        builder.Connect(source.get_output_port(), controller.GetInputPort("desired_trajectory"))


class _CountingController(InputOutputDecouplingController):
    def __init__(self, **kwargs):
        self.calls = 0
        super().__init__(**kwargs)

    def _calc_result(self, context, value):
        self.calls += 1
        super()._calc_result(context, value)


def test_computed_once_per_input_change_not_per_time():
    settings = io_decoupling_arguments(IoDecoupling(mode="continuous"))
    controller = _CountingController(plant=make_satellite_plant(), **settings)
    context = controller.CreateDefaultContext()
    x = _random_states(np.random.default_rng(3), 1)[0]
    desired = _Circle().evaluate(0.0)
    _evaluate(controller, context, x, desired)
    assert controller.calls == 1  # three outputs, one computation
    context.SetTime(1.0)
    _ = [controller.get_output_port(i).Eval(context) for i in range(controller.num_output_ports())]
    assert controller.calls == 1  # time alone does not invalidate it
    controller.GetInputPort("desired_trajectory").FixValue(context, desired + 0.01)
    controller.GetOutputPort("actuation").Eval(context)
    assert controller.calls == 2


def test_each_context_has_its_own_plant_context():
    """Two contexts (e.g. two simulators) do not share the internal plant context."""
    controller = paper_controller(plant=make_satellite_plant())
    x1, x2 = _random_states(np.random.default_rng(4), 2)
    desired = _Circle().evaluate(0.0)
    context1 = controller.CreateDefaultContext()
    u1 = _evaluate(controller, context1, x1, desired)[0]
    context2 = context1.Clone()
    u2 = _evaluate(controller, context2, x2, desired)[0]
    assert np.abs(u1 - u2).max() > 1e-3
    # Re-evaluating context1 after context2 changed state still gives u1, recomputed or not.
    controller.GetInputPort("desired_trajectory").FixValue(context1, desired)
    np.testing.assert_array_equal(controller.GetOutputPort("actuation").Eval(context1), u1)


def test_sampled_contexts_do_not_share_the_workspace():
    """Sampled mode computes into a per-context scratch workspace (its own plant context): two
    contexts updated in turn from different states each hold their own state's torque, and
    each workspace's plant context still holds its own state after the other's update."""
    plant = make_satellite_plant()
    controller = paper_controller(plant=plant, mode="sampled")
    reference = paper_controller(plant=make_satellite_plant())
    states = _random_states(np.random.default_rng(5), 2)
    desired = _Circle().evaluate(0.0)
    expected = [
        _evaluate(reference, reference.CreateDefaultContext(), x, desired)[0] for x in states
    ]
    contexts = [controller.CreateDefaultContext(), controller.CreateDefaultContext()]
    for context, x in zip(contexts, states, strict=True):
        controller.GetInputPort("estimated_state").FixValue(context, x)
        controller.GetInputPort("desired_trajectory").FixValue(context, desired)
    updates = [controller.EvalUniquePeriodicDiscreteUpdate(c) for c in contexts]
    for update, u in zip(updates, expected, strict=True):
        np.testing.assert_allclose(update.get_vector(0).value(), u, rtol=1e-14, atol=1e-12)
    # The workspace is internal; reading it is the only way to see that it is not shared.
    for context, x in zip(contexts, states, strict=True):
        workspace = controller._workspace_cache.Eval(context)
        np.testing.assert_array_equal(plant.GetPositionsAndVelocities(workspace.plant_context), x)


def test_a_cloned_sampled_context_holds_its_own_next_values():
    """The hold writes every group of its next values (the four parts and z) into the
    workspace's DiscreteValues before setting them in one call (SetFrom sets every group): in
    a context and its clone, updated from different states, z_1 = z_0 + h e_0 of each one's own
    e, and the original, recomputed after its clone, gives its own values again."""
    h, ki = 1e-3, 5.0
    controller = paper_controller(plant=make_satellite_plant(), mode="sampled", ki=ki)
    x1, x2 = _random_states(np.random.default_rng(8), 2)
    desired = _Circle().evaluate(0.0)
    context1 = controller.CreateDefaultContext()
    controller.GetInputPort("desired_trajectory").FixValue(context1, desired)
    controller.GetInputPort("estimated_state").FixValue(context1, x1)
    first = controller.EvalUniquePeriodicDiscreteUpdate(context1)
    first = [first.get_vector(i).CopyToVector() for i in range(5)]
    context2 = context1.Clone()
    controller.GetInputPort("estimated_state").FixValue(context2, x2)
    second = controller.EvalUniquePeriodicDiscreteUpdate(context2)
    second = [second.get_vector(i).CopyToVector() for i in range(5)]
    assert np.abs(first[0] - second[0]).max() > 1e-3  # another state, another torque
    controller.GetInputPort("estimated_state").FixValue(context1, x1.copy())  # recompute
    again = controller.EvalUniquePeriodicDiscreteUpdate(context1)
    for i in range(5):
        np.testing.assert_array_equal(again.get_vector(i).CopyToVector(), first[i])
    for held in (first, second):  # z_1 = z_0 + h e_0, z_0 = 0; e from the same update
        np.testing.assert_array_equal(held[4], h * held[1][:3])


# ---------------------------------------------------------------------------------------------
# Dynamic singularities
# ---------------------------------------------------------------------------------------------


def _singular_q3():
    """q3 where det Ḡ = 0 with q1 = q2 = 0 (links 1 and 2 aligned), by bisection on the
    independent reference model's Ḡ. The fully stretched arm (q3 = 0 too) is NOT singular for
    the free-floating system (cond ~ 30: the base's reaction moves the end effector radially);
    the dynamic singularity sits at q3 ≈ -1.444 rad."""

    def det(q3):
        q = np.array([0, 0, 0, 0, 0, 0, 0, 0, q3])
        return np.linalg.det(paper_reference.decoupling_torque(q, np.zeros(9), np.zeros(3))[1])

    a, b = -1.6, -1.3
    assert np.sign(det(a)) != np.sign(det(b))
    for _ in range(60):
        m = 0.5 * (a + b)
        a, b = (m, b) if np.sign(det(m)) == np.sign(det(a)) else (a, m)
    return 0.5 * (a + b)


def _state(q_r):
    x = np.zeros(NX)
    x[0] = 1.0
    x[7:10] = q_r
    return x


def test_singularity_guard_at_constructed_configuration():
    q3 = _singular_q3()
    controller = paper_controller(plant=make_satellite_plant())
    context = controller.CreateDefaultContext()
    context.SetTime(2.5)
    desired = _Circle().evaluate(0.0)
    # The stretched arm is regular; the constructed configuration is singular.
    assert _evaluate(controller, context, _state([0, 0, 0]), desired)[2] < 100
    with pytest.raises(SingularityError) as info:
        _evaluate(controller, context, _state([0.0, 0.0, q3]), desired)
    message = str(info.value)
    assert isinstance(info.value, RuntimeError)
    assert message.startswith("InputOutputDecouplingController at t = 2.5 s: dynamic singularity")
    assert message.endswith(f"; estimated joint positions q_r = [0.000000, 0.000000, {q3:.6f}]")
    cond = float(message.split("cond(Gbar) = ")[1].split()[0])
    assert cond > 1e10  # exactly singular up to rounding of the bisected angle
    assert "max_condition_number = 10000" in message
    # Just off it, a permissive guard lets it through, with a huge (but finite) cond.
    permissive = paper_controller(plant=make_satellite_plant(), max_condition_number=1e12)
    cond_near = _evaluate(
        permissive, permissive.CreateDefaultContext(), _state([0, 0, q3 + 1e-6]), desired
    )[2]
    assert 1e5 < cond_near < 1e12


def test_non_finite_input_is_refused():
    controller = paper_controller(plant=make_satellite_plant())
    context = controller.CreateDefaultContext()
    desired = _Circle().evaluate(0.0)
    desired[6] = np.nan
    with pytest.raises(SingularityError, match=r"t = 0 s: non-finite result .* \(desired"):
        _evaluate(controller, context, _state(Q_R0), desired)
    x = _state(Q_R0)
    x[15] = np.inf
    with pytest.raises(SingularityError, match=r"non-finite estimated state .*inf"):
        _evaluate(controller, context, x, _Circle().evaluate(0.0))


@pytest.mark.parametrize(("mode", "max_cond"), [("continuous", 1e4), ("sampled", 100.0)])
def test_singularity_surfaces_from_simulator(mode, max_cond):
    """Driving the end effector to an unreachable point stretches the arm into a dynamic
    singularity: AdvanceTo raises SingularityError with the time and the joint angles.

    Sampled mode checks cond(Ḡ) only at the ticks; near the singular surface the held torque
    moves the arm across the cond > 1e4 band within one 1 ms tick (measured: cond 144 at one
    tick, 12 at the next, |u| 6e5 N·m, and the integrator then crawls), so the sampled case uses
    a guard of 100, which the ticks cannot jump.
    """
    target = np.concatenate([[10.0, 0.0, 0.0], np.zeros(6)])
    simulator, *_ = _loop_with_fixed_desired(
        mode=mode, desired=target, max_condition_number=max_cond
    )
    # Without the guard the huge torques make the integrator crawl: fail instead of hanging.
    # (Naming the Python controller as the failed system segfaults pydrake: name the diagram.)
    start = time.perf_counter()

    def monitor(context):
        if time.perf_counter() - start > 20.0:
            message = "no SingularityError after 20 s of wall time"
            return EventStatus.Failed(simulator.get_system(), message)
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    with pytest.raises(SingularityError) as info:
        simulator.AdvanceTo(2.0)
    message = str(info.value)
    t = float(message.split("at t = ")[1].split()[0])
    assert 0.1 < t < 2.0
    assert "dynamic singularity: cond(Gbar) = " in message and "q_r = [" in message
    assert f"exceeds max_condition_number = {max_cond:g}" in message
    if mode == "sampled":
        # Raised at a tick: the message prints t to 9 digits, so a tick k ms parses to the
        # double nearest k·1e-3, as does round(t / 1e-3) · 1e-3 (measured equal; 2e-15: an ulp
        # is 1.1e-16 at 0.4 s, 4.4e-16 below 2 s; off a tick, t is >= 1e-9 away).
        assert round(t / 1e-3) * 1e-3 == pytest.approx(t, abs=2e-15)


# ---------------------------------------------------------------------------------------------
# Arguments
# ---------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("kp", "expected"),
    [
        (10, 10 * np.eye(3)),
        ([1, 2, 3], np.diag([1.0, 2.0, 3.0])),
        (KP_ANISO, KP_ANISO),
    ],
)
def test_gain_forms(kp, expected):
    controller = paper_controller(plant=make_satellite_plant(), kp=kp, kd=kp)
    np.testing.assert_allclose(controller.kp, expected, rtol=1e-15)
    np.testing.assert_allclose(controller.kd, expected, rtol=1e-15)
    assert controller.mode == "continuous" and controller.control_period == 1e-3


def test_gain_matrix():
    # The one check of gains (the controller's arguments and the scenario files).
    np.testing.assert_array_equal(gain_matrix(4), 4.0 * np.eye(3))
    np.testing.assert_array_equal(gain_matrix([1, 2, 3]), np.diag([1.0, 2.0, 3.0]))
    K = [[2.0, 0.5, 0.0], [0.5, 2.0, 0.0], [0.0, 0.0, 1.0]]
    np.testing.assert_array_equal(gain_matrix(K), K)
    assert gain_matrix(np.array(4)).dtype == float
    with pytest.raises(ValueError, match=r"^controller\.kp = \[1, 2\] has shape \(2,\); expected"):
        gain_matrix([1, 2], name="controller.kp")
    with pytest.raises(ValueError, match=r"^gain = True is not numeric"):
        gain_matrix(True)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kp": 0.0}, r"kp = 0.0 is not positive;"),
        ({"kd": -50.0}, r"kd = -50.0 is not positive;"),
        ({"kp": np.nan}, r"kp = nan is not finite"),
        ({"kd": [1.0, np.inf, 1.0]}, r"kd = .* is not finite"),
        ({"kp": [1.0, 2.0]}, r"kp = \[1.0, 2.0\] has shape \(2,\)"),
        ({"kp": np.eye(4)}, r"kp = \[\[1.0, .* has shape \(4, 4\)"),
        ({"kd": [1.0, -2.0, 3.0]}, r"kd = \[1.0, -2.0, 3.0\] is not positive;"),
        ({"kp": [[1, 2, 0], [0, 1, 0], [0, 0, 1]]}, r"kp = .*not symmetric"),
        ({"kp": [[1, 2, 0], [2, 1, 0], [0, 0, 1]]}, r"kp = .*not positive definite .*eigenvalues"),
        ({"kp": "ten"}, r"kp = 'ten' is not numeric"),
        ({"mode": "discrete"}, r"mode = 'discrete'; expected one of \('continuous', 'sampled'\)"),
        ({"control_period": 0.0}, r"control_period = 0.0; expected a finite number > 0"),
        ({"control_period": -1e-3}, r"control_period = -0.001"),
        ({"control_period": np.inf}, r"control_period = inf"),
        ({"control_period": "1 ms"}, r"control_period = '1 ms'; expected a finite number > 0 s"),
        (
            {"max_condition_number": 1.0},
            r"max_condition_number = 1.0; expected a finite number > 1",
        ),
    ],
)
def test_invalid_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match) as info:
        paper_controller(plant=make_satellite_plant(), **kwargs)
    assert "expected" in str(info.value)  # says what is allowed


def test_invalid_plants():
    with pytest.raises(ValueError, match="expected a continuous plant"):
        paper_controller(plant=make_satellite_plant(time_step=1e-3))
    with pytest.raises(ValueError, match="not finalised"):
        paper_controller(plant=MultibodyPlant(0.0))
    with pytest.raises(ValueError, match="expected a MultibodyPlant"):
        paper_controller(plant=None)
