"""Any free-floating robot: every shipped model (the paper's 3R, the dual-arm satellite, the
7-joint arm with a pose task) and one model written only here (4 joints, one prismatic, n > m)
pass the checks the paper's robot passes, each against something independent of the controller:

- the noiseless continuous-mode error against the closed form of ë + Kd ė + Kp e = 0;
- Ḡ against a central difference of the plant's own forward dynamics (Drake's articulated-body
  accelerations of the end-effector frames, not the controller's M⁻¹), and ÿ = v_cmd;
- momentum and centre of mass conserved;
- for n > m, the null-space torque leaves ÿ unchanged;
- bad robot input refused with one line before anything is simulated.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from robot_models import ROBOTS, SHIPPED, random_state, robot_scenario

from ffsat_drake import run
from ffsat_drake.builders import make_controller, make_robot_plant, trajectory_source
from ffsat_drake.config import (
    CircleTrajectory,
    ConfigError,
    EndEffector,
    Scenario,
    load_scenarios,
)
from ffsat_drake.plant import ModelError, joint_names
from ffsat_drake.simulation import check_scenario, simulate
from ffsat_drake.tasks import num_outputs


def _continuous(scenario: Scenario, **changes) -> Scenario:
    controller = dataclasses.replace(scenario.controller, mode="continuous", **changes)
    return dataclasses.replace(scenario, controller=controller)


# ---------------------------------------------------------------------------------------------
# The robots load, and --robot selects them.


def test_shipped_robots_run_table_1(planar_4r_file):
    paper = load_scenarios()
    for name in SHIPPED:
        scenarios = load_scenarios(robot=name)
        assert sorted(scenarios) == list(range(9))
        for i, s in scenarios.items():
            assert s.noise == paper[i].noise and s.seed == paper[i].seed  # Table 1 as it is
            check_scenario(s)  # loads, free-floating, reachable, enough joints
    assert load_scenarios(robot="paper") == paper


@pytest.mark.parametrize(
    ("name", "n", "m"),
    [
        ("paper", 3, 3),
        ("dual_arm", 6, 6),
        ("redundant_7dof", 7, 6),
        ("planar_4r", 4, 3),
        ("paper_wheels", 6, 6),  # 3 joints and 3 wheels; the end effector and the base
    ],
)
def test_sizes(name, n, m, planar_4r_file):
    s = robot_scenario(name, planar_4r_file)
    plant = make_robot_plant(s)
    assert plant.num_actuators() == n and len(joint_names(plant)) == n
    assert num_outputs(s.tasks()) == m


# ---------------------------------------------------------------------------------------------
# Ḡ and the law against the plant's forward dynamics.


def _task_accelerations(plant, context, tasks) -> np.ndarray:
    """ÿ stacked over the tasks from Drake's forward dynamics at the fixed actuation."""
    out = []
    for task in tasks:
        A = plant.GetFrameByName(task.frame).CalcSpatialAccelerationInWorld(context)
        if task.kind != "orientation":
            out.append(A.translational())
        if task.kind != "position":
            out.append(A.rotational())
    return np.concatenate(out)


@pytest.mark.parametrize("name", ROBOTS)
def test_gbar_and_law_against_forward_dynamics(name, planar_4r_file):
    scenario = _continuous(robot_scenario(name, planar_4r_file))
    controller = make_controller(scenario)
    plant = make_robot_plant(scenario)  # the simulated model: not the controller's
    context = plant.CreateDefaultContext()
    tasks = scenario.tasks()
    m, n = num_outputs(tasks), plant.num_actuators()
    desired = trajectory_source(scenario).evaluate(np.array([3.0]))[0]
    rng = np.random.default_rng(14)
    Kp, Kd = controller.kp, controller.kd
    for _ in range(5):
        x = random_state(plant, rng)
        law = controller.calc_law(x, desired)
        plant.SetPositionsAndVelocities(context, x)

        def accel(u):
            plant.get_actuation_input_port().FixValue(context, u)
            return _task_accelerations(plant, context, tasks)

        h = 1.0  # ÿ is affine in u: a central difference is exact but for rounding
        G_fd = np.column_stack(
            [(accel(h * np.eye(n)[j]) - accel(-h * np.eye(n)[j])) / (2 * h) for j in range(n)]
        )
        assert law["G"].shape == (m, n)
        scale = np.abs(G_fd).max()
        np.testing.assert_allclose(law["G"], G_fd, rtol=0, atol=1e-10 * scale)
        # The law's torque gives ÿ = ÿ_d - Kd ė - Kp e (eqs. 38-39).
        ydd_d = np.concatenate([desired[i : i + 3] for i in _rows(tasks)])
        v_cmd = ydd_d - Kd @ law["e_dot"] - Kp @ law["e"]
        ydd = accel(law["u"])
        np.testing.assert_allclose(ydd, v_cmd, rtol=0, atol=1e-9 * max(1.0, np.abs(v_cmd).max()))
        # σ_min and cond from an SVD of the finite-difference Ḡ.
        sigma = np.linalg.svd(G_fd, compute_uv=False)
        assert law["sigma_min"] == pytest.approx(sigma[-1], rel=1e-8)
        assert law["cond"] == pytest.approx(sigma[0] / sigma[-1], rel=1e-8)


def _rows(tasks):
    """Where each 3 outputs' ÿ_d is in the desired vector: p̈_d after (p_d, ṗ_d); α_d after
    (R_d, ω_d) in an orientation block (a pose task's after its position's 9)."""
    rows, start = [], 0
    for task in tasks:
        if task.kind != "orientation":
            rows.append(start + 6)
        if task.kind != "position":
            rows.append(start + (9 if task.kind == "pose" else 0) + 12)
        start += {"position": 9, "pose": 24, "orientation": 15}[task.kind]
    return rows


@pytest.mark.parametrize("name", ["redundant_7dof", "planar_4r"])
def test_null_space_torque_leaves_the_task_unchanged(name, planar_4r_file):
    """n > m: the null-space torque (damping, or the base-rate term) changes u but not ÿ."""
    scenario = _continuous(robot_scenario(name, planar_4r_file))
    plant = make_robot_plant(scenario)
    context = plant.CreateDefaultContext()
    tasks = scenario.robot.tasks()
    desired = trajectory_source(scenario).evaluate(np.array([1.0]))[0]
    variants = [
        {"null_space_gain": 0.0},
        {"null_space_gain": 5.0},
        {"null_space": "base_rate", "null_space_gain": 2.0},
    ]
    controllers = [make_controller(_continuous(scenario, **v)) for v in variants]
    rng = np.random.default_rng(15)
    for _ in range(5):
        x = random_state(plant, rng)
        plant.SetPositionsAndVelocities(context, x)
        torques, accelerations = [], []
        for controller in controllers:
            u = controller.calc_law(x, desired)["u"]
            plant.get_actuation_input_port().FixValue(context, u)
            torques.append(u)
            accelerations.append(_task_accelerations(plant, context, tasks))
        scale = max(1.0, np.abs(accelerations[0]).max())
        for u, ydd in zip(torques[1:], accelerations[1:], strict=True):
            assert np.abs(u - torques[0]).max() > 1e-3  # the null-space term is there
            np.testing.assert_allclose(ydd, accelerations[0], rtol=0, atol=1e-10 * scale)


# ---------------------------------------------------------------------------------------------
# Closed loop: the closed form, and conservation.


def _closed_form(kp: float, kd: float, e0: np.ndarray, edot0: np.ndarray, t: np.ndarray):
    """e(t) of ë + kd ė + kp e = 0 for scalar gains with distinct real roots (10, 50)."""
    l1, l2 = np.roots([1.0, kd, kp])
    c1 = (edot0 - l2 * e0) / (l1 - l2)
    c2 = (l1 * e0 - edot0) / (l1 - l2)
    return np.outer(np.exp(l1 * t), c1) + np.outer(np.exp(l2 * t), c2)


@pytest.mark.slow
@pytest.mark.parametrize("name", ROBOTS)
def test_noiseless_error_follows_the_closed_form(name, planar_4r_file):
    """Continuous mode, no noise, 20 s: every position component within 1e-6 m of the closed
    form; momentum and COM conserved to 1e-8."""
    scenario = _continuous(dataclasses.replace(robot_scenario(name, planar_4r_file), duration=20.0))
    kp, kd = float(scenario.controller.kp), float(scenario.controller.kd)
    r = simulate(scenario)
    columns = [i for i, n in enumerate(r["task_names"]) if n.rsplit("/", 1)[1] in "xyz"]
    e, e_dot = r["e"][:, columns], r["e_dot"][:, columns]
    assert np.linalg.norm(e[0]) > 0.02  # a real transient
    exact = _closed_form(kp, kd, e[0], e_dot[0], r["t"])
    assert np.abs(e - exact).max() <= 1e-6
    assert np.abs(r["momentum"] - r["momentum"][0]).max() <= 1e-8
    assert np.abs(r["com"] - r["com"][0]).max() <= 1e-8
    assert r["cond_G"].max() < scenario.controller.max_condition_number


@pytest.mark.slow
@pytest.mark.parametrize("name", ["dual_arm", "redundant_7dof"])
def test_noisy_run_conserves_and_logs_every_joint(name, planar_4r_file):
    """Scenario 6 (large state and torque noise), 2 s: the noise reaches every joint within
    Table 1's bounds, and momentum and COM stay conserved."""
    scenario = dataclasses.replace(robot_scenario(name, planar_4r_file, 6), duration=2.0)
    r = simulate(scenario)
    n = len(r["joint_names"])
    assert r["noise_q"].shape[1] == r["noise_v"].shape[1] == r["noise_u"].shape[1] == n
    for key, bound in (("noise_q", 1e-2), ("noise_v", 1e-3), ("noise_u", 1e-2)):
        assert np.abs(r[key]).max() <= bound
        assert np.abs(r[key]).max() > 0.9 * bound  # every joint gets its noise
        assert (np.abs(r[key]).max(axis=0) > 0.5 * bound).all()
    assert np.abs(r["momentum"] - r["momentum"][0]).max() <= 1e-8
    assert np.abs(r["com"] - r["com"][0]).max() <= 1e-8


# ---------------------------------------------------------------------------------------------
# Results, figures, CLI.


def test_dual_arm_run_writes_per_end_effector_results(tmp_path, capsys):
    out = tmp_path / "out"
    assert run.main(["--robot", "dual_arm", "--scenarios", "0", "--duration", "0.2",
                     "--jobs", "1", "--out", str(out)]) == 0  # fmt: skip
    with np.load(out / "scenario_0.npz") as r:
        assert r["e"].shape[1] == r["y"].shape[1] == r["y_d"].shape[1] == 6
        assert list(r["task_names"][:2]) == ["left_tool/x", "left_tool/y"]
        assert r["task_names"][3] == "right_tool/x"
        assert r["q"].shape[1] == 7 + 6 and r["u"].shape[1] == 6
    for frame in ("left_tool", "right_tool"):
        assert (out / f"fig_errors_scenario_0_{frame}.png").stat().st_size > 10_000
    assert (out / "fig_xy_trajectory.png").is_file()


def _write(tmp_path, text: str):
    path = tmp_path / "robot.yaml"
    path.write_text(text, encoding="utf-8")
    return path


FIXED_BASE_URDF = """<?xml version="1.0"?>
<robot name="fixed">
  <link name="world"/>
  <link name="base"><inertial><mass value="10"/><inertia ixx="1" iyy="1" izz="1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="weld" type="fixed"><parent link="world"/><child link="base"/></joint>
</robot>
"""  # noqa: E501


@pytest.mark.parametrize(
    ("robot", "message"),
    [
        ("{end_effectors: [{frame: gripper}]}", "has no frame 'gripper'"),
        ("{base_body: link2}", "base_body = 'link2' is not the model's one free body"),
        ("{model_file: fixed.urdf, end_effectors: [{frame: base}]}", "no free body"),
        ("{end_effectors: [{frame: end_effector, task: pose}]}",
         "the task needs 6 outputs, the robot has 3 actuated joints"),
        ("{initial_joint_positions: {elbow: 0.3}}", "names 'elbow', not a joint of the model"),
        ("{end_effectors: [{frame: end_effector, trajectory: {center: [9, 0, 0]}}]}",
         "beyond its reach"),
        ("{initial_joint_positions: [0.6, -1.0, -0.3]}", "by joint name now"),
        ("{end_effectors: [{frame: end_effector, task: orientation}]}", "'position', 'pose'"),
        ("{end_effectors: []}", "at least 1"),
        ("{model_file: robot.obj}", "expected .sdf or .urdf"),
    ],
)  # fmt: skip
def test_bad_robot_is_one_line_and_exit_2(robot, message, tmp_path, capsys):
    (tmp_path / "fixed.urdf").write_text(FIXED_BASE_URDF, encoding="utf-8")
    (tmp_path / "robot.obj").write_text("", encoding="utf-8")
    config = _write(tmp_path, f"scenario_0: {{robot: {robot}}}\n")
    out = tmp_path / "out"
    code = run.main(["--config", str(config), "--scenarios", "0", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err
    assert message in err
    assert not out.exists()  # refused before anything was simulated


def test_gains_are_sized_by_the_task(tmp_path):
    """The dual arm has m = 6 outputs: a list of 6 gains is a diagonal, a list of 3 is refused."""
    ok = _write(tmp_path, "scenario_0: {controller: !IoDecoupling {kp: [10, 10, 10, 20, 20, 20]}}")
    s = load_scenarios(ok, robot="dual_arm")[0]
    np.testing.assert_array_equal(make_controller(s).kp, np.diag([10.0] * 3 + [20.0] * 3))
    bad = _write(tmp_path, "scenario_0: {controller: !IoDecoupling {kp: [10, 10, 10]}}")
    with pytest.raises(ConfigError, match="a list of 6 positive numbers"):
        load_scenarios(bad, robot="dual_arm")


def test_a_new_model_file_starts_its_joints_at_zero(tmp_path, planar_4r_file):
    """A robot entry with its own model_file does not inherit the paper's joint angles; an
    end effector entry's missing fields take the defaults."""
    text = (
        f"scenario_0:\n  robot:\n    model_file: {planar_4r_file}\n    base_body: body\n"
        "    end_effectors: [{frame: tip, trajectory: {center: [1.0, 0.2, 0.0], radius: 0.1}}]\n"
    )
    s = load_scenarios(_write(tmp_path, text))[0]
    assert s.robot.initial_joint_positions == {}
    assert s.robot.end_effectors == [
        EndEffector(frame="tip", trajectory=CircleTrajectory(center=[1.0, 0.2, 0.0], radius=0.1))
    ]
    with pytest.raises(ConfigError, match=r"robot.end_effectors\[0\].fram"):
        load_scenarios(_write(tmp_path, "scenario_0: {robot: {end_effectors: [{fram: x}]}}"))


def test_an_unknown_joint_is_a_model_error(planar_4r_file):
    s = robot_scenario("planar_4r", planar_4r_file)
    s = dataclasses.replace(
        s, robot=dataclasses.replace(s.robot, initial_joint_positions={"j9": 1})
    )
    with pytest.raises(ModelError, match="'j9'"):
        check_scenario(s)


def test_dual_arm_animation_draws_every_body_and_path(tmp_path):
    """The 3D view of a robot with two end effectors: every body recorded, both desired paths
    drawn, the camera framed on all of it."""
    from test_animation import _commands

    from ffsat_drake import animation

    scenario = dataclasses.replace(load_scenarios(robot="dual_arm")[0], duration=0.3)
    path = animation.record_animation(scenario, tmp_path / "dual.html")
    commands = _commands(path.read_text(encoding="utf-8"))
    [recording] = [c for c in commands if c["type"] == "set_animation"]
    clips = {a["path"].rsplit("/", 1)[-1] for a in recording["animations"]}
    arms = [f"{side}_link{i}" for side in ("left", "right") for i in (1, 2, 3)]
    assert {"base", *arms} <= clips, sorted(clips)
    paths = {c.get("path") for c in commands}
    assert {animation.DESIRED_PATH, f"{animation.DESIRED_PATH}_1"} <= paths
    framed = animation.framing_points(scenario)
    for circle in animation.desired_paths(scenario):  # both circles inside the framing
        assert np.isin(circle.T, framed).all(axis=1).all()


def test_sweep_runs_a_shipped_robot(tmp_path, capsys):
    from ffsat_drake import sweep

    out = tmp_path / "campaign"
    args = ["--robot", "dual_arm", "--scenarios", "0", "4", "--seeds", "2", "--duration", "0.2",
            "--jobs", "1", "--out", str(out), "--no-figures"]  # fmt: skip
    assert sweep.main(args) == 0, capsys.readouterr().err
    import csv

    with open(out / "campaign.csv", newline="", encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 4 and all(r["status"] == "ok" for r in rows)
    assert all(float(r["rms_e"]) > 0 for r in rows)
