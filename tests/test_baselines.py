"""The baseline laws (``baselines``): each torque against a numpy implementation of its formula
with J* built independently from the mass matrix's blocks; the offline joint path against the
plant's own dynamics; convergence on the noiseless scenario 0; the singularity stop; the
configuration and the command line."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable
from robot_models import random_state, robot_scenario

from ffsat_drake import run
from ffsat_drake.baselines import DLS_EPSILON, damped_pseudo_inverse
from ffsat_drake.builders import make_controller, make_robot_plant, trajectory_source
from ffsat_drake.config import (
    ConfigError,
    GjmRmrc,
    GjmTranspose,
    JointPd,
    load_scenarios,
    validate,
    with_changes,
)
from ffsat_drake.control import SingularityError
from ffsat_drake.plant import base_velocity_indices, joint_position_indices
from ffsat_drake.simulation import simulate

LAWS = ["gjm_rmrc", "gjm_transpose", "joint_pd"]


def _numpy_terms(plant, x, desired_row):
    """e, ė, J* and q̇_r of the paper's task at x, from Drake's kinematics and numpy algebra."""
    context = plant.CreateDefaultContext()
    plant.SetPositionsAndVelocities(context, x)
    frame, W = plant.GetFrameByName("end_effector"), plant.world_frame()
    J = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, frame, np.zeros(3), W, W
    )
    M = plant.CalcMassMatrix(context)
    B, b = plant.MakeActuationMatrix(), base_velocity_indices(plant)
    J_star = J @ B - J[:, b] @ np.linalg.solve(M[np.ix_(b, b)], M[b] @ B)
    v = x[plant.num_positions() :]
    e = frame.CalcPoseInWorld(context).translation() - desired_row[:3]
    e_dot = J @ v - desired_row[3:6]
    return e, e_dot, J_star, B.T @ v


def _held(controller, x, desired_row) -> list[np.ndarray]:
    """The four held groups [u, [e; ė], cond, σ_min] of one control update at (x, desired)."""
    context = controller.CreateDefaultContext()
    controller.GetInputPort("estimated_state").FixValue(context, x)
    controller.GetInputPort("desired_trajectory").FixValue(context, desired_row)
    state = controller.EvalUniquePeriodicDiscreteUpdate(context)
    return [state.get_vector(i).CopyToVector() for i in range(4)]


def _tick(controller, x, desired_row) -> np.ndarray:
    """The torque of one control update at the inputs (x, desired)."""
    return _held(controller, x, desired_row)[0]


@pytest.mark.parametrize("law", LAWS)
def test_torque_matches_numpy_formula(law, paper):
    scenario = validate(with_changes(dataclasses.replace(paper[0], duration=5.0), law=law))
    controller = make_controller(scenario)
    plant = make_robot_plant(scenario)
    desired = trajectory_source(scenario).evaluate(np.array([2.0]))[0]
    c = scenario.controller
    rng = np.random.default_rng(151)
    for _ in range(10):
        x = random_state(plant, rng)
        e, e_dot, J_star, qd_r = _numpy_terms(plant, x, desired)
        if law == "gjm_rmrc":
            assert np.linalg.svd(J_star, compute_uv=False)[-1] > DLS_EPSILON  # the plain J*⁺
            qd_d = np.linalg.pinv(J_star) @ (desired[3:6] - c.k * e)
            expected = c.kv * (qd_d - qd_r)
        elif law == "gjm_transpose":
            expected = -J_star.T @ (c.kp * e + c.kd * e_dot) - c.kv * qd_r
        else:
            path = controller._path  # the controller's own q_d(t), read at t = 0
            expected = c.kp * (path.value(0.0)[:, 0] - x[joint_position_indices(plant)]) + c.kd * (
                path.derivative(1).value(0.0)[:, 0] - qd_r
            )
        u, error, cond, sigma_min = _held(controller, x, desired)  # read at t = 0
        assert np.abs(u - expected).max() <= 1e-10 * np.abs(expected).max()
        # The other held parts, from the same compiled tick: [e; ė] and J*'s σ (numpy's SVD).
        s = np.linalg.svd(J_star, compute_uv=False)
        assert np.abs(error - np.concatenate([e, e_dot])).max() <= 1e-12 * (1 + np.abs(e_dot).max())
        assert sigma_min[0] == pytest.approx(s[-1], rel=1e-12)
        assert cond[0] == pytest.approx(s[0] / s[-1], rel=1e-12)


def test_joint_pd_reads_its_path_and_rate_at_the_tick_time(paper):
    """At a tick at time t the joint PD reads q_d and q̇_d at min(t, end) exactly as Drake's
    path and its derivative give them (between breaks, on a break, at and past the end): the
    torque against the formula with path.value(t) and path.derivative(1).value(t)."""
    scenario = validate(with_changes(dataclasses.replace(paper[0], duration=2.0), law="joint_pd"))
    controller = make_controller(scenario)
    plant = make_robot_plant(scenario)
    desired = trajectory_source(scenario).evaluate(np.array([0.0]))[0]
    path, c = controller._path, scenario.controller
    breaks = path.get_segment_times()
    x = random_state(plant, np.random.default_rng(7))
    _, _, _, qd_r = _numpy_terms(plant, x, desired)
    q_r = x[joint_position_indices(plant)]
    for t in (0.37, breaks[3], path.end_time(), path.end_time() + 0.5):
        context = controller.CreateDefaultContext()
        context.SetTime(t)
        controller.GetInputPort("estimated_state").FixValue(context, x)
        controller.GetInputPort("desired_trajectory").FixValue(context, desired)
        u = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).CopyToVector()
        s = min(t, path.end_time())
        expected = c.kp * (path.value(s)[:, 0] - q_r) + c.kd * (
            path.derivative(1).value(s)[:, 0] - qd_r
        )
        assert np.abs(u - expected).max() <= 1e-12 * np.abs(expected).max(), t
    assert path.end_time() == pytest.approx(2.0)


@pytest.mark.parametrize("law", ["gjm_rmrc", "gjm_transpose"])
def test_non_finite_torque_stops_the_tick(law, paper):
    """A NaN in the desired trajectory (the state is checked before) reaches u through e: the
    compiled tick reports it and the update raises, naming the torque."""
    scenario = validate(with_changes(dataclasses.replace(paper[0], duration=1.0), law=law))
    controller = make_controller(scenario)
    plant = make_robot_plant(scenario)
    x = plant.GetPositionsAndVelocities(plant.CreateDefaultContext())
    desired = trajectory_source(scenario).evaluate(np.array([0.0]))[0]
    desired[0] = np.nan
    with pytest.raises(SingularityError, match=r"non-finite torque \[nan"):
        _tick(controller, x, desired)


def test_damped_pseudo_inverse():
    """Plain pseudo-inverse above ε; below, Jᵀ(JJᵀ + λ²I)⁻¹ with the stated λ² (numpy)."""
    J = np.diag([1.0, 0.5, 0.2])
    assert np.allclose(damped_pseudo_inverse(J, 0.2), np.linalg.inv(J), rtol=0, atol=1e-15)
    J = np.diag([1.0, 0.5, 0.01])
    damping = 0.05**2 * (1 - (0.01 / DLS_EPSILON) ** 2)
    expected = np.diag([1.0 / (1.0 + damping), 0.5 / (0.25 + damping), 0.01 / (1e-4 + damping)])
    assert np.allclose(damped_pseudo_inverse(J, 0.01), expected, rtol=1e-14, atol=0)


@pytest.mark.slow
@pytest.mark.parametrize("law", LAWS)
def test_each_law_converges_on_scenario_0(law, paper):
    """Noiseless, 8 s: the 0.11 m initial offset falls below 5 % of itself (the baselines track
    a moving point with a lag: their steady error is ~1e-4 m, not the paper law's 1e-7)."""
    scenario = validate(with_changes(dataclasses.replace(paper[0], duration=8.0), law=law))
    results = simulate(scenario)
    e = np.linalg.norm(results["e"], axis=1)
    assert e[0] > 0.1
    assert e[-1] < 0.05 * e[0]
    assert np.max(e[results["t"] >= 6.0]) < 0.05 * e[0]
    assert np.abs(results["momentum"] - results["momentum"][0]).max() < 1e-9


@pytest.mark.slow
def test_resolved_joint_path_puts_the_end_effector_on_the_circle(paper):
    """The offline path is consistent with the plant's zero-momentum dynamics: a stiff joint PD
    on it (Drake's forward dynamics, base free) brings the end effector onto the desired circle
    at the path's rate: at 6 s, |e| ≈ 0.11 e^(-2·6) ≈ 7e-7 m plus the PD's lag. (kd·T/I stays
    below 1 for the lightest joint, I ≈ m l²/3 = 0.33 kg m²: the 1 ms sampled loop is stable.)"""
    controller = JointPd(kp=2000.0, kd=200.0, path_gain=2.0)
    scenario = validate(dataclasses.replace(paper[0], duration=6.0, controller=controller))
    results = simulate(scenario)
    t, e = results["t"], np.linalg.norm(results["e"], axis=1)
    for time in (1.0, 2.0):  # the resolved path's error decays as e(0) e^(-2t) (2 % + the lag)
        k = np.argmin(np.abs(t - time))
        assert e[k] == pytest.approx(e[0] * np.exp(-2.0 * t[k]), rel=0.02, abs=3e-5)
    assert e[-1] < 5e-5  # the stiff PD's lag behind the moving joint path: 2.3e-5 m measured


@pytest.mark.parametrize("law", LAWS)
def test_singularity_stops_each_law(law, paper):
    """σ_min(J*) of the paper's start is 0.167 (logged by every run): a guard above it stops the
    run at once, naming σ_min(J*)."""
    scenario = with_changes(dataclasses.replace(paper[0], duration=0.1), law=law)
    controller = dataclasses.replace(scenario.controller, min_singular_value=0.5)
    scenario = validate(dataclasses.replace(scenario, controller=controller))
    with pytest.raises(SingularityError, match=r"sigma_min\(J\*\) = 0\.16"):
        simulate(scenario)


def test_control_ticks_are_counted(paper):
    scenario = validate(with_changes(dataclasses.replace(paper[0], duration=0.05), law="gjm_rmrc"))
    results = simulate(scenario)
    import json

    timing = json.loads(str(results["meta"]))["controller"]
    assert timing["evaluations"] == 51  # t = 0 (initialization), then every 1 ms to 50 ms
    assert timing["seconds"] > 0


def test_yaml_tags_and_bad_values(tmp_path):
    path = tmp_path / "laws.yaml"
    path.write_text(
        "scenario_0:\n  controller: !GjmRmrc {k: 2.0}\n"
        "scenario_4:\n  controller: !GjmTranspose {kp: 300}\n"
        "scenario_7:\n  controller: !JointPd {path_step: 0.005}\n",
        encoding="utf-8",
    )
    scenarios = load_scenarios(path)
    assert scenarios[0].controller == GjmRmrc(k=2.0)
    assert scenarios[4].controller == GjmTranspose(kp=300.0)
    assert scenarios[7].controller == JointPd(path_step=0.005)
    path.write_text("scenario_0:\n  controller: !GjmRmrc {k: -1}\n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"controller.k = -1.*> 0"):
        load_scenarios(path)


def test_run_law_option(tmp_path, capsys):
    code = run.main(["--law", "joint_pd", "--scenarios", "0", "--duration", "0.2",
                     "--out", str(tmp_path / "out")])  # fmt: skip
    assert code == 0
    assert "steady RMS" in capsys.readouterr().out
    code = run.main(["--law", "gjm_transpose", "--controller", "continuous", "--out",
                     str(tmp_path / "bad")])  # fmt: skip
    err = capsys.readouterr().err.strip()
    assert code == 2 and len(err.splitlines()) == 1 and "only the io_decoupling law" in err
    assert not (tmp_path / "bad").exists()


#: Gains for the 7-joint arm: its 0.001 kg m² wrist needs kd·T/I < 2 at T = 1 ms, so the paper
#: robot's defaults (kv = 50 N m s/rad ...) would make its sampled loop unstable.
LIGHT_WRIST_GAINS = {
    "gjm_rmrc": GjmRmrc(k=1.0, kv=0.2),
    "gjm_transpose": GjmTranspose(kp=2.0, kd=0.5, kv=0.05),
    "joint_pd": JointPd(kp=1.0, kd=0.2),
}


@pytest.mark.parametrize("law", LAWS)
def test_baselines_run_a_pose_task(law, planar_4r_file):
    """The 7-joint arm's pose task (m = 6, n = 7): each law runs 0.5 s with gains its light wrist
    allows (not tuned: a slow joint servo lags at first); torques finite and sized n, the
    error bounded (a sampled loop made unstable by too high a gain grows it by decades)."""
    scenario = robot_scenario("redundant_7dof", planar_4r_file)
    scenario = dataclasses.replace(scenario, duration=0.5, controller=LIGHT_WRIST_GAINS[law])
    results = simulate(validate(scenario))
    assert results["u"].shape[1] == 7 and np.isfinite(results["u"]).all()
    e = np.linalg.norm(results["e"][:, :3], axis=1)
    assert e.max() <= 1.5 * e[0]


def test_the_servo_check_refuses_gains_the_robot_cannot_take(paper, planar_4r_file):
    """``simulation.check_scenario`` refuses the paper robot's default gains on the 7-joint arm
    (its lightest joint mode with the base free is ~0.001 kg m²: a rate gain d needs
    d·T/I < 2, the Euler step of I q̈ = -d q̇) and accepts the light-wrist gains, which run
    (test_baselines_run_a_pose_task), and the defaults on the paper's robot. Simulated without
    the check (and with a 1000 N m limit, so that it saturates instead of crawling), the refused
    joint PD reaches the limit and hundreds of rad/s within 6 ticks (the model's spectral radius
    is ~50 per tick); the light gains stay below 1 N m and 1 rad/s."""
    from ffsat_drake.config import ConfigError
    from ffsat_drake.simulation import check_scenario

    arm = robot_scenario("redundant_7dof", planar_4r_file)
    for law, defaults in (("gjm_rmrc", GjmRmrc()), ("gjm_transpose", GjmTranspose()),
                          ("joint_pd", JointPd())):  # fmt: skip
        with pytest.raises(ConfigError, match="makes the sampled joint loop unstable") as info:
            check_scenario(dataclasses.replace(arm, controller=defaults))
        assert "\n" not in str(info.value) and "0.00097 kg m²" in str(info.value)
        check_scenario(dataclasses.replace(arm, controller=LIGHT_WRIST_GAINS[law]))
        check_scenario(dataclasses.replace(paper[0], controller=defaults))
    peaks = {}
    for kd, controller in ((50.0, JointPd()), (0.2, LIGHT_WRIST_GAINS["joint_pd"])):
        changes = {"duration": 6e-3, "log_period": 1e-3, "torque_limit": 1e3}  # saturates
        r = simulate(validate(dataclasses.replace(arm, controller=controller, **changes)))
        peaks[kd] = (np.abs(r["u"]).max(), np.abs(r["v"]).max())
    assert peaks[50.0][0] == pytest.approx(1e3) and peaks[50.0][1] > 100.0  # rad/s, in 6 ticks
    assert peaks[0.2][0] < 1.0 and peaks[0.2][1] < 1.0, peaks
