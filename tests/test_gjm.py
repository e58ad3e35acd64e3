"""The Generalized Jacobian (``gjm``) on every robot, against Drake's own kinematics and dynamics:

- J* q̇_r is the end-effector velocity of the system moving with zero momentum (the base at
  v_b = J_b q̇_r, which Drake's spatial momentum confirms is zero), at 50 random states;
- with momentum, J* q̇_r plus the momentum term is the end-effector velocity;
- J* q̇_r is a central difference of the end-effector position along a simulated free flight;
- Ḡ = J* H*⁻¹ (the controller's matrix and the GJM are singular together);
- every run logs √det(J*J*ᵀ) and σ_min(J*), equal to a numpy recomputation from M's blocks.
"""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from robot_models import ROBOTS, random_state, robot_scenario

from ffsat_drake.builders import make_controller, make_robot_plant, robot_args
from ffsat_drake.gjm import GeneralizedJacobian, manipulability
from ffsat_drake.plant import add_satellite, base_velocity_indices, set_default_joint_positions
from ffsat_drake.simulation import simulate

#: Relative tolerance of identities evaluated in double precision (J*, a 6x6 solve, products of
#: Jacobians with entries ~1): a few hundred ε times the conditioning of H_b (~10 for 35-150 kg
#: bases against ~1 kg links).
IDENTITY_RTOL = 1e-10


def _task_velocity(plant, context, tasks) -> np.ndarray:
    """ẏ from Drake's frame velocities (position, then ω for a pose task)."""
    out = []
    for task in tasks:
        V = plant.GetFrameByName(task.frame).CalcSpatialVelocityInWorld(context)
        if task.kind != "orientation":
            out.append(V.translational())
        if task.kind != "position":
            out.append(V.rotational())
    return np.concatenate(out)


def _zero_momentum_state(plant, context, gjm, rng):
    """A random configuration with random joint rates and the base at J_b q̇_r."""
    x = random_state(plant, rng)
    plant.SetPositionsAndVelocities(context, x)
    B = plant.MakeActuationMatrix()
    qd = rng.uniform(-0.5, 0.5, plant.num_actuators())
    _, J_b = gjm.calc(context)
    v = B @ qd
    v[base_velocity_indices(plant)] = J_b @ qd
    plant.SetVelocities(context, v)
    return qd


@pytest.mark.parametrize("name", ROBOTS)
def test_gjm_is_the_zero_momentum_velocity(name, planar_4r_file):
    scenario = robot_scenario(name, planar_4r_file)
    plant = make_robot_plant(scenario)
    context = plant.CreateDefaultContext()
    tasks = scenario.tasks()
    gjm = GeneralizedJacobian(plant, tasks)
    rng = np.random.default_rng(15)
    for _ in range(50):
        qd = _zero_momentum_state(plant, context, gjm, rng)
        # Zero momentum, by Drake's own spatial momentum (about the origin: P = 0 makes the
        # point irrelevant).
        h = plant.CalcSpatialMomentumInWorldAboutPoint(context, np.zeros(3))
        scale = plant.CalcTotalMass(context) * np.abs(plant.GetVelocities(context)).max()
        assert np.abs(np.concatenate([h.rotational(), h.translational()])).max() <= 1e-12 * scale
        J_star, _ = gjm.calc(context)
        y_dot = _task_velocity(plant, context, tasks)
        assert np.abs(J_star @ qd - y_dot).max() <= IDENTITY_RTOL * np.abs(y_dot).max()
        assert np.abs(gjm.momentum_velocity(context)).max() <= IDENTITY_RTOL * np.abs(y_dot).max()


@pytest.mark.parametrize("name", ROBOTS)
def test_rate_amplification_is_what_a_joint_rate_error_does_to_the_task_velocity(
    name, planar_4r_file
):
    """G = J_m J*⁻¹: a joint-rate error δ with the base twist left true changes Drake's task
    velocity by G J* δ (at zero-momentum states); None for a redundant arm (J* not square)."""
    scenario = robot_scenario(name, planar_4r_file)
    plant = make_robot_plant(scenario)
    context = plant.CreateDefaultContext()
    tasks = scenario.tasks()
    gjm = GeneralizedJacobian(plant, tasks)
    B = plant.MakeActuationMatrix()
    rng = np.random.default_rng(17)
    for _ in range(20):
        _zero_momentum_state(plant, context, gjm, rng)
        G = gjm.rate_amplification(context)
        J_star, _ = gjm.calc(context)
        if J_star.shape[0] != J_star.shape[1]:
            assert G is None
            return
        y_dot = _task_velocity(plant, context, tasks)
        delta = rng.uniform(-0.1, 0.1, plant.num_actuators())
        plant.SetVelocities(context, plant.GetVelocities(context) + B @ delta)
        change = _task_velocity(plant, context, tasks) - y_dot
        assert np.abs(G @ J_star @ delta - change).max() <= IDENTITY_RTOL * np.abs(y_dot).max()


@pytest.mark.parametrize("name", ROBOTS)
def test_momentum_term(name, planar_4r_file):
    """Any velocities (momentum not zero): ẏ = J* q̇_r + J_base H_b⁻¹ h_b."""
    scenario = robot_scenario(name, planar_4r_file)
    plant = make_robot_plant(scenario)
    context = plant.CreateDefaultContext()
    tasks = scenario.tasks()
    gjm = GeneralizedJacobian(plant, tasks)
    rng = np.random.default_rng(16)
    B = plant.MakeActuationMatrix()
    for _ in range(20):
        plant.SetPositionsAndVelocities(context, random_state(plant, rng))
        term = gjm.momentum_velocity(context)
        y_dot = _task_velocity(plant, context, tasks)
        J_star, _ = gjm.calc(context)
        predicted = J_star @ (B.T @ plant.GetVelocities(context)) + term
        assert np.abs(term).max() > 1e-3 * np.abs(y_dot).max()  # the term matters here
        assert np.abs(predicted - y_dot).max() <= IDENTITY_RTOL * np.abs(y_dot).max()


@pytest.mark.parametrize("name", ["paper", "redundant_7dof"])
def test_gjm_against_a_finite_difference_of_a_free_flight(name, planar_4r_file):
    """A simulated free flight from rest (zero momentum) under constant torques (±0.1 N m): the
    central difference (h = 0.1 ms) of the end-effector position equals J* q̇_r. Truncation
    error h²/6 |y⃛| ≈ 2e-9 |y⃛| (|y⃛| reaches ~100 m/s³ on the iiwa's light wrist) and the
    integration error (accuracy 1e-12, over 2h: ~5e-9 m/s) stay well inside 1e-6 relative."""
    scenario = robot_scenario(name, planar_4r_file)
    builder = DiagramBuilder()
    plant, _ = add_satellite(builder, **robot_args(scenario))
    set_default_joint_positions(plant, scenario.robot.initial_joint_positions)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    integrator = simulator.get_mutable_integrator()
    integrator.set_target_accuracy(1e-12)
    integrator.set_maximum_step_size(1e-4)
    root = simulator.get_mutable_context()
    context = plant.GetMyMutableContextFromRoot(root)
    rng = np.random.default_rng(17)
    plant.get_actuation_input_port().FixValue(
        context, rng.uniform(-0.1, 0.1, plant.num_actuators())
    )
    tasks = scenario.robot.tasks()
    gjm = GeneralizedJacobian(plant, tasks)
    B = plant.MakeActuationMatrix()
    h = 1e-4

    def positions() -> np.ndarray:
        return np.concatenate(
            [plant.GetFrameByName(t.frame).CalcPoseInWorld(context).translation() for t in tasks]
        )

    offsets = np.cumsum([0] + [6 if t.kind == "pose" else 3 for t in tasks])[:-1]
    position_rows = np.concatenate([o + np.arange(3) for o in offsets])
    for t in (0.3, 0.6, 0.9):
        simulator.AdvanceTo(t - h)
        before = positions()
        simulator.AdvanceTo(t)
        J_star, _ = gjm.calc(context)
        predicted = (J_star @ (B.T @ plant.GetVelocities(context)))[position_rows]
        simulator.AdvanceTo(t + h)
        difference = (positions() - before) / (2 * h)
        assert np.abs(predicted).max() > 1e-4  # the arm is moving
        assert np.abs(difference - predicted).max() <= 1e-6 * np.abs(predicted).max()


@pytest.mark.parametrize("name", ROBOTS)
def test_gbar_is_gjm_times_inverse_generalized_inertia(name, planar_4r_file):
    """Ḡ = J M⁻¹ B (the controller's) equals J* H*⁻¹, H* = H_m − H_bmᵀ H_b⁻¹ H_bm (numpy from M's
    blocks): the decoupling law and the GJM share their singularities."""
    scenario = robot_scenario(name, planar_4r_file)
    controller = make_controller(scenario)
    plant = make_robot_plant(scenario)
    context = plant.CreateDefaultContext()
    gjm = GeneralizedJacobian(plant, scenario.tasks())
    desired = np.zeros(controller.get_desired_trajectory_input_port().size())
    rng = np.random.default_rng(18)
    B = plant.MakeActuationMatrix()
    b = base_velocity_indices(plant)
    for _ in range(10):
        x = random_state(plant, rng)
        plant.SetPositionsAndVelocities(context, x)
        M = plant.CalcMassMatrix(context)
        H_b, H_bm, H_m = M[np.ix_(b, b)], M[b] @ B, B.T @ M @ B
        H_star = H_m - H_bm.T @ np.linalg.solve(H_b, H_bm)
        J_star, _ = gjm.calc(context)
        G = controller.calc_law(x, desired)["G"]
        assert np.abs(G - J_star @ np.linalg.inv(H_star)).max() <= IDENTITY_RTOL * np.abs(G).max()
        # generalized_inertia: the joints' block of M⁻¹ is its inverse (the torque-to-joint-
        # acceleration map of Drake's forward dynamics at rest, base free).
        joints_of_M_inv = B.T @ np.linalg.solve(M, B)
        H_inv = np.linalg.inv(gjm.generalized_inertia(context))
        assert np.abs(H_inv - joints_of_M_inv).max() <= IDENTITY_RTOL * np.abs(H_inv).max()


def test_runs_log_gjm_measures(paper):
    """``gjm_manipulability`` and ``gjm_min_singular_value`` per sample, equal to √det(J*J*ᵀ) and
    σ_min of J* built in numpy from M's blocks and Drake's Jacobian at the logged state."""
    import dataclasses

    from pydrake.multibody.tree import JacobianWrtVariable

    scenario = dataclasses.replace(paper[4], duration=0.2)
    results = simulate(scenario)
    K = len(results["t"])
    assert results["gjm_manipulability"].shape == (K,)
    assert results["gjm_min_singular_value"].shape == (K,)
    plant = make_robot_plant(scenario)
    context = plant.CreateDefaultContext()
    B = plant.MakeActuationMatrix()
    b = base_velocity_indices(plant)
    frame, W = plant.GetFrameByName("end_effector"), plant.world_frame()
    for k in (0, K // 2, K - 1):
        plant.SetPositionsAndVelocities(context, np.concatenate([results["q"][k], results["v"][k]]))
        M = plant.CalcMassMatrix(context)
        J = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kV, frame, np.zeros(3), W, W
        )
        J_star = J @ B - J[:, b] @ np.linalg.solve(M[np.ix_(b, b)], M[b] @ B)
        w = np.sqrt(np.linalg.det(J_star @ J_star.T))
        s_min = np.linalg.svd(J_star, compute_uv=False)[-1]
        assert results["gjm_manipulability"][k] == pytest.approx(w, rel=1e-12)
        assert results["gjm_min_singular_value"][k] == pytest.approx(s_min, rel=1e-12)
    assert manipulability(np.eye(3) * 2.0) == (8.0, 2.0)
