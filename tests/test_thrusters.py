"""Thrusters in scenarios (``Scenario.thrusters``, ``parts.add_thrusters``), the base's pose as
a task (``base_task: pose``) and the wheels' momentum management (``thrusters.unload_above``).

The physics checks are against things the code under test does not compute: the closed-form
solution of ë + K_d ė + K_p e = 0 from the initial error and rate, the change of the system's
momentum (Drake's, from the logged state) against the integral of the wrench the thrusters'
Propeller forces apply, integrated by a test system of its own from the plant's forces (not
from the allocation or the thrust log), and the limits as configured."""

import dataclasses

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.multibody.math import SpatialVelocity
from pydrake.multibody.plant import ExternallyAppliedSpatialForce
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.primitives import ConstantVectorSource

from ffsat_drake import actuators
from ffsat_drake.builders import make_robot_plant
from ffsat_drake.config import (
    ConfigError,
    GjmRmrc,
    IoDecoupling,
    Kalman,
    ReactionWheels,
    Scenario,
    ThrusterSet,
    neutral_fields,
    scenario_to_dict,
    validate,
    without_neutral,
)
from ffsat_drake.config.free_flying import HYDRAZINE_ISP
from ffsat_drake.parts import PARTS, ScenarioDiagram, add_robot, add_thrusters
from ffsat_drake.plant import base_body_of, base_velocity_indices
from ffsat_drake.simulation import check_scenario, simulate

KP, KD = 10.0, 50.0  # the paper's gains (IoDecoupling's defaults)
AXES = np.eye(3).tolist()
STRONG_WHEELS = ReactionWheels(axes=AXES, max_torque=1e3, max_speed=1e4)  # never reached
SHIPPED = actuators.PAPER_BASE_THRUSTERS
STRONG_THRUSTERS = ThrusterSet(**(SHIPPED | {"max_force": 1e3}))


def _flying(*, thrusters=STRONG_THRUSTERS, wheels=STRONG_WHEELS, duration=1.0, **changes):
    """The paper's scenario, noiseless, with ``wheels``, ``thrusters`` and base_task pose, the
    law in its continuous mode (the exact closed loop), RK3 at accuracy 1e-6 (as the wheels'
    closed-form test)."""
    scenario = Scenario(
        duration=duration,
        reaction_wheels=wheels,
        thrusters=thrusters,
        base_task="pose",
        controller=IoDecoupling(mode="continuous"),
    )
    scenario = dataclasses.replace(scenario, **changes)
    scenario.simulator_config.accuracy = 1e-6
    return validate(scenario)


# --- configuration -------------------------------------------------------------------------


def test_no_thrusters_are_neutral_and_the_isp_is_hydrazines():
    assert neutral_fields()["thrusters"]["positions"] == []
    assert "thrusters" not in without_neutral(scenario_to_dict(Scenario()))
    kept = without_neutral(scenario_to_dict(_flying()))
    assert kept["thrusters"]["positions"] == SHIPPED["positions"] and kept["base_task"] == "pose"
    assert ThrusterSet().specific_impulse == HYDRAZINE_ISP == actuators.HYDRAZINE_ISP


FORWARD = [i for i, d in enumerate(SHIPPED["directions"]) if max(d) > 0]  # +x, +y, +z
FORWARD_ONLY = {  # six thrusters along +x, +y, +z only: no force along -x
    "positions": [SHIPPED["positions"][i] for i in FORWARD],
    "directions": [SHIPPED["directions"][i] for i in FORWARD],
}


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"thrusters": ThrusterSet(positions=[[0, 0, 0]], directions=[[1, 1, 0]])}, "unit 3"),
        (
            {"thrusters": ThrusterSet(positions=[[0, 0, 0]], directions=AXES)},
            "thrusters.positions = [[0.0, 0.0, 0.0]]: must have one position per direction (3)",
        ),
        ({"thrusters": ThrusterSet(**(SHIPPED | {"max_force": 0.0}))}, "thrusters.max_force = 0.0"),
        ({"thrusters": ThrusterSet(**SHIPPED | {"specific_impulse": -1.0})}, "specific_impulse"),
        ({"thrusters": ThrusterSet()}, "base_task = 'pose': needs thrusters"),
        (
            {"thrusters": ThrusterSet(**FORWARD_ONLY)},
            "thrusters.directions = [[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, "
            "1.0, 0.0], [0.0, 0.0, …: cannot make the base wrench asked of them: no "
            "non-negative forces make a pure force along -x (forces act one way only)",
        ),
        ({"base_task": "none"}, "base_task = 'none': leaves the thrusters nothing to do"),
        (
            {
                "reaction_wheels": ReactionWheels(),
                "thrusters": dataclasses.replace(STRONG_THRUSTERS, unload_above=0.5),
            },
            "needs reaction wheels to unload",
        ),  # fmt: skip
        ({"thrusters": ThrusterSet(unload_above=0.5), "base_task": "attitude"}, "needs thrusters"),
        (
            {"thrusters": dataclasses.replace(STRONG_THRUSTERS, unload_above=0.5)},
            "thrusters.unload_above = 0.5: needs a sampled law",
        ),
        (
            {"thrusters": ThrusterSet(positions=[[0, 0, 2e3]], directions=[[0, 0, 1]])},
            "must lie within 1000 m of the base's origin",
        ),
        ({"compensation": Kalman()}, "compensation = '!Kalman': cannot run with thrusters"),
        ({"controller": IoDecoupling(null_space="base_rate")}, "controller.null_space"),
        ({"controller": GjmRmrc()}, "needs controller !IoDecoupling"),
    ],
)
def test_bad_thruster_settings_are_refused_in_one_line(changes, message):
    with pytest.raises(ConfigError) as info:
        validate(dataclasses.replace(_flying(), **changes))
    assert message in str(info.value) and "\n" not in str(info.value)


def test_a_set_that_makes_only_what_the_task_asks_is_accepted():
    """With wheels, base_task pose asks the thrusters for forces only: six thrusters through
    the base's origin (no torque at all) do; without wheels they would need torques too."""
    through_origin = ThrusterSet(positions=[[0, 0, 0]] * 6, directions=AXES + (-np.eye(3)).tolist())
    validate(_flying(thrusters=through_origin))
    with pytest.raises(ConfigError, match="a pure torque about"):
        validate(_flying(thrusters=through_origin, wheels=ReactionWheels()))


def test_thrusters_are_read_from_yaml(tmp_path):
    from ffsat_drake.config import load_scenarios

    path = tmp_path / "flying.yaml"
    path.write_text(
        "scenario_70:\n"
        "  reaction_wheels: {axes: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]}\n"
        "  thrusters: {positions: [[0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0], [0, 0, 0],\n"
        "              [0, 0, 0]], directions: [[1, 0, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0],\n"
        "              [0, -1, 0], [0, 0, -1]], max_force: 2.0}\n"
        "  base_task: pose\n"
    )
    scenario = load_scenarios(path)[70]
    assert scenario.thrusters.max_force == 2.0 and len(scenario.thrusters.directions) == 6
    assert [t.kind for t in scenario.tasks()] == ["position", "pose"]


def test_without_wheels_the_pose_takes_the_whole_wrench():
    """m = 9 outputs (the end effector's 3, the base's 6): 3 joints and the 6 wrench rows
    without wheels, 3 joints, 3 wheels and the 3 force rows with them (square both ways); the
    arm alone (no thrusters) is refused by the under-actuated rule."""
    from ffsat_drake.config import thrust_rows

    assert thrust_rows(_flying()) == [3, 4, 5]
    assert thrust_rows(_flying(wheels=ReactionWheels())) == [0, 1, 2, 3, 4, 5]
    attitude = _flying(wheels=ReactionWheels(), base_task="attitude")
    assert thrust_rows(attitude) == [0, 1, 2]
    check_scenario(attitude)


def test_a_redundant_arm_takes_the_wrench_rows_and_an_under_actuated_task_is_refused():
    """redundant_7dof (a 7-joint arm, its tool's pose) with base_task pose and the shipped set:
    n = 7 + 6 = 13 inputs against m = 12 outputs, the redundant law; continuous and noiseless
    the base holds (≤ 1e-9) and the tool's position error follows the closed form (≤ 1e-6 m).
    σ_min(Ḡ) = 0.0057 there (its force columns are accelerations per newton of a heavy base,
    in other units than the joints'), under the default 0.01 limit: 0 here. The paper's arm
    with a pose task: 12 outputs against 3 + 6 inputs, refused before simulating."""
    from ffsat_drake.config import load_scenarios

    seven = load_scenarios(robot="redundant_7dof")[0]
    law = dataclasses.replace(seven.controller, mode="continuous", min_singular_value=0.0)
    scenario = dataclasses.replace(
        seven, duration=0.3, thrusters=STRONG_THRUSTERS, base_task="pose", controller=law
    )
    scenario.simulator_config.accuracy = 1e-6
    check_scenario(validate(scenario))
    r = simulate(scenario)
    t, e, e_dot = r["t"], r["e"], r["e_dot"]
    assert r["u_cmd"].shape[1] == 7 and len(r["task_names"]) == 12
    assert np.abs(e[:, 6:]).max() <= 1e-9
    assert np.abs(e[0, :3]).max() > 1e-2  # a real transient
    assert np.abs(e[:, :3] - _closed_form(e[0, :3], e_dot[0, :3], t)).max() <= 1e-6
    paper = Scenario()
    pose = dataclasses.replace(paper.robot.end_effectors[0], task="pose")
    robot = dataclasses.replace(paper.robot, end_effectors=[pose])
    arm = validate(dataclasses.replace(_flying(wheels=ReactionWheels()), robot=robot))
    with pytest.raises(ValueError, match="needs 12 outputs, the robot has 9 actuated"):
        check_scenario(arm)


# --- the base's pose held: the closed form ---------------------------------------------------

OMEGA0 = np.array([0.2, -0.1, 0.15])  # [rad/s] the base's initial spin (world)
V0 = np.array([0.05, 0.02, -0.03])  # [m/s] its origin's initial velocity (world)


def _push_base(scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram) -> None:
    """A test part: the base starts spinning at OMEGA0 (about one fixed axis: ė_R = ω) and
    moving at V0, so its pose error starts at 0 with the rates (V0, OMEGA0)."""
    plant = wiring.plant

    def push(root) -> None:
        context = plant.GetMyMutableContextFromRoot(root)
        plant.SetFreeBodySpatialVelocity(context, base_body_of(plant), SpatialVelocity(OMEGA0, V0))

    wiring.initializers.append(push)


def _closed_form(e0: np.ndarray, edot0: np.ndarray, t: np.ndarray) -> np.ndarray:
    """e(t) of ë + K_d ė + K_p e = 0 (scalar gains, distinct real roots), per component
    (test_free_flying checks the same formula against SciPy's expm)."""
    l1, l2 = np.roots([1.0, KD, KP])
    c1 = (edot0 - l2 * e0) / (l1 - l2)
    c2 = (l1 * e0 - edot0) / (l1 - l2)
    return np.outer(np.exp(l1 * t), c1) + np.outer(np.exp(l2 * t), c2)


@pytest.mark.parametrize("wheels", [STRONG_WHEELS, ReactionWheels()], ids=["wheels", "no_wheels"])
def test_base_pose_and_end_effector_meet_the_closed_form(wheels):
    """The paper's robot with the shipped thruster set (limits far above the need), base_task
    pose, continuous and noiseless: from the base's push and the end effector's 11 cm start,
    the base's position error (≤ 1e-6 m), its attitude error (≤ 1e-6 rad) and the end
    effector's (≤ 1e-6 m) follow the closed form from their initial error and rate."""
    parts = list(PARTS)
    parts.insert(parts.index(add_robot) + 1, _push_base)
    r = simulate(_flying(wheels=wheels), parts=parts)
    t, e, e_dot = r["t"], r["e"], r["e_dot"]
    assert list(r["task_names"][3:6]) == ["base/x", "base/y", "base/z"]
    np.testing.assert_allclose(e_dot[0, 3:], np.r_[V0, OMEGA0], atol=1e-12)  # a real transient
    base = _closed_form(np.zeros(6), np.r_[V0, OMEGA0], t)
    assert np.abs(base[:, :3]).max() > 5e-4 and np.abs(base[:, 3:]).max() > 3e-3
    assert np.abs(e[:, 3:6] - base[:, :3]).max() <= 1e-6  # m
    assert np.abs(e[:, 6:] - base[:, 3:]).max() <= 1e-6  # rad
    assert np.abs(e[:, :3] - _closed_form(e[0, :3], e_dot[0, :3], t)).max() <= 1e-6
    assert r["u_cmd"].shape[1] == 3 + len(wheels.axes)  # the joints' share, not the wrench
    assert r["thrust"].shape == (len(t), 12) and r["thrust"].min() >= 0.0
    assert r["thrust"].max() > 1.0  # the thrusters hold the base against the arm's recoil


def test_a_force_limit_below_the_need_saturates_and_is_never_exceeded():
    """Holding the base's position through the 11 cm start asks 5.8 N along y (two thrusters
    push each way); at 0.3 N each the thrust saturates (some thruster at its limit, none above
    it) and the base drifts by 0.2 mm (the closed form, from rest, is zero; with the limit
    above the need the base holds to 1e-18 m)."""
    r = simulate(_flying(thrusters=ThrusterSet(**(SHIPPED | {"max_force": 0.3}))))
    assert np.abs(r["base_wrench"][0, 3:]).max() > 5.0  # what the law asks at the start
    assert r["thrust"].max() == pytest.approx(0.3, abs=1e-12)
    assert r["thrust"].max() <= 0.3 and r["thrust"].min() >= 0.0
    assert np.abs(r["e"][:, 3:6]).max() > 1e-4


# --- momentum and propellant ---------------------------------------------------------------


class _WrenchIntegral(LeafSystem):
    """∫ [Σ p_WQ × F; Σ F; Σ|F|] dt of the spatial forces on the plant (about the world
    origin, world), from the Propeller's output itself, as continuous state."""

    def __init__(self):
        super().__init__()
        self._forces = self.DeclareAbstractInputPort(
            "spatial_forces", AbstractValue.Make([ExternallyAppliedSpatialForce()])
        )
        self._poses = self.DeclareAbstractInputPort(
            "body_poses", AbstractValue.Make([RigidTransform()])
        )
        self.DeclareContinuousState(7)
        self.DeclareVectorOutputPort("integral", 7, self._output)

    def DoCalcTimeDerivatives(self, context, derivatives):
        poses, rate = self._poses.Eval(context), np.zeros(7)
        for applied in self._forces.Eval(context):
            X_WB = poses[int(applied.body_index)]
            p_WQ = X_WB.multiply(applied.p_BoBq_B)
            F = applied.F_Bq_W
            rate[:3] += F.rotational() + np.cross(p_WQ, F.translational())
            rate[3:6] += F.translational()
            rate[6] += np.linalg.norm(F.translational())
        derivatives.get_mutable_vector().SetFromVector(rate)

    def _output(self, context, output: BasicVector):
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector())


def _integrate_wrench(scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram) -> None:
    integral = builder.AddSystem(_WrenchIntegral())
    thrusters = builder.GetSubsystemByName("thrusters")
    builder.Connect(thrusters.GetOutputPort("spatial_forces"), integral.get_input_port(0))
    builder.Connect(wiring.plant.get_body_poses_output_port(), integral.get_input_port(1))
    wiring.log("wrench_integral", integral.get_output_port(), lambda x: {"wrench_integral": x})


def _with(*added):
    parts = list(PARTS)
    at = parts.index(add_thrusters) + 1
    return parts[:at] + list(added) + parts[at:]


def _momentum_about_origin(scenario, r) -> np.ndarray:
    """[L; p] about the world origin (world) at every sample, from the logged state."""
    plant = make_robot_plant(scenario)
    context = plant.CreateDefaultContext()
    out = []
    for q, v in zip(r["q"], r["v"], strict=True):
        plant.SetPositionsAndVelocities(context, np.r_[q, v])
        L = plant.CalcSpatialMomentumInWorldAboutPoint(context, np.zeros(3))
        out.append(np.r_[L.rotational(), L.translational()])
    return np.array(out)


def test_the_momentum_changes_by_the_thrusters_impulse_and_the_propellant_is_their_impulse():
    """The sampled law (held forces) with the shipped thrusters at 2 N holding the pose of a
    base without wheels (they torque it too) against the arm and the torque noise on the
    joints: over 0.5 s Drake's momentum about the world origin changes by the integral of the
    Propeller forces' wrench (≤ 1e-9 N s, N m s: the integrator's accuracy, 1e-8 relative, on
    impulses of order 0.1), and the logged propellant is ∫Σ|F| dt / (Isp g0)."""
    scenario = _flying(
        duration=0.5,
        thrusters=ThrusterSet(**SHIPPED),
        wheels=ReactionWheels(),
        controller=IoDecoupling(),
        noise=dataclasses.replace(Scenario().noise, delta_u=0.5),
    )
    scenario.simulator_config.accuracy = 1e-8
    r = simulate(scenario, parts=_with(_integrate_wrench))
    momentum = _momentum_about_origin(scenario, r)
    impulse = r["wrench_integral"]
    assert np.abs(impulse[-1, :3]).max() > 0.1 and np.abs(impulse[-1, 3:6]).max() > 0.1
    np.testing.assert_allclose(momentum - momentum[0], impulse[:, :6], rtol=0, atol=1e-9)
    isp_g0 = scenario.thrusters.specific_impulse * actuators.G0
    np.testing.assert_allclose(r["propellant"], impulse[:, 6] / isp_g0, rtol=1e-6, atol=1e-12)
    assert r["thrust"].max() <= 2.0


# --- momentum management -------------------------------------------------------------------

DISTURBANCE = np.array([0.0, 0.0, 0.6])  # [N m] a constant torque on the base (world)


def _disturb(scenario, *, builder: DiagramBuilder, wiring: ScenarioDiagram) -> None:
    """A test part: a constant torque on the base (its generalized force, world), which the
    wheels holding the attitude take up: their momentum grows by 0.6 N m s each second."""
    plant = wiring.plant
    tau = np.zeros(plant.num_velocities())
    tau[base_velocity_indices(plant)[:3]] = DISTURBANCE
    source = builder.AddSystem(ConstantVectorSource(tau))
    builder.Connect(source.get_output_port(), plant.get_applied_generalized_force_input_port())


def _unloading(unload_above: float | None) -> Scenario:
    """base_task attitude, wheels of 0.05 kg m² limited to 20 rad/s (1 N m s), the shipped
    thrusters (0.8 N m of pure torque per axis) used only to unload (None: no thrusters), the
    sampled law."""
    thrusters = ThrusterSet()
    if unload_above is not None:
        thrusters = ThrusterSet(**SHIPPED | {"unload_above": unload_above, "unload_rate": 1.0})
    scenario = Scenario(
        duration=2.5,
        reaction_wheels=ReactionWheels(axes=AXES, inertia=0.05, max_torque=15.0, max_speed=20.0),
        thrusters=thrusters,
        base_task="attitude",
    )
    scenario.simulator_config.accuracy = 1e-8
    return validate(scenario)


@pytest.mark.slow
def test_unloading_keeps_the_wheels_below_their_limit_under_a_constant_torque():
    """0.6 N m on the base fills a 1 N m s wheel in about 1.7 s: without unloading the z wheel
    reaches its 20 rad/s limit within the 2.5 s; with unloading above half of it (10 rad/s)
    the thrusters torque the base against the wheels' momentum (up to their 0.8 N m), the
    wheels stay below the limit (11.6 rad/s at most), the attitude stays held within 1e-2 rad
    (the law does not know the torque: 8.5e-3 rad), and the momentum changes by the
    disturbance's impulse plus the thrusters' (Propeller forces, integrated apart), to 1e-8
    (the integrator's 1e-8 relative on impulses below 1 N m s)."""
    free = simulate(_unloading(None), parts=_with(_disturb))
    assert free["wheel_at_limit"].any() and np.abs(free["wheel_speed"]).max() >= 20.0

    scenario = _unloading(0.5)
    r = simulate(scenario, parts=_with(_disturb, _integrate_wrench))
    assert not r["wheel_at_limit"].any() and np.abs(r["wheel_speed"]).max() < 20.0
    assert np.abs(r["wheel_speed"]).max() > 10.0  # it did reach the unloading threshold
    assert r["thrust"].any() and np.abs(r["base_wrench"][:, 3:]).max() == 0.0  # torque only
    assert np.abs(r["e"][:, 3:]).max() < 1e-2
    momentum = _momentum_about_origin(scenario, r)
    impulse = r["wrench_integral"][:, :6] + np.outer(r["t"], np.r_[DISTURBANCE, np.zeros(3)])
    np.testing.assert_allclose(momentum - momentum[0], impulse, rtol=0, atol=1e-8)


# --- the shipped robot ---------------------------------------------------------------------


def test_the_shipped_flying_robot_holds_its_base_pose():
    """``--robot paper_flying``: the paper's nine, their noise and seeds, on the satellite with
    three wheels and the shipped twelve thrusters at 5 N, base_task pose. Scenario 0 for 1 s
    (the sampled law): the base moves by less than 1e-6 m and turns by less than 1e-6 rad
    (the free-floating base moves by millimetres and turns by degrees), the thrust never
    exceeds 5 N and no wheel limit is met."""
    from ffsat_drake.config import load_scenarios

    paper, flying = load_scenarios(), load_scenarios(robot="paper_flying")
    assert sorted(flying) == sorted(paper) == list(range(9))
    for i, scenario in flying.items():
        assert scenario.noise == paper[i].noise and scenario.seed == paper[i].seed
        assert scenario.thrusters.positions == SHIPPED["positions"]
        assert scenario.base_task == "pose" and scenario.reaction_wheels.axes == AXES
    r = simulate(dataclasses.replace(flying[0], duration=1.0))
    free = simulate(dataclasses.replace(paper[0], duration=1.0))
    moved = np.abs(r["q"][:, 4:7] - r["q"][0, 4:7]).max()  # the base's origin [m]
    assert moved < 1e-6 < 1e-3 < np.abs(free["q"][:, 4:7] - free["q"][0, 4:7]).max()
    turned = np.abs(r["euler_xyz"] - r["euler_xyz"][0]).max()
    assert turned < 1e-6 < 1e-2 < np.abs(free["euler_xyz"] - free["euler_xyz"][0]).max()
    assert 0.0 <= r["thrust"].min() and r["thrust"].max() <= 5.0
    assert not r["wheel_at_limit"].any() and r["propellant"][-1] > 0


# --- the allocation system -----------------------------------------------------------------


def test_pure_torque_limits_are_the_lever_arms_closed_form():
    """The shipped set's largest pure torque per axis: one pair fired crosswise, 2 thrusters
    x 2 N x 0.2 m = 0.8 N m (the linear program finds no more)."""
    from ffsat_drake.thrust_allocation import pure_torque_limits

    A = actuators.thrust_matrix(positions=SHIPPED["positions"], directions=SHIPPED["directions"])
    np.testing.assert_allclose(pure_torque_limits(A, 2.0), [0.8, 0.8, 0.8], rtol=1e-9)


def _allocation_context(system, *, R_WB, speeds=None, command=None):
    from pydrake.math import RotationMatrix

    context = system.CreateDefaultContext()
    poses = [RigidTransform(), RigidTransform(RotationMatrix(R_WB), [1.0, 2.0, 3.0])]
    system.GetInputPort("body_poses").FixValue(context, poses)
    if command is not None:
        system.GetInputPort("wrench_command").FixValue(context, command)
    if speeds is not None:
        system.GetInputPort("wheel_state").FixValue(context, np.r_[np.zeros(3), speeds])
    return context


def _ticked(system, context):
    """The context after one periodic update (the tick), as the simulator would apply it."""
    updated = system.EvalUniquePeriodicDiscreteUpdate(context)
    context.SetDiscreteState(updated.get_vector(0).CopyToVector())
    return context


def test_the_allocation_turns_the_world_wrench_into_the_base_frame_at_the_ticks():
    """The law's force rows in world, the base turned by R_WB (sampled at the tick): the forces'
    wrench in the base frame is [0; R_WBᵀ f_W] (numpy), within [0, max_force]."""
    from scipy.spatial.transform import Rotation

    from ffsat_drake.thrust_allocation import ThrustAllocation

    R_WB = Rotation.from_rotvec([0.3, -0.5, 0.9]).as_matrix()
    f_W = np.array([0.7, -1.1, 0.4])
    system = ThrustAllocation(**SHIPPED, period=1e-3, base_body_index=1, rows=[3, 4, 5])
    context = _ticked(system, _allocation_context(system, R_WB=R_WB, command=f_W))
    forces = system.GetOutputPort("thrust_command").Eval(context)
    A = actuators.thrust_matrix(positions=SHIPPED["positions"], directions=SHIPPED["directions"])
    np.testing.assert_allclose(A @ forces, np.r_[np.zeros(3), R_WB.T @ f_W], atol=1e-10)
    assert forces.min() >= 0.0 and forces.max() <= 2.0
    np.testing.assert_array_equal(system.GetOutputPort("base_wrench").Eval(context)[3:], f_W)


def test_the_unloading_switches_on_above_its_fraction_and_off_below_half_of_it():
    """Wheels limited to 100 rad/s, unload_above 0.6: on past 60 rad/s, still on at 40, off
    below 30; while on, the torque is -rate h_w (world, h_w = I_w Σ ω_i a_i) when within the
    0.8 N m pure-torque reach, and scaled into it when not."""
    from ffsat_drake.thrust_allocation import ThrustAllocation, WheelUnloading

    unloading = WheelUnloading(axes=AXES, inertia=0.05, max_speed=100.0, above=0.6, rate=0.1)
    system = ThrustAllocation(**SHIPPED, period=1e-3, base_body_index=1, unloading=unloading)
    R_WB = np.eye(3)
    context = _allocation_context(system, R_WB=R_WB, speeds=[0.0, 0.0, 59.0])
    torque = lambda c: system.GetOutputPort("base_wrench").Eval(c)[:3]  # noqa: E731
    assert not torque(_ticked(system, context)).any()  # below the threshold: off
    steps = [([0.0, 0.0, 61.0], True), ([0.0, 0.0, 40.0], True), ([0.0, 0.0, 29.0], False)]
    for speeds, on in steps:
        system.GetInputPort("wheel_state").FixValue(context, np.r_[np.zeros(3), speeds])
        h_W = 0.05 * np.asarray(speeds)
        expected = -0.1 * h_W if on else np.zeros(3)
        np.testing.assert_allclose(torque(_ticked(system, context)), expected, atol=1e-15)
    speeds = [90.0, -90.0, 90.0]  # asks 0.45 N m an axis: 1.7 x the reach, scaled down
    system.GetInputPort("wheel_state").FixValue(context, np.r_[np.zeros(3), speeds])
    tau = torque(_ticked(system, context))
    np.testing.assert_allclose(tau, -0.1 * 0.05 * np.array(speeds) / (3 * 0.45 / 0.8), rtol=1e-9)
    forces = system.GetOutputPort("thrust_command").Eval(context)
    A = actuators.thrust_matrix(positions=SHIPPED["positions"], directions=SHIPPED["directions"])
    np.testing.assert_allclose(A @ forces, np.r_[tau, np.zeros(3)], atol=1e-9)  # reached
