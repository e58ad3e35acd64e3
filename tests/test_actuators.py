"""Reaction wheels and thrusters on the base (ffsat_drake.actuators): the wheels in the plant,
the momentum they and the thrusters exchange with the rest of the system (checked against
Drake's momentum and, independently, numpy integrals and closed forms), the limits, the
allocation and the propellant."""

import functools
import xml.etree.ElementTree as ET

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, ConstantVectorSource, LogVectorOutput, Sine
from scipy.integrate import simpson, solve_ivp

from ffsat_drake import actuators as A
from ffsat_drake import plant as P

#: RK3 with accuracy 1e-10: its local error estimate keeps the state's relative error near
#: 1e-10, so momenta of order 1 N m s are conserved (or match their integral) to ~1e-9.
ACCURATE = SimulatorConfig(integration_scheme="runge_kutta3", accuracy=1e-10)
THREE_AXES = [[1, 0, 0], [0, 1, 0], [0, 0, 1]]


def _wheeled_satellite(builder=None, **wheels):
    settings = {"axes": THREE_AXES, "inertia": 0.05} | wheels
    add = functools.partial(A.add_reaction_wheels, **settings)
    if builder is None:
        return P.make_satellite_plant(before_finalize=add)
    return P.add_satellite(builder, before_finalize=add)[0]


def _base_only_plant(builder, **wheels):
    """A plant of the paper's base alone (its mass and inertia, read from the model) and the
    wheels: the case with a closed form."""
    M_BBo_B = P.make_satellite_plant().GetBodyByName("base").default_spatial_inertia()
    plant = builder.AddNamedSystem("plant", MultibodyPlant(0.0))
    plant.AddRigidBody("base", M_BBo_B)
    plant.mutable_gravity_field().set_gravity_vector(np.zeros(3))
    A.add_reaction_wheels(plant, **({"axes": [[1, 0, 0]], "inertia": 0.05} | wheels))
    plant.Finalize()
    P.check_robot(plant)
    return plant


def _simulate(diagram, duration, set_state=None):
    simulator = Simulator(diagram)
    ApplySimulatorConfig(ACCURATE, simulator)
    if set_state is not None:
        set_state(simulator.get_mutable_context())
    simulator.AdvanceTo(duration)
    return simulator


# --- The wheels in the plant -----------------------------------------------------------------


def test_wheels_are_actuated_revolute_joints_of_the_plant():
    plant = _wheeled_satellite()  # make_satellite_plant ran check_robot on it
    names = [f"wheel_{i}" for i in range(3)]
    assert P.joint_names(plant) == ["joint1", "joint2", "joint3", *names]
    assert [j.name() for j in A.wheel_joints(plant)] == names
    assert plant.num_actuators() == 6 and plant.num_velocities() == 12
    assert plant.GetPositionNames(add_model_instance_prefix=False)[-3:] == [f"{n}_q" for n in names]
    assert plant.GetVelocityNames(add_model_instance_prefix=False)[-3:] == [f"{n}_w" for n in names]
    instance = A.wheels_instance(plant)
    assert plant.get_actuation_input_port(instance).size() == 3
    assert plant.get_state_output_port(instance).size() == 6
    for joint in A.wheel_joints(plant):
        assert joint.type_name() == "revolute" and joint.parent_body().name() == "base"
        assert joint.default_damping() == 0.0
    assert A.wheels_instance(P.make_satellite_plant()) is None
    assert A.wheel_joints(P.make_satellite_plant()) == []


def test_wheel_inertia_mass_and_place():
    axes = np.array([[1, 0, 0], [0, 0.6, 0.8], [-0.48, 0.64, 0.6]])
    plant = _wheeled_satellite(axes=axes, inertia=0.04, transverse_inertia=0.03, mass=1.5)
    context = plant.CreateDefaultContext()
    rng = np.random.default_rng(3)
    q = rng.normal(size=plant.num_positions())  # any pose, any angles
    q[:4] /= np.linalg.norm(q[:4])
    plant.SetPositions(context, q)
    base = plant.GetBodyByName("base")
    p_WBcm = plant.EvalBodyPoseInWorld(context, base) @ base.default_com()
    arm_only = plant.CalcTotalMass(context) - 3 * 1.5
    assert arm_only == pytest.approx(35 + 3, rel=1e-15)
    for joint, a in zip(A.wheel_joints(plant), axes, strict=True):
        wheel = joint.child_body()
        assert wheel.get_mass(context) == 1.5
        X_WW = plant.EvalBodyPoseInWorld(context, wheel)
        np.testing.assert_allclose(X_WW.translation(), p_WBcm, atol=1e-14)  # at the base's COM
        I_Wcm = wheel.CalcSpatialInertiaInBodyFrame(context).CalcRotationalInertia()
        I_Wcm = I_Wcm.CopyToFullMatrix3()  # the wheel's frame is its centre, so about it
        np.testing.assert_allclose(I_Wcm @ a, 0.04 * a, atol=1e-15)  # axial moment about the axis
        b = np.cross(a, [0.3, -0.1, 0.9])
        b /= np.linalg.norm(b)
        assert b @ I_Wcm @ b == pytest.approx(0.03, rel=1e-14)  # transverse about any normal
    default = _wheeled_satellite(inertia=0.05).GetBodyByName("wheel_0")
    I_Wcm = default.default_rotational_inertia().CopyToFullMatrix3()
    np.testing.assert_allclose(np.diag(I_Wcm), [0.05, 0.025, 0.025], rtol=1e-15)  # a thin disc
    assert default.default_mass() == A.DEFAULT_WHEEL_MASS


def test_wheels_without_settings_leave_the_paper_plant_unchanged():
    assert P.joint_names(P.make_satellite_plant()) == list(P.JOINT_NAMES)
    assert P.make_satellite_plant().num_actuators() == 3


def test_angular_momentum_with_wheels_and_arm_is_conserved():
    builder = DiagramBuilder()
    plant = _wheeled_satellite(builder)
    arm, wheels = plant.GetModelInstanceByName("ffsat_3r"), A.wheels_instance(plant)
    arm_torque = builder.AddSystem(Sine([0.3, -0.2, 0.25], [0.7, 1.1, 1.9], [0.5, 1.0, 0.0]))
    wheel_torque = builder.AddSystem(Sine([0.8, -0.5, 0.6], [1.3, 0.9, 2.1], [0.0, 0.4, 1.2]))
    limits = builder.AddSystem(A.WheelLimits(num_wheels=3, max_torque=1.0, max_speed=600.0))
    builder.Connect(arm_torque.get_output_port(0), plant.get_actuation_input_port(arm))
    builder.Connect(wheel_torque.get_output_port(0), limits.GetInputPort("torque_command"))
    builder.Connect(plant.get_state_output_port(wheels), limits.GetInputPort("wheel_state"))
    builder.Connect(limits.GetOutputPort("torque"), plant.get_actuation_input_port(wheels))
    log = LogVectorOutput(plant.get_state_output_port(), builder, 0.01)
    diagram = builder.Build()

    def spin(context):  # a nonzero momentum to conserve: the base tumbles, the wheels spin
        v = np.zeros(plant.num_velocities())
        v[P.base_velocity_indices(plant)[:3]] = [0.05, -0.03, 0.02]
        v[-3:] = [20.0, -10.0, 5.0]
        plant.SetVelocities(plant.GetMyMutableContextFromRoot(context), v)

    simulator = _simulate(diagram, 3.0, spin)
    context = plant.CreateDefaultContext()
    samples = log.FindLog(simulator.get_context()).data().T
    H, H_wheels = [], []
    for x in samples:
        plant.SetPositionsAndVelocities(context, x)
        p_WScm, L = P.com_and_momentum(plant, context)
        H.append(L[:3])
        H_wheels.append(
            plant.CalcSpatialMomentumInWorldAboutPoint(context, [wheels], p_WScm).rotational()
        )
    H, H_wheels = np.array(H), np.array(H_wheels)
    assert np.linalg.norm(H[0]) > 1.0  # the wheels' initial spin
    assert np.max(np.linalg.norm(H_wheels - H_wheels[0], axis=1)) > 0.5  # momentum moved ...
    np.testing.assert_allclose(H, np.broadcast_to(H[0], H.shape), rtol=0, atol=1e-8)  # ... not lost
    assert np.ptp(samples[:, 7:10], axis=0).min() > 0.1  # the arm moved


def test_base_rate_follows_the_closed_form_for_one_wheel():
    """Base alone, one wheel on its principal x axis, from rest, torque τ(t) = a sin(ω t): the
    base takes the reaction, I_b ω̇_b = -τ, and the wheel I_w (ω̇_b + ω̇_rel) = τ, so
    ω_b(t) = -∫τ / I_b and ω_rel(t) = ∫τ (1/I_w + 1/I_b), ∫τ = a (1 - cos ω t) / ω."""
    builder = DiagramBuilder()
    plant = _base_only_plant(builder)
    wheels = A.wheels_instance(plant)
    a, w, T = 0.4, 2.0, 2.5
    torque = builder.AddSystem(Sine([a], [w], [0.0]))
    builder.Connect(torque.get_output_port(0), plant.get_actuation_input_port(wheels))
    simulator = _simulate(builder.Build(), T)
    v = plant.GetVelocities(plant.GetMyContextFromRoot(simulator.get_context()))
    I_b = plant.GetBodyByName("base").default_rotational_inertia().CopyToFullMatrix3()[0, 0]
    I_w = plant.GetBodyByName("wheel_0").default_rotational_inertia().CopyToFullMatrix3()[0, 0]
    impulse = a * (1 - np.cos(w * T)) / w
    assert abs(impulse) > 0.1
    np.testing.assert_allclose(v[:3], [-impulse / I_b, 0, 0], rtol=0, atol=1e-9)
    assert v[6] == pytest.approx(impulse * (1 / I_w + 1 / I_b), abs=1e-8)


def test_a_tumbling_base_with_three_wheels_follows_the_gyrostat_equations():
    """The base alone and three wheels, tumbling, the wheels driven: Drake against the gyrostat
    equations integrated in numpy. In the base frame, with J the composite inertia about the
    common centre (the base's plus the wheels', constant as the wheels are axisymmetric) and
    H = J ω + Σ I_a ω_i a_i the momentum: J ω̇ + Σ I_a ω̇_i a_i = -ω × H (no external torque),
    and each wheel I_a (a_i · ω̇ + ω̇_i) = τ_i."""
    axes = np.array([[1, 0, 0], [0, 0.6, 0.8], [0, -0.8, 0.6]])
    I_a, I_t, mass = 0.05, 0.03, 2.0
    builder = DiagramBuilder()
    plant = _base_only_plant(builder, axes=axes, inertia=I_a, transverse_inertia=I_t, mass=mass)
    wheels = A.wheels_instance(plant)
    amplitude, frequency, phase = [0.3, -0.2, 0.25], [0.7, 1.1, 1.9], [0.5, 1.0, 0.0]
    torque = builder.AddSystem(Sine(amplitude, frequency, phase))
    builder.Connect(torque.get_output_port(0), plant.get_actuation_input_port(wheels))
    omega0, wheel_rates0, T = np.array([0.4, -0.3, 0.5]), np.array([30.0, -20.0, 10.0]), 4.0

    def spin(context):
        plant.SetVelocities(
            plant.GetMyMutableContextFromRoot(context),
            np.concatenate([omega0, np.zeros(3), wheel_rates0]),  # R_WB = I: ω_W = ω_B
        )

    simulator = _simulate(builder.Build(), T, spin)
    context = plant.GetMyContextFromRoot(simulator.get_context())
    R_WB = plant.EvalBodyPoseInWorld(context, plant.GetBodyByName("base")).rotation().matrix()
    v = plant.GetVelocities(context)

    I_base = plant.GetBodyByName("base").default_rotational_inertia().CopyToFullMatrix3()
    J = I_base + sum(I_t * np.eye(3) + (I_a - I_t) * np.outer(a, a) for a in axes)
    M = np.block([[J, I_a * axes.T], [I_a * axes, I_a * np.eye(3)]])  # [ω̇; ω̇_i] coefficients

    def rates(t, y):
        omega, wheel_rates = y[:3], y[3:]
        H = J @ omega + I_a * axes.T @ wheel_rates
        tau = np.asarray(amplitude) * np.sin(np.asarray(frequency) * t + np.asarray(phase))
        return np.linalg.solve(M, np.concatenate([-np.cross(omega, H), tau]))

    expected = solve_ivp(
        rates, (0, T), np.concatenate([omega0, wheel_rates0]), rtol=1e-12, atol=1e-12
    ).y[:, -1]
    assert np.linalg.norm(expected[:3] - omega0) > 0.1  # the base's rate changed
    np.testing.assert_allclose(R_WB.T @ v[:3], expected[:3], rtol=0, atol=1e-8)
    np.testing.assert_allclose(v[6:], expected[3:], rtol=0, atol=1e-8)
    np.testing.assert_allclose(v[3:6], 0, atol=1e-12)  # the centre of mass stays put


def test_a_wheel_spun_up_stops_at_its_speed_limit_and_reports_it():
    builder = DiagramBuilder()
    plant = _base_only_plant(builder)
    wheels = A.wheels_instance(plant)
    command, max_speed = 0.8, 10.0
    source = builder.AddSystem(ConstantVectorSource([command]))
    limits = builder.AddSystem(A.WheelLimits(num_wheels=1, max_torque=1.0, max_speed=max_speed))
    builder.Connect(source.get_output_port(), limits.GetInputPort("torque_command"))
    builder.Connect(plant.get_state_output_port(wheels), limits.GetInputPort("wheel_state"))
    builder.Connect(limits.GetOutputPort("torque"), plant.get_actuation_input_port(wheels))
    state = LogVectorOutput(plant.get_state_output_port(wheels), builder, 0.01)
    at_limit = LogVectorOutput(limits.GetOutputPort("at_limit"), builder, 0.01)
    simulator = _simulate(builder.Build(), 1.2)
    context = simulator.get_context()
    t = state.FindLog(context).sample_times()
    speed = state.FindLog(context).data()[1]
    flag = at_limit.FindLog(context).data()[0]
    I_b = plant.GetBodyByName("base").default_rotational_inertia().CopyToFullMatrix3()[0, 0]
    I_w = plant.GetBodyByName("wheel_0").default_rotational_inertia().CopyToFullMatrix3()[0, 0]
    t_reach = max_speed / (command * (1 / I_w + 1 / I_b))  # the closed form above
    assert 0.3 < t_reach < 1.0
    before, after = t < t_reach - 0.01, t > t_reach + 0.01
    np.testing.assert_allclose(speed[before], command * (1 / I_w + 1 / I_b) * t[before], atol=1e-8)
    np.testing.assert_allclose(speed[after], max_speed, rtol=0, atol=1e-9)
    assert np.all(flag[before] == 0) and np.all(flag[after] == 1)


def test_wheel_limits_clip_torque_and_block_only_the_direction_past_the_speed_limit():
    limits = A.WheelLimits(num_wheels=7, max_torque=1.0, max_speed=600.0)
    context = limits.CreateDefaultContext()
    command = [2.0, -2.0, 0.5, 0.5, -0.5, 0.5, -0.5]
    speed = [0.0, 599.0, 600.0, 700.0, 600.0, -600.0, -600.0]
    limits.GetInputPort("torque_command").FixValue(context, command)
    limits.GetInputPort("wheel_state").FixValue(context, np.concatenate([np.zeros(7), speed]))
    torque = limits.GetOutputPort("torque").Eval(context)
    np.testing.assert_array_equal(torque, [1.0, -1.0, 0.0, 0.0, -0.5, 0.5, 0.0])
    at_limit = limits.GetOutputPort("at_limit").Eval(context)
    np.testing.assert_array_equal(at_limit, [1, 1, 1, 1, 0, 0, 1])


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"axes": [[1, 0, 0], [0, 2, 0]]}, "axes[1] = [0.0, 2.0, 0.0]; expected a unit vector"),
        ({"axes": [1, 0, 0]}, "expected a non-empty list of 3-vectors"),
        ({"axes": [["x", 0, 0]]}, "expected a non-empty list of 3-vectors"),
        ({"inertia": -0.05}, "inertia = -0.05; expected a finite number > 0"),
        ({"inertia": True}, "inertia = True; expected a finite number > 0"),
        ({"mass": 0.0}, "mass = 0.0; expected a finite number > 0"),
        ({"transverse_inertia": 0.01}, "transverse_inertia = 0.01; expected >= inertia / 2"),
        ({"base_body": "hull"}, "base_body = 'hull'; the plant has no body of that name"),
    ],
)
def test_bad_wheel_settings_are_one_line_errors(settings, message):
    plant = MultibodyPlant(0.0)
    plant.AddRigidBody(
        "base", P.make_satellite_plant().GetBodyByName("base").default_spatial_inertia()
    )
    with pytest.raises(ValueError, match="^[^\n]*$") as error:
        A.add_reaction_wheels(plant, **({"axes": THREE_AXES, "inertia": 0.05} | settings))
    assert message in str(error.value)


def test_wheels_need_an_unfinalised_plant_and_valid_limits():
    with pytest.raises(ValueError, match="before plant.Finalize"):
        A.add_reaction_wheels(P.make_satellite_plant(), axes=THREE_AXES, inertia=0.05)
    with pytest.raises(ValueError, match="max_speed = 0; expected a finite number > 0"):
        A.WheelLimits(num_wheels=3, max_torque=1.0, max_speed=0)
    with pytest.raises(ValueError, match="num_wheels = 0; expected an integer > 0"):
        A.WheelLimits(num_wheels=0, max_torque=1.0, max_speed=1.0)


# --- Thrusters -------------------------------------------------------------------------------

SHIPPED = A.PAPER_BASE_THRUSTERS
SHIPPED_A = A.thrust_matrix(positions=SHIPPED["positions"], directions=SHIPPED["directions"])


def _rotation_from_quaternion(w, x, y, z):
    """R_WB of the unit quaternion (w, x, y, z) (Drake's base_qw..base_qz), in numpy."""
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_thrusters_change_the_momentum_by_the_integral_of_their_wrench():
    """Drake's momentum about the world origin O at the end minus the start equals ∫ΣF_i dt and
    ∫Σ p_WTi × F_i dt, computed in numpy from the logged base pose and thrust (Simpson's rule
    on a 1 ms log of smooth signals: quadrature error ~1e-13). The arm moves meanwhile (its
    torques are internal). Tolerance 1e-8 N s: the integrator's (RK3, 1e-10)."""
    builder = DiagramBuilder()
    plant, _ = P.add_satellite(builder)
    thrusters = builder.AddSystem(A.Thrusters(plant, **SHIPPED))
    n = len(SHIPPED["positions"])
    rng = np.random.default_rng(7)  # commands 1 + 0.5 sin(...) N stay inside [0, 2]: smooth
    wiggle = builder.AddSystem(Sine(np.full(n, 0.5), rng.uniform(0.5, 3, n), rng.uniform(0, 6, n)))
    offset = builder.AddSystem(ConstantVectorSource(np.ones(n)))
    command = builder.AddSystem(Adder(2, n))
    builder.Connect(wiggle.get_output_port(0), command.get_input_port(0))
    builder.Connect(offset.get_output_port(), command.get_input_port(1))
    builder.Connect(command.get_output_port(), thrusters.GetInputPort("thrust_command"))
    builder.Connect(plant.get_body_poses_output_port(), thrusters.GetInputPort("body_poses"))
    builder.Connect(
        thrusters.GetOutputPort("spatial_forces"), plant.get_applied_spatial_force_input_port()
    )
    arm = builder.AddSystem(Sine([0.3, -0.2, 0.25], [0.7, 1.1, 1.9], [0.5, 1.0, 0.0]))
    builder.Connect(arm.get_output_port(0), plant.get_actuation_input_port())
    state = LogVectorOutput(plant.get_state_output_port(), builder, 1e-3)
    thrust = LogVectorOutput(thrusters.GetOutputPort("thrust"), builder, 1e-3)
    T = 2.0
    simulator = _simulate(builder.Build(), T)
    context = simulator.get_context()
    t, x = state.FindLog(context).sample_times(), state.FindLog(context).data().T
    f = thrust.FindLog(context).data().T
    assert t[0] == 0 and t[-1] == pytest.approx(T) and len(t) == 2001

    d_B, p_B = np.asarray(SHIPPED["directions"]), np.asarray(SHIPPED["positions"])
    force, moment = np.zeros((len(t), 3)), np.zeros((len(t), 3))
    for k, (xk, fk) in enumerate(zip(x, f, strict=True)):
        R = _rotation_from_quaternion(*xk[:4])
        F_W = (R @ d_B.T * fk).T  # each thruster's force, world
        p_W = xk[4:7] + (R @ p_B.T).T  # each thruster's point, world
        force[k], moment[k] = F_W.sum(axis=0), np.cross(p_W, F_W).sum(axis=0)
    impulse = simpson(np.hstack([moment, force]), x=t, axis=0)

    plant_context = plant.CreateDefaultContext()

    def momentum(xk):
        plant.SetPositionsAndVelocities(plant_context, xk)
        L = plant.CalcSpatialMomentumInWorldAboutPoint(plant_context, np.zeros(3))
        return np.concatenate([L.rotational(), L.translational()])

    change = momentum(x[-1]) - momentum(x[0])
    assert np.linalg.norm(change[3:]) > 1.0 and np.linalg.norm(change[:3]) > 0.1
    assert np.degrees(2 * np.arccos(min(1.0, abs(x[-1, 0])))) > 10  # the base turned
    np.testing.assert_allclose(change, impulse, rtol=0, atol=1e-8)


def test_thrusters_push_one_way_up_to_their_max_force():
    plant = P.make_satellite_plant()
    thrusters = A.Thrusters(
        plant, positions=[[0, 0, 0.25]] * 3, directions=[[0, 0, -1]] * 3, max_force=2.0
    )
    context = thrusters.CreateDefaultContext()
    thrusters.GetInputPort("thrust_command").FixValue(context, [-1.0, 0.5, 3.0])
    np.testing.assert_array_equal(thrusters.GetOutputPort("thrust").Eval(context), [0, 0.5, 2])
    with pytest.raises(ValueError, match="base_body = 'hull'; the plant has no body"):
        A.Thrusters(
            plant, positions=[[0, 0, 0]], directions=[[1, 0, 0]], max_force=1, base_body="hull"
        )


def test_the_shipped_thrusters_sit_on_the_base_and_push_into_it():
    sdf = ET.parse(P.default_model_file()).getroot()
    size = sdf.find(".//link[@name='base']/visual[@name='base_box']/geometry/box/size").text
    half = np.array([float(s) for s in size.split()]) / 2
    np.testing.assert_array_equal(P.make_satellite_plant().GetBodyByName("base").default_com(), 0)
    assert len(SHIPPED["positions"]) == 12 and SHIPPED["max_force"] == 2.0
    for p, d in zip(
        np.asarray(SHIPPED["positions"]), np.asarray(SHIPPED["directions"]), strict=True
    ):
        face = np.flatnonzero(np.isclose(np.abs(p), half))
        assert len(face) == 1 and np.all(np.abs(p) <= half)  # on one face, inside its edges
        outward = np.sign(p[face[0]]) * np.eye(3)[face[0]]
        np.testing.assert_array_equal(d, -outward)  # the exhaust leaves the face: force inward


def test_the_shipped_thrusters_make_every_wrench():
    assert np.linalg.matrix_rank(SHIPPED_A) == 6
    assert A.wrench_deficiency(SHIPPED_A) is None
    rng = np.random.default_rng(11)
    for _ in range(200):
        f_true = rng.uniform(0, SHIPPED["max_force"], 12)
        wrench = SHIPPED_A @ f_true  # reachable within the max force by construction
        f, achieved = A.allocate_thrust(wrench, **SHIPPED)
        assert np.all(f >= 0) and np.all(f <= SHIPPED["max_force"])
        np.testing.assert_allclose(achieved, wrench, rtol=0, atol=1e-10)
        np.testing.assert_allclose(SHIPPED_A @ f, achieved, rtol=0, atol=1e-15)
    pure_torque = np.array([0, 0, 0.3, 0, 0, 0])  # a crosswise x pair
    np.testing.assert_allclose(
        A.allocate_thrust(pure_torque, **SHIPPED)[1], pure_torque, atol=1e-12
    )


def test_an_unreachable_wrench_gets_the_nearest_reachable_one():
    wrench = np.array([0, 0, 0, 100.0, 0, 0])  # 100 N along x; two thrusters give at most 4
    f, achieved = A.allocate_thrust(wrench, **SHIPPED)
    np.testing.assert_allclose(achieved, [0, 0, 0, 4.0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(f[:2], 2.0, rtol=1e-12)  # the two +x thrusters at full force
    np.testing.assert_allclose(f[2:], 0, atol=1e-9)


def test_thruster_sets_that_miss_a_direction_are_reported():
    through_com = A.thrust_matrix(
        positions=np.zeros((6, 3)), directions=np.vstack([np.eye(3), -np.eye(3)])
    )
    assert A.wrench_deficiency(through_com) == (
        "the thrusters span only 3 of the 6 wrench directions (rank 3 < 6)"
    )
    pushing_forward = SHIPPED_A[:, [0, 1, 4, 5, 8, 9]]  # along +x, +y, +z only: rank 6, but
    assert np.linalg.matrix_rank(pushing_forward) == 6  # 6 one-way forces cannot span R⁶
    message = A.wrench_deficiency(pushing_forward)
    assert message.startswith("the thrusters cannot produce the wrench -A[:, ")
    assert "\n" not in message


@pytest.mark.parametrize(
    ("settings", "message"),
    [
        ({"directions": [[1, 1, 0]]}, "directions[0] = [1.0, 1.0, 0.0]; expected a unit vector"),
        ({"positions": [[0, 0]]}, "expected 1 finite 3-vectors, one per direction"),
        ({"positions": [[0, 0, np.nan]]}, "expected 1 finite 3-vectors"),
        ({"max_force": -1.0}, "max_force = -1.0; expected a finite number > 0"),
        ({"wrench": [1, 2]}, "wrench = [1, 2]; expected 6 finite numbers"),
    ],
)
def test_bad_thruster_settings_are_one_line_errors(settings, message):
    arguments = {"positions": [[0, 0, 0]], "directions": [[1, 0, 0]], "max_force": 1.0}
    arguments |= settings
    wrench = arguments.pop("wrench", np.zeros(6))
    with pytest.raises(ValueError, match="^[^\n]*$") as error:
        A.allocate_thrust(wrench, **arguments)
    assert message in str(error.value)


def test_propellant_is_the_total_impulse_over_isp_g0():
    t = np.linspace(0, 10, 11)
    thrust = np.column_stack([np.full(11, 2.0), np.full(11, 0.5)])  # 25 N s in all
    assert A.propellant_mass(t, thrust) == pytest.approx(25 / (220 * 9.80665), rel=1e-14)
    assert A.propellant_mass(t, thrust, specific_impulse=300) == pytest.approx(
        25 / (300 * 9.80665), rel=1e-14
    )
    ramp = np.linspace(0, 1, 11)  # one thruster ramping 0 -> 1 N: 5 N s (trapezoid exact)
    assert A.propellant_mass(t, ramp) == pytest.approx(5 / (220 * 9.80665), rel=1e-14)
    with pytest.raises(ValueError, match="expected >= 2 increasing finite instants"):
        A.propellant_mass(t[::-1], thrust)
    with pytest.raises(ValueError, match="expected 11 rows"):
        A.propellant_mass(t, thrust[:5])
    with pytest.raises(ValueError, match="specific_impulse = 0; expected a finite number > 0"):
        A.propellant_mass(t, thrust, specific_impulse=0)


def test_the_allocation_is_the_least_squares_forces_among_exact_ones():
    """12 thrusters for 6 wrench rows leave many exact solutions: the allocation returns the
    one of least Σf² (checked against SciPy's SLSQP on min |f|² subject to A f = w and the
    bounds, an independent solver), so nearby wrenches get nearby forces (no jumps)."""
    from scipy.optimize import minimize

    rng = np.random.default_rng(3)
    for _ in range(5):
        wrench = rng.uniform(-0.5, 0.5, 6)
        f, achieved = A.allocate_thrust(wrench, **SHIPPED)
        np.testing.assert_allclose(achieved, wrench, rtol=0, atol=1e-10)
        reference = minimize(
            lambda x: x @ x,
            np.ones(12),
            jac=lambda x: 2 * x,
            bounds=[(0.0, 2.0)] * 12,
            constraints={"type": "eq", "fun": lambda x, w=wrench: SHIPPED_A @ x - w},
            method="SLSQP",
            options={"ftol": 1e-14, "maxiter": 500},
        ).x
        np.testing.assert_allclose(f, reference, rtol=0, atol=1e-6)
        nearby, _ = A.allocate_thrust(wrench + 1e-6 * rng.normal(size=6), **SHIPPED)
        assert np.abs(nearby - f).max() < 1e-4


def test_a_subspace_of_wrenches_is_checked_row_by_row():
    """Six thrusters through the base's origin make every pure force and no torque; without
    the -z one, no force along -z either."""
    through = A.thrust_matrix(
        positions=np.zeros((6, 3)), directions=np.vstack([np.eye(3), -np.eye(3)])
    )
    assert A.wrench_deficiency(through, rows=[3, 4, 5]) is None
    assert A.wrench_deficiency(through, rows=[2]) == (
        "no non-negative forces make a pure torque about +z (forces act one way only)"
    )
    assert A.wrench_deficiency(through[:, :5], rows=[3, 4, 5]) == (
        "no non-negative forces make a pure force along -z (forces act one way only)"
    )
    assert A.wrench_deficiency(SHIPPED_A, rows=range(6)) is None
