"""The integral term of the input-output decoupling controller (``ki``): v = ÿ_d - Kd ė - Kp e -
Ki z, z = ∫e dt, sampled (z_(k+1) = z_k + h e_k). Each check is against something the
controller does not compute: the closed form of e⃛ + Kd ë + Kp ė + Ki e = 0 (``expm`` of its
companion matrix), the exact sampled-data solution of the same linear loop (a recurrence in
numpy), the steady error Kp⁻¹ Ḡ d of a constant torque disturbance with Ḡ = J M⁻¹ B from the
test's own plant, and the paper's law (ki = 0) given ÿ_d - Ki z."""

import dataclasses
import itertools

import numpy as np
import pytest
from law_helpers import paper_controller
from pydrake.multibody.tree import JacobianWrtVariable
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, LogVectorOutput
from robot_models import random_state
from scipy.linalg import expm

from ffsat_drake.config import (
    ConfigError,
    EndEffector,
    IoDecoupling,
    Robot,
    Scenario,
    validate,
)
from ffsat_drake.io_decoupling import MODES
from ffsat_drake.plant import JOINT_NAMES, add_satellite, end_effector_frame, make_satellite_plant
from ffsat_drake.tasks import Task

KP, KD = 10.0, 50.0  # the paper's gains (section 7)
# One integral gain per output, all Routh-Hurwitz stable (Kd Kp = 500 > Ki): the slow poles of
# s³ + 50 s² + 10 s + Ki are -0.105, -0.096 (Ki = 0.5), -0.10 ± 0.10j (1), -0.10 ± 0.17j (2).
KI = np.array([0.5, 1.0, 2.0])
H = 1e-3  # the control period (the default)
Q_R0 = (0.6, -1.0, -0.3)  # the paper's initial joint angles
# As tests/test_io_decoupling.py: RK3 with error control at 1e-6 (there: ~5e-9 m over a 1.7 m
# transient; here the transients are centimetres).
CONFIG = SimulatorConfig(
    integration_scheme="runge_kutta3", accuracy=1e-6, max_step_size=0.1, use_error_control=True
)


class _Model:
    """The test's own plant (not the controller's): y and Ḡ = J M⁻¹ B in numpy."""

    def __init__(self):
        self.plant = make_satellite_plant()
        self.context = self.plant.CreateDefaultContext()
        self.E, self.W = end_effector_frame(self.plant), self.plant.world_frame()
        self.B = self.plant.MakeActuationMatrix()

    def initial_state(self) -> np.ndarray:
        context = self.plant.CreateDefaultContext()
        for name, angle in zip(JOINT_NAMES, Q_R0, strict=True):
            self.plant.GetJointByName(name).set_angle(context, angle)
        return self.plant.GetPositionsAndVelocities(context)

    def y(self, x) -> np.ndarray:
        self.plant.SetPositionsAndVelocities(self.context, x)
        return self.plant.CalcPointsPositions(self.context, self.E, np.zeros(3), self.W)[:, 0]

    def G_bar(self, x) -> np.ndarray:
        p, c = self.plant, self.context
        p.SetPositionsAndVelocities(c, x)
        kV, zero = JacobianWrtVariable.kV, np.zeros(3)
        J = p.CalcJacobianTranslationalVelocity(c, kV, self.E, zero, self.W, self.W)
        return J @ np.linalg.solve(p.CalcMassMatrix(c), self.B)


def _loop(*, ki, desired, kp=KP, kd=KD, disturbance=None, duration):
    """Plant ← sampled controller (the true state, a fixed desired point) ← the constant
    ``desired``; the plant gets u + ``disturbance`` (an Adder) if given. Logs the plant state at
    every tick. Returns (t, x, the controller's final z or None)."""
    builder = DiagramBuilder()
    plant, _ = add_satellite(builder)
    for name, angle in zip(JOINT_NAMES, Q_R0, strict=True):
        plant.GetJointByName(name).set_default_angle(angle)
    controller = builder.AddSystem(
        paper_controller(
            plant=make_satellite_plant(), kp=kp, kd=kd, ki=ki, mode="sampled", control_period=H
        )
    )
    source = builder.AddSystem(ConstantVectorSource(desired))
    builder.Connect(source.get_output_port(), controller.get_desired_trajectory_input_port())
    builder.Connect(plant.get_state_output_port(), controller.get_estimated_state_input_port())
    actuation = controller.get_actuation_output_port()
    if disturbance is not None:
        adder = builder.AddSystem(Adder(2, plant.num_actuators()))
        torque = builder.AddSystem(ConstantVectorSource(disturbance))
        builder.Connect(actuation, adder.get_input_port(0))
        builder.Connect(torque.get_output_port(), adder.get_input_port(1))
        actuation = adder.get_output_port()
    builder.Connect(actuation, plant.get_actuation_input_port())
    log = LogVectorOutput(plant.get_state_output_port(), builder, H)
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(CONFIG, simulator)
    simulator.AdvanceTo(duration)
    root = simulator.get_context()
    states = log.FindLog(root)
    context = controller.GetMyContextFromRoot(root)
    z = context.get_discrete_state(4).value().copy() if np.any(ki) else None
    return states.sample_times(), states.data(), z


def _companion(kp, kd, ki) -> np.ndarray:
    """A of s = [z, e, ė]: ż = e, ë = -Ki z - Kp e - Kd ė (one output)."""
    return np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-ki, -kp, -kd]])


def _closed_form(kp, kd, ki, s0, n, dt=H) -> np.ndarray:
    """e(k dt), k < n, of e⃛ + Kd ë + Kp ė + Ki e = 0 (one output) from s(0) = s0:
    s(k dt) = expm(A dt)^k s0 (= expm(A k dt) s0; stepping keeps it fast)."""
    step, s, out = expm(_companion(kp, kd, ki) * dt), np.asarray(s0, dtype=float), np.empty(n)
    for k in range(n):
        out[k] = s[1]
        s = step @ s
    return out


def _sampled(kp, kd, ki, e0, n, *, b=0.0, h=H) -> np.ndarray:
    """e_k (shape (outputs, n)) of the same linear loop as the sampled controller closes it,
    exactly: the tick at t_k = k h holds v_k = -Ki z_k - Kp e_k - Kd ė_k, and ÿ = v_k + b until
    the next one (b: a constant disturbance's Ḡ d), so e and ė advance as a double integrator
    under a constant; then z_(k+1) = z_k + h e_k. Starts at rest, z_0 = 0."""
    e, e_dot = np.array(e0, dtype=float), np.zeros(np.shape(e0))
    z, out = np.zeros(np.shape(e0)), np.empty((np.size(e0), n))
    for k in range(n):
        out[:, k] = e
        a = b - ki * z - kp * e - kd * e_dot
        z, e, e_dot = z + h * e, e + h * e_dot + 0.5 * h * h * a, e_dot + h * a
    return out


def test_helpers_against_textbook_solutions():
    """The closed form for ki = 0 is the two-exponential solution of ë + Kd ė + Kp e = 0; the
    sampled-data solution tends to it at first order in h (halving h halves the gap), which is
    the sampling deviation the closed-loop test allows."""
    t = np.arange(101) * 0.1
    l1, l2 = np.roots([1.0, KD, KP])
    e0 = 0.03
    textbook = e0 * (l2 * np.exp(l1 * t) - l1 * np.exp(l2 * t)) / (l2 - l1)
    closed_form = _closed_form(KP, KD, 0.0, [0.0, e0, 0.0], len(t), dt=0.1)
    np.testing.assert_allclose(closed_form, textbook, rtol=0, atol=1e-15)
    n = 3001
    exact = np.array([_closed_form(KP, KD, k, [0.0, e0, 0.0], n) for k in KI])
    gap_h = np.abs(_sampled(KP, KD, KI, np.full(3, e0), n) - exact).max(axis=1)
    gap_h2 = np.abs(_sampled(KP, KD, KI, np.full(3, e0), 2 * n - 1, h=H / 2)[:, ::2] - exact)
    np.testing.assert_allclose(gap_h / gap_h2.max(axis=1), 2.0, rtol=1e-3)  # measured 2.0002


def test_sampled_error_follows_the_closed_form():
    """Exact model, no noise, true state, a fixed desired point 3.7 cm from the start: over
    3 s the error obeys e⃛ + Kd ë + Kp ė + Ki e = 0 per output, up to the sampling.

    The sampled-data solution of the linear loop (:func:`_sampled`) is what the sampled law
    gives when the plant is exactly linearised between ticks; what it leaves out is the change
    of F and Ḡ within a tick (second order in the motion: doubling the offset measured 4.0 times
    the gap). Measured max |e - sampled| = 2.1e-9 m: tolerance 2e-8 m. The sampling itself
    (sampled-data solution against the closed form) is 9.8e-7 to 2.9e-6 m here, first order in
    h (the helper test), so the closed form is met to that plus 2e-8 m; the integral term's
    effect (against the PD closed form) is 0.9e-3 to 1.2e-3 m, 300 times the sampling's.
    """
    model = _Model()
    y0 = model.y(model.initial_state())
    offset = np.array([0.03, -0.02, 0.01])
    desired = np.concatenate([y0 + offset, np.zeros(6)])
    t, x, _ = _loop(ki=KI, desired=desired, duration=3.0)
    np.testing.assert_allclose(t, np.arange(len(t)) * H, rtol=0, atol=1e-12)
    assert t[-1] == pytest.approx(3.0)
    e = np.array([model.y(x[:, k]) - desired[:3] for k in range(len(t))]).T
    np.testing.assert_allclose(e[:, 0], -offset, rtol=0, atol=1e-15)
    n, starts = len(t), [[0.0, e0, 0.0] for e0 in -offset]  # at rest, z = 0
    sampled = _sampled(KP, KD, KI, -offset, n)
    exact = np.array([_closed_form(KP, KD, k, s0, n) for k, s0 in zip(KI, starts, strict=True)])
    pd = np.array([_closed_form(KP, KD, 0.0, s0, n) for s0 in starts])
    assert np.abs(e - sampled).max() < 2e-8
    sampling = np.abs(sampled - exact).max(axis=1)
    assert np.all(np.abs(e - exact).max(axis=1) <= sampling + 2e-8)
    assert np.all((5e-7 < sampling) & (sampling < 5e-6))  # O(h), not O(1)
    assert np.all(np.abs(e - pd).max(axis=1) > 5e-4)  # the integral term acts


@pytest.mark.parametrize("ki", [0.0, 1000.0], ids=["pd", "pid"])
def test_constant_torque_disturbance(ki):
    """A constant torque d added to u at a fixed desired point (the start: e(0) = 0):
    ÿ = F + Ḡ (u + d) = v + Ḡ d, so with b = Ḡ d, ë + Kd ė + Kp e + Ki z = b: with ki = 0 the
    error settles at Kp⁻¹ b, with ki > 0 at 0 (and Ki z at b).

    Gains kp = 400, kd = 40 (a double pole at -20; with ki = 1000 the poles are -26.2, -10,
    -3.8): the paper's have a pole at -0.2 (-0.1 with an integral) and would need a minute of
    sampled simulation. b is evaluated with the test's own Ḡ at the final state; along the run
    the configuration moves (by ~5 mm), so b(t) = Ḡ(x(t)) d differs from it by δb(t), whose
    effect on e is g * δb (g, the impulse response from b to e: of 1/(s² + Kd s + Kp), or
    s/(s³ + Kd s² + Kp s + Ki)), at most B(t) = ∫ |g(t - s)| |δb(s)| ds, computed here from the
    run's states (B peaks at 2.7e-5 and 3.7e-5 m against the 5.5e-3 and 4.5e-3 m responses).
    What the linearisation drops besides (second order in the motion: the signed g * δb leaves
    1.0e-7 and 3.7e-8 m; |e - predicted| exceeds B by at most 5.7e-8 m, measured) is the 2e-7 m
    allowed on top.

    ki = 0: at the sampled fixed point Kp e = Ḡ d exactly, so e(T) matches Kp⁻¹ b to rounding
    (measured 3.8e-15 m; 1e-12 allowed). ki > 0: e(T) is bounded by the remaining decay the
    linear loop predicts, plus B(T) and the 2e-7 m: measured 1.1e-6 m at T = 2.5 s, 2e-4 of the
    PD error, and Ki z(T) is b to 1.3e-4 relative (that decay; 1e-3 allowed).
    """
    kp, kd, T = 400.0, 40.0, 2.5
    model = _Model()
    y0 = model.y(model.initial_state())
    d = np.array([1.0, -0.5, 0.5])  # N m
    desired = np.concatenate([y0, np.zeros(6)])
    t, x, z = _loop(ki=ki, kp=kp, kd=kd, desired=desired, disturbance=d, duration=T)
    np.testing.assert_allclose(t, np.arange(len(t)) * H, rtol=0, atol=1e-12)
    e = np.array([model.y(x[:, k]) - y0 for k in range(len(t))]).T
    G = np.array([model.G_bar(x[:, k]) for k in range(len(t))])
    b = G[-1] @ d
    e_ss_pd = b / kp  # Kp⁻¹ Ḡ d
    assert 1e-3 < np.abs(e_ss_pd).max() < 1e-2
    predicted = _sampled(kp, kd, ki, np.zeros(3), len(t), b=b)
    delta_b = ((G - G[-1]) @ d).T
    n = len(t)
    g = _closed_form(kp, kd, ki, [0.0, 0.0, 1.0], n)
    bound = np.array([np.convolve(np.abs(g), np.abs(row))[:n] * H for row in delta_b])
    assert 1e-5 < bound.max() < 1e-4  # real, and small against the response
    assert np.all(np.abs(e - predicted) <= bound + 2e-7)
    if ki == 0.0:
        remaining = np.abs(predicted[:, -1] - e_ss_pd)  # relative (1 + 20 T) exp(-20 T), 1e-20
        assert np.all(np.abs(e[:, -1] - e_ss_pd) <= remaining + 1e-12)
        assert z is None
    else:
        assert np.all(np.abs(e[:, -1]) <= np.abs(predicted[:, -1]) + bound[:, -1] + 2e-7)
        assert np.abs(e[:, -1]).max() < 1e-3 * np.abs(e_ss_pd).max()  # it goes to zero
        np.testing.assert_allclose(ki * z, b, rtol=0, atol=1e-3 * np.abs(b).max())


@pytest.mark.parametrize("robot", ["paper", "planar_4r"])
def test_tick_uses_z_k_then_stores_z_k_plus_h_e_k(robot, planar_4r_file):
    """One tick, against the paper's law (ki = 0) given ÿ_d - Ki z_k: the same four held parts
    bit for bit, and z_(k+1) = z_k + h e_k with that law's e_k. The paper's shape (the closed
    form kernel) and a robot with n > m (the general one, the stacked ÿ_d shifted)."""
    if robot == "paper":
        plants, tasks = [make_satellite_plant() for _ in range(2)], (Task("end_effector"),)
    else:
        kwargs = {"model_file": planar_4r_file, "base_body": "body", "frames": ("tip",)}
        plants, tasks = [make_satellite_plant(**kwargs) for _ in range(2)], (Task("tip"),)
    controller = paper_controller(plant=plants[0], tasks=tasks, ki=KI, mode="sampled")
    reference = paper_controller(plant=plants[1], tasks=tasks, mode="sampled")
    assert controller.num_discrete_state_groups() == reference.num_discrete_state_groups() + 1
    np.testing.assert_array_equal(controller.ki, np.diag(KI))
    rng = np.random.default_rng(11)
    x = random_state(plants[1], rng)
    plant_context = plants[1].CreateDefaultContext()
    plants[1].SetPositionsAndVelocities(plant_context, x)
    frame = plants[1].GetFrameByName(tasks[0].frame)
    y = plants[1].CalcPointsPositions(plant_context, frame, np.zeros(3), plants[1].world_frame())
    desired = np.concatenate([y[:, 0] + rng.normal(0, 0.05, 3), rng.normal(0, 0.1, 6)])
    z = rng.normal(0.0, 0.1, 3)
    shifted = desired.copy()
    shifted[6:9] -= KI * z
    updates = []
    for system, trajectory in ((controller, desired), (reference, shifted)):
        context = system.CreateDefaultContext()
        system.get_estimated_state_input_port().FixValue(context, x)
        system.get_desired_trajectory_input_port().FixValue(context, trajectory)
        if system is controller:
            context.SetDiscreteState(4, z)
        update = system.EvalUniquePeriodicDiscreteUpdate(context)
        updates.append([update.get_vector(i).value().copy() for i in range(update.num_groups())])
    for ours, theirs in zip(updates[0][:4], updates[1], strict=True):
        np.testing.assert_array_equal(ours, theirs)
    e = updates[1][1][:3]
    assert np.abs(e).max() > 1e-3
    np.testing.assert_array_equal(updates[0][4], z + H * e)


def test_initialization_does_not_integrate():
    """The initialization event fills the hold with z_0 = 0 and leaves z; the tick at t = 0
    integrates once, the tick at h again: z_1 = h e_0, z_2 = h e_0 + h e_1."""
    builder = DiagramBuilder()
    plant, _ = add_satellite(builder)
    controller = builder.AddSystem(
        paper_controller(plant=make_satellite_plant(), ki=KI, mode="sampled")
    )
    model = _Model()
    y0 = model.y(plant.GetPositionsAndVelocities(plant.CreateDefaultContext()))
    source = builder.AddSystem(ConstantVectorSource(np.concatenate([y0 + 0.05, np.zeros(6)])))
    builder.Connect(source.get_output_port(), controller.get_desired_trajectory_input_port())
    builder.Connect(plant.get_state_output_port(), controller.get_estimated_state_input_port())
    builder.Connect(controller.get_actuation_output_port(), plant.get_actuation_input_port())
    simulator = Simulator(builder.Build())
    context = controller.GetMyContextFromRoot(simulator.get_mutable_context())

    def z():
        return context.get_discrete_state(4).value().copy()

    def held_e():
        return controller.get_tracking_error_output_port().Eval(context)[:3].copy()

    simulator.Initialize()
    e0 = held_e()
    np.testing.assert_allclose(e0, -0.05, rtol=0, atol=1e-15)
    np.testing.assert_array_equal(z(), np.zeros(3))
    simulator.AdvanceTo(0.0)  # the periodic tick at t = 0
    np.testing.assert_array_equal(z(), H * e0)
    simulator.AdvanceTo(1.5 * H)  # the tick at h
    e1 = held_e()
    assert np.abs(e1 - e0).max() > 1e-9
    np.testing.assert_array_equal(z(), H * e0 + H * e1)
    assert controller.compute_time()[0] == 3  # initialization, t = 0, t = h


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("ki", [0, 0.0, [0.0, 0.0, 0.0], np.zeros(3)], ids=str)
def test_zero_ki_declares_no_state_and_computes_the_same(mode, ki):
    """ki = 0 in any form: the same state, the same events and the same torque, bit for bit, as
    a controller built without ki."""
    plain = paper_controller(plant=make_satellite_plant(), mode=mode)
    zero = paper_controller(plant=make_satellite_plant(), mode=mode, ki=ki)
    np.testing.assert_array_equal(zero.ki, np.zeros((3, 3)))
    x = random_state(make_satellite_plant(), np.random.default_rng(12))
    desired = np.concatenate([[2.3, 0.1, 0.0], np.zeros(6)])
    outputs = []
    for system in (plain, zero):
        context = system.CreateDefaultContext()
        assert context.num_continuous_states() == 0
        assert context.num_abstract_states() == 0
        assert context.num_discrete_state_groups() == (4 if mode == "sampled" else 0)
        periodic = system.GetUniquePeriodicDiscreteUpdateAttribute()
        assert (periodic.period_sec() if periodic else None) == (H if mode == "sampled" else None)
        system.get_estimated_state_input_port().FixValue(context, x)
        system.get_desired_trajectory_input_port().FixValue(context, desired)
        if mode == "sampled":
            update = system.EvalUniquePeriodicDiscreteUpdate(context)
            outputs.append(np.concatenate([update.get_vector(i).value() for i in range(4)]))
        else:
            outputs.append(system.get_actuation_output_port().Eval(context).copy())
    np.testing.assert_array_equal(outputs[0], outputs[1])


@pytest.mark.parametrize(
    ("ki", "match"),
    [
        (-1.0, r"^ki = -1.0 is negative; expected a non-negative number"),
        ([1.0, -0.5, 0.0], r"^ki = \[1.0, -0.5, 0.0\] is negative;"),
        (np.nan, r"^ki = nan is not finite;"),
        ([1.0, np.inf, 1.0], r"^ki = \[1.0, inf, 1.0\] is not finite;"),
        ([1.0, 2.0], r"^ki = \[1.0, 2.0\] has shape \(2,\);"),
        (np.eye(3), r"^ki = \[\[1.0, 0.0, 0.0\], .* has shape \(3, 3\);"),
        ("1", r"^ki = '1' is not numeric;"),
        (True, r"^ki = True is not numeric;"),
    ],
)
def test_bad_ki_is_refused(ki, match):
    with pytest.raises(ValueError, match=match) as info:
        paper_controller(plant=make_satellite_plant(), ki=ki, mode="sampled")
    message = str(info.value)
    assert "\n" not in message
    assert message.endswith(
        "expected a non-negative number, a list of 3 non-negative numbers (the diagonal, one "
        "per task output)"
    )


@pytest.mark.parametrize(
    ("ki", "shown"),
    [(2, "2.0"), ([0.0, 1.0, 0.0], "[0.0, 1.0, 0.0]"), (np.ones(3), "[1.0, 1.0, 1.0]")],
)
def test_continuous_mode_refuses_an_integral(ki, shown):
    """The integral term is sampled (the class docstring says why): mode "continuous" takes
    ki = 0 only, and says so in one line with the value as given."""
    with pytest.raises(ValueError) as info:
        paper_controller(plant=make_satellite_plant(), ki=ki)
    expected = f"ki = {shown} in mode 'continuous'; expected 0, or mode 'sampled'"
    assert str(info.value) == expected


def test_config_field():
    """``IoDecoupling.ki``: 0 by default and neutral (a run without it is the same run), a
    finite number >= 0 or a list of m of them accepted (a float ndarray, shape () or (m,)),
    anything else refused by the validator in one line that names m."""
    assert IoDecoupling().ki.shape == () and float(IoDecoupling().ki) == 0.0
    (ki,) = (f for f in dataclasses.fields(IoDecoupling) if f.name == "ki")
    assert [ki.metadata[key] for key in ("bound", "unit", "neutral")] == [">= 0", "1/s³", 0.0]
    scenario = validate(Scenario(controller=IoDecoupling(ki=2)))
    assert scenario.controller.ki.shape == () and scenario.controller.ki.dtype == float
    vector = validate(Scenario(controller=IoDecoupling(ki=[0, 1, 2.5]))).controller.ki
    np.testing.assert_array_equal(vector, [0.0, 1.0, 2.5])
    pose = [EndEffector(task="pose")]  # m = 6
    validate(Scenario(controller=IoDecoupling(ki=[1.0] * 6), robot=Robot(end_effectors=pose)))
    for bad, shown, m in (
        (-1, "-1.0", 3),
        (float("nan"), "nan", 3),
        ([1.0, 2.0], "[1.0, 2.0]", 3),
        ([1.0, -2.0, 3.0], "[1.0, -2.0, 3.0]", 3),
        (np.eye(3), "[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]", 3),
        ([1.0, 2.0, 3.0], "[1.0, 2.0, 3.0]", 6),
        ("x", "'x'", 3),
    ):
        robot = Robot(end_effectors=pose) if m == 6 else Robot()
        with pytest.raises(ConfigError) as info:
            validate(Scenario(controller=IoDecoupling(ki=bad), robot=robot))
        message = str(info.value)
        assert "\n" not in message and info.value.key == "controller.ki"
        assert message.endswith(
            f"controller.ki = {shown}: must be a finite number >= 0 [1/s³] or a list of {m} of "
            "them (one per task output)"
        )


def _run(ki, duration=2.0):
    """The paper's noiseless scenario 0 with the integral gain ``ki``, simulated."""
    from ffsat_drake.config import load_scenarios
    from ffsat_drake.simulation import simulate

    base = load_scenarios()[0]
    controller = dataclasses.replace(base.controller, ki=ki)
    return simulate(validate(dataclasses.replace(base, duration=duration, controller=controller)))


def test_a_vector_ki_of_equal_entries_is_the_scalar_bit_for_bit():
    scalar, vector = _run(20.0, duration=1.0), _run([20.0, 20.0, 20.0], duration=1.0)
    assert set(scalar) == set(vector)
    for key in set(scalar) - {"meta"}:
        np.testing.assert_array_equal(vector[key], scalar[key], err_msg=key)


def test_each_output_integrates_with_its_own_gain():
    """ki = (2, 20, 100) through the scenario (file field -> builders -> the controller): the
    end-effector error of each output follows the exact sampled-data recursion of the linear
    loop with that output's own gain (:func:`_sampled`'s loop, started from the logged e(0),
    ė(0)), whatever the moving desired path (its ÿ_d is fed forward). Measured max
    |e - recursion| = 2.4e-7 m on errors up to 0.1 m (the within-tick change of F and Ḡ, and
    the integrator's 1e-8 accuracy): tolerance 1e-6 m; the recursion with another output's
    gain is 1e-2 m or more away."""
    gains = np.array([2.0, 20.0, 100.0])
    results = _run(gains)
    e, e_dot, t = results["e"], results["e_dot"], results["t"]
    every = round((t[1] - t[0]) / H)  # ticks per logged sample

    def recursion(ki):
        z, err, rate, out = np.zeros(3), e[0].copy(), e_dot[0].copy(), []
        for k in range(every * (len(t) - 1) + 1):
            if k % every == 0:
                out.append(err.copy())
            a = -ki * z - KP * err - KD * rate
            z, err, rate = z + H * err, err + H * rate + 0.5 * H * H * a, rate + H * a
        return np.array(out)

    assert np.abs(e - recursion(gains)).max() < 1e-6
    for other in (np.roll(gains, 1), np.roll(gains, 2)):  # each output with another's gain
        assert np.all(np.abs(e - recursion(other)).max(axis=0) > 1e-2)


def _axis_is_stable(kp, kd, ki, h=H) -> bool:
    """One output's sampled loop, unfiltered, in numpy: s = [e, ė, z], the tick holds
    v = -kp e - kd ė - ki z over h (a double integrator), z += h e."""
    v = np.array([-kp, -kd, -ki])
    A = np.array([[1.0, h, 0.0], [0.0, 1.0, 0.0], [h, 0.0, 1.0]])
    A[0] += 0.5 * h * h * v
    A[1] += h * v
    if ki == 0:  # z feeds nothing back: not a mode
        A = A[:2, :2]
    return bool(np.max(np.abs(np.linalg.eigvals(A))) < 1.0)


def test_the_loop_check_reads_every_outputs_ki():
    """A vector ki is refused iff one output's own loop is unstable (each checked in numpy on
    its own, :func:`_axis_is_stable`): the unstable gain may be any output's, and an output
    without an integral (entry 0) has no integrator mode to be marginal."""
    boundary = _ki_boundary(H)
    assert _axis_is_stable(KP, KD, boundary - 0.1) and not _axis_is_stable(KP, KD, boundary + 0.1)
    refused = 0
    for i, value, others in itertools.product(range(3), (boundary - 0.1, boundary + 0.1), (0, 1)):
        ki = [float(others)] * 3
        ki[i] = value
        scenario = Scenario(controller=IoDecoupling(ki=ki))
        if all(_axis_is_stable(KP, KD, k) for k in ki):
            validate(scenario)
        else:
            refused += 1
            with pytest.raises(ConfigError, match=r"controller.ki = \[.*unstable; lower it"):
                validate(scenario)
    assert refused == 6


def test_a_ki_of_the_wrong_length_in_a_file_is_one_line_and_exit_2(tmp_path):
    import subprocess
    import sys

    config = tmp_path / "f.yaml"
    config.write_text("scenario_9:\n  controller: !IoDecoupling {ki: [1.0, 2.0]}\n")
    argv = ["-m", "ffsat_drake.run", "--config", str(config), "--out", str(tmp_path / "out")]
    done = subprocess.run([sys.executable, *argv], capture_output=True, text=True, timeout=120)
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr == (
        f"python -m ffsat_drake.run: error: {config}, scenario_9: controller.ki = [1.0, 2.0]: "
        "must be a finite number >= 0 [1/s³] or a list of 3 of them (one per task output)\n"
    )
    assert not (tmp_path / "out").exists()


def _ki_boundary(period: float) -> float:
    """The largest Ki the sampled model accepts at the paper's Kp, Kd (bisection to 1e-3)."""
    from ffsat_drake.loop_analysis import sampled_loop_is_stable

    low, high = 1.0, 1000.0
    while high - low > 1e-3:
        middle = 0.5 * (low + high)
        stable = sampled_loop_is_stable(kp=10.0, kd=50.0, ki=middle, period=period)
        low, high = (middle, high) if stable else (low, middle)
    return low


def test_the_loop_check_with_an_integral_tends_to_routh():
    """Continuous and unfiltered, e⃛ + K_d ë + K_p ė + K_i e = 0 is stable iff K_i < K_p K_d
    (Routh: 500 at the paper's gains). The sampled model's bound lies below it by a first-order
    term in the period (the hold and the one-tick-late integral): 10x shorter period, 10x
    smaller gap (measured 12.2 and 1.25 1/s³)."""
    gap_1ms, gap_01ms = (500.0 - _ki_boundary(h) for h in (1e-3, 1e-4))
    assert 0 < gap_01ms < gap_1ms < 0.05 * 500
    assert gap_1ms / gap_01ms == pytest.approx(10.0, rel=0.05)


def test_an_unstable_integral_gain_is_refused_in_one_line():
    from ffsat_drake.config import LowPass

    validate(Scenario(controller=IoDecoupling(ki=2.0, mode="sampled")))
    validate(Scenario(controller=IoDecoupling(ki=2.0, mode="sampled"), compensation=LowPass()))
    for compensation, filtered in ((None, ""), (LowPass(), " and the 200 rad/s low-pass")):
        changes = {"compensation": compensation} if compensation else {}
        with pytest.raises(ConfigError) as info:
            validate(Scenario(controller=IoDecoupling(ki=600.0, mode="sampled"), **changes))
        assert info.value.key == "controller.ki" and "\n" not in str(info.value)
        assert str(info.value).endswith(
            f"controller.ki = 600.0: makes the sampled loop with kp = 10.0, kd = 50.0{filtered} "
            "unstable; lower it (continuous and unfiltered the loop needs Ki < Kp Kd)"
        )
