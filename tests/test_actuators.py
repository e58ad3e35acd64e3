"""Reaction wheels on the base (ffsat_drake.actuators): the wheels in the plant, the momentum
they exchange with the rest of the system (checked against Drake's momentum and,
independently, a closed form), and their limits."""

import functools

import numpy as np
import pytest
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator, SimulatorConfig
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource, LogVectorOutput, Sine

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
