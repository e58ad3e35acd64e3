"""The configuration layer (``ffsat_drake.config``): the paper's Table 1 as loaded, the nested
defaults, user override files (tagged alternatives included), every configuration error (the
message names the file, the entry, the dotted key and the value, and what is allowed; a key of
the old flat format says where it moved), and the plain-data round trips the runner relies on
(JSON metadata, --resume, worker processes, dumped YAML)."""

import copy
import dataclasses
import json
import math
import pickle
import re
import textwrap
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed
from pydrake.systems.analysis import SimulatorConfig

from ffsat_drake import config
from ffsat_drake.config import (
    COMPENSATIONS,
    MOVED_KEYS,
    ROBOTS,
    SEED_BASE,
    BaseNoise,
    CircleTrajectory,
    ConfigError,
    Encoder,
    EndEffector,
    GaussianNoise,
    IoDecoupling,
    Kalman,
    LowPass,
    NoCompensation,
    OrientationTrajectory,
    Robot,
    Scenario,
    UniformNoise,
    compensation_name,
    dump_scenarios,
    load_scenarios,
    scenario_from_dict,
    scenario_to_dict,
    select,
    validate,
    with_changes,
    with_trajectory,
)
from ffsat_drake.config import files as config_files
from ffsat_drake.control import gain_matrix
from ffsat_drake.estimators import DEFAULT_KALMAN_ACCEL_STD, DEFAULT_LOWPASS_CUTOFF
from ffsat_drake.plant import models_dir

# Table 1 of the paper, re-typed from the paper: id -> (delta_0 [rad], delta_1 [rad/s],
# delta_u [N m]), the half-widths of the uniform ranges [-x; x].
TABLE_1 = {
    0: (0.0, 0.0, 0.0),
    1: (1e-4, 1e-5, 0.0),
    2: (1e-4, 1e-5, 1e-3),
    3: (1e-4, 1e-5, 1e-2),
    4: (1e-2, 1e-3, 0.0),
    5: (1e-2, 1e-3, 1e-3),
    6: (1e-2, 1e-3, 1e-2),
    7: (0.0, 0.0, 1e-3),
    8: (0.0, 0.0, 1e-2),
}

# The fields of the old flat Scenario (before the nested configuration).
OLD_FLAT_FIELDS = {
    "id", "description", "delta_q", "delta_v", "delta_u", "seed", "duration", "kp", "kd",
    "controller", "control_period", "noise_period", "log_period", "initial_joint_positions",
    "trajectory", "steady_fraction", "max_condition_number", "compensation", "lowpass_cutoff",
    "kalman_accel_std", "model_file", "simulator_config",
}  # fmt: skip


def write(tmp_path, text, name="user.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_paper_scenarios_match_table_1(paper):
    assert list(paper) == list(range(9))  # ordered by id
    table = {i: (s.noise.delta_q, s.noise.delta_v, s.noise.delta_u) for i, s in paper.items()}
    assert table == TABLE_1  # exact: 1.0e-4 in the YAML is the double 1e-4
    assert {i: s.id for i, s in paper.items()} == {i: i for i in range(9)}
    assert {i: s.seed for i, s in paper.items()} == {i: SEED_BASE + i for i in range(9)}
    assert SEED_BASE == 1000
    assert all(s.description for s in paper.values())


def test_paper_scenarios_take_the_defaults(paper):
    default = Scenario()
    for s in paper.values():
        # Only the Table 1 columns, the seed, the id and the label differ from the defaults.
        assert s != default
        same = replace(s, id=0, seed=default.seed, description="", noise=UniformNoise())
        assert same == default


def test_defaults():
    s = Scenario()
    assert (s.duration, s.log_period, s.steady_fraction) == (100.0, 1e-2, 0.6)
    assert s.noise == UniformNoise(delta_q=0.0, delta_v=0.0, delta_u=0.0, period=1e-3)
    c = s.controller
    assert isinstance(c, IoDecoupling)
    assert (c.mode, c.period, c.max_condition_number) == ("sampled", 1e-3, 1e4)
    assert (c.min_singular_value, c.null_space, c.null_space_gain) == (0.0, "damp_joints", 1.0)
    np.testing.assert_array_equal(gain_matrix(c.kp), 10.0 * np.eye(3))  # section 7
    np.testing.assert_array_equal(gain_matrix(c.kd), 50.0 * np.eye(3))
    assert s.compensation == NoCompensation()
    assert LowPass() == LowPass(cutoff=DEFAULT_LOWPASS_CUTOFF) == LowPass(cutoff=200.0)
    assert Kalman() == Kalman(accel_std=DEFAULT_KALMAN_ACCEL_STD) == Kalman(accel_std=1e-5)
    circle = CircleTrajectory(
        radius=0.5, omega=0.03 * math.pi, center=[2.3, 0.1, 0], normal=[0, 0, 1]
    )
    assert s.robot == Robot(
        model_file="",
        base_body="base",
        initial_joint_positions={"joint1": 0.6, "joint2": -1.0, "joint3": -0.3},
        end_effectors=[
            EndEffector(
                frame="end_effector",
                task="position",
                trajectory=circle,
                orientation=OrientationTrajectory(rate=0.0, axis=[0, 0, 1]),
            )
        ],
    )
    assert s.robot.end_effectors[0].trajectory == circle
    sim = s.simulator_config
    assert (sim.integration_scheme, sim.accuracy, sim.max_step_size) == ("runge_kutta3", 1e-8, 2e-3)
    assert sim.use_error_control and not sim.publish_every_time_step
    assert (sim.target_realtime_rate, sim.start_time) == (0.0, 0.0)
    # Mutable defaults are not shared.
    t = Scenario()
    t.robot.initial_joint_positions["joint1"] = 9.0
    t.robot.end_effectors[0].trajectory.center[0] = 9.0
    t.robot.end_effectors[0].orientation.axis[0] = 9.0
    t.simulator_config.accuracy = 1.0
    t.controller.kp[()] = 9.0
    t.noise.delta_q = 1.0
    assert t != s and Scenario() == s
    assert validate(s) is s
    # with_trajectory replaces one end effector's path, in a new scenario.
    u = with_trajectory(s, CircleTrajectory(radius=0.25))
    assert u.robot.end_effectors == [EndEffector(trajectory=CircleTrajectory(radius=0.25))]
    assert s.robot.end_effectors[0].trajectory == circle and u != s


def test_compensation_names():
    assert set(COMPENSATIONS) == {"none", "lowpass", "kalman"}
    for name, kind in COMPENSATIONS.items():
        assert compensation_name(kind()) == name
    assert compensation_name(LowPass(cutoff=300.0)) == "lowpass"


def test_user_file_extends_and_overrides(tmp_path, paper):
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "my.sdf").write_text("<sdf/>")
    path = write(
        tmp_path,
        """\
        defaults:
          duration: 20.0
          noise: {period: 2.0e-3}
          simulator_config:
            accuracy: 1.0e-6
        scenario_3:
          noise: {delta_u: 5.0e-2}
          duration: 30
        scenario_9:
          description: stiffer gains
          noise:
            delta_q: 1e-3
          controller:
            kp: [20, 20, 30]
            kd: [[50, 1, 0], [1, 50, 0], [0, 0, 60]]
            mode: continuous
          robot:
            model_file: models/my.sdf
            end_effectors:
              - trajectory:
                  radius: 0.25
        scenario_10:
          seed: 77
          robot:
            initial_joint_positions: {joint2: -0.5}
        """,
    )
    loaded = load_scenarios(path)
    assert list(loaded) == list(range(11))
    # A paper id starts from the paper's scenario: only the given fields change.
    s3 = loaded[3]
    assert (s3.noise.delta_q, s3.noise.delta_v, s3.noise.delta_u) == (1e-4, 1e-5, 5e-2)
    assert s3.seed == 1003 and s3.description == paper[3].description
    assert s3.duration == 30.0 and isinstance(s3.duration, float)  # the entry beats defaults
    # defaults apply to every scenario, the paper's included, field by field.
    for s in loaded.values():
        assert s.simulator_config.accuracy == 1e-6
        assert s.simulator_config.max_step_size == 2e-3
        assert s.noise.period == 2e-3
        assert s.duration == (30.0 if s.id == 3 else 20.0)
    assert (loaded[4].noise.delta_q, loaded[4].noise.delta_u) == (1e-2, 0.0)
    # A new id starts from the dataclass defaults, seed 1000 + id unless given.
    s9 = loaded[9]
    assert (s9.noise.delta_q, s9.noise.delta_v, s9.noise.delta_u, s9.seed) == (1e-3, 0.0, 0.0, 1009)
    assert s9.description == "stiffer gains"
    assert s9.controller.mode == "continuous" and s9.controller.period == 1e-3
    np.testing.assert_array_equal(gain_matrix(s9.controller.kp), np.diag([20.0, 20.0, 30.0]))
    np.testing.assert_array_equal(
        gain_matrix(s9.controller.kd), [[50.0, 1.0, 0.0], [1.0, 50.0, 0.0], [0.0, 0.0, 60.0]]
    )
    # A list of end effectors replaces the one before; each starts from the defaults.
    assert s9.robot.end_effectors == [EndEffector(trajectory=CircleTrajectory(radius=0.25))]
    assert s9.robot.end_effectors[0].trajectory.omega == 0.03 * math.pi  # omega, center kept
    # A relative model_file is relative to the YAML file's folder.
    assert s9.robot.model_file == str((tmp_path / "models" / "my.sdf").resolve())
    # Another model's joints start at 0 unless named (not at the paper's angles).
    assert s9.robot.initial_joint_positions == {}
    # A mapping of joint positions replaces the default one whole (joints not named: 0).
    assert loaded[10].robot.initial_joint_positions == {"joint2": -0.5}
    assert loaded[10].seed == 77 and loaded[10].noise.delta_u == 0.0
    assert loaded[10].controller.mode == "sampled"
    # The paper's scenarios are untouched by loading a user file.
    assert load_scenarios() == paper


def test_relative_model_file_in_defaults(tmp_path):
    (tmp_path / "conf").mkdir()
    (tmp_path / "conf" / "arm.sdf").write_text("<sdf/>")
    path = write(tmp_path, "defaults: {robot: {model_file: arm.sdf}}\n", "conf/user.yaml")
    loaded = load_scenarios(path)
    expected = str((tmp_path / "conf" / "arm.sdf").resolve())
    assert {s.robot.model_file for s in loaded.values()} == {expected}


def test_python_overrides_are_normalised():
    controller = replace(IoDecoupling(), kp=[1, 2, 3], kd=7)
    assert controller.kp.dtype == float and controller.kp.shape == (3,)
    assert controller.kd.dtype == float and controller.kd.shape == ()
    s = replace(Scenario(), duration=5, controller=controller, noise=UniformNoise(delta_u=1))
    assert s.duration == 5.0 and isinstance(s.duration, float)
    assert isinstance(s.noise.delta_u, float)
    robot = Robot(initial_joint_positions={"joint1": 1, "joint2": 2, "joint3": 3})
    assert robot.initial_joint_positions == {"joint1": 1.0, "joint2": 2.0, "joint3": 3.0}
    assert all(isinstance(x, float) for x in robot.initial_joint_positions.values())
    circle = CircleTrajectory(center=(1, 2, 3), normal=(0, 1, 0))
    assert circle.center == [1.0, 2.0, 3.0] and circle.normal == [0.0, 1.0, 0.0]
    assert all(isinstance(x, float) for x in circle.center + circle.normal)
    assert validate(s) is s


def test_yaml_anchors_and_merge_keys(tmp_path):
    path = write(
        tmp_path,
        """\
        _noisy: &noisy
          delta_q: 1.0e-3
          delta_v: 1.0e-4
        scenario_20:
          noise:
            <<: *noisy
            delta_v: 2.0e-4
        """,
    )
    s = load_scenarios(path)[20]
    assert (s.noise.delta_q, s.noise.delta_v) == (1e-3, 2e-4)


def test_empty_user_file_changes_nothing(tmp_path, paper):
    assert load_scenarios(write(tmp_path, "")) == paper
    assert load_scenarios(write(tmp_path, "scenario_2:\n", "b.yaml")) == paper
    assert load_scenarios(write(tmp_path, "defaults:\nscenario_2: {}\n", "c.yaml")) == paper


# --- Tagged alternatives --------------------------------------------------------------------


def test_tagged_alternatives_load(tmp_path, paper):
    path = write(
        tmp_path,
        """\
        scenario_1:
          compensation: !LowPass {cutoff: 300}
        scenario_2:
          compensation: !Kalman {}
        scenario_3:
          controller: !IoDecoupling {kp: 20}
        scenario_4:
          compensation: !Kalman {accel_std: 2.0e-5}
          noise: !UniformNoise {delta_u: 0.5}
        scenario_5:
          compensation: !NoCompensation {}
        scenario_6:
          compensation: !LowPass
        """,
    )
    loaded = load_scenarios(path)
    assert loaded[1].compensation == LowPass(cutoff=300.0)
    assert isinstance(loaded[1].compensation.cutoff, float)
    assert loaded[2].compensation == Kalman(accel_std=DEFAULT_KALMAN_ACCEL_STD)
    assert type(loaded[3].controller) is IoDecoupling
    np.testing.assert_array_equal(gain_matrix(loaded[3].controller.kp), 20.0 * np.eye(3))
    assert loaded[3].controller.mode == "sampled"  # the other fields kept
    assert loaded[4].compensation == Kalman(accel_std=2e-5)
    assert loaded[4].noise == replace(paper[4].noise, delta_u=0.5)
    assert loaded[5].compensation == NoCompensation()
    assert loaded[6].compensation == LowPass()
    assert loaded[7] == paper[7]


def test_untagged_mapping_merges_into_the_current_alternative(tmp_path):
    path = write(
        tmp_path,
        """\
        defaults:
          compensation: !LowPass {cutoff: 300}
        scenario_3:
          compensation: {cutoff: 400}
        scenario_4:
          compensation: {}
        scenario_5:
          compensation: !Kalman {}
        scenario_6:
          compensation: !LowPass {}
        """,
    )
    loaded = load_scenarios(path)
    assert loaded[3].compensation == LowPass(cutoff=400.0)
    assert loaded[4].compensation == LowPass(cutoff=300.0)
    assert loaded[5].compensation == Kalman()  # another tag starts from its defaults
    assert loaded[6].compensation == LowPass(cutoff=300.0)  # the same tag merges
    assert all(loaded[i].compensation == LowPass(cutoff=300.0) for i in (0, 1, 2, 7, 8))


def test_untagged_mapping_merges_into_a_base_alternative(tmp_path, monkeypatch):
    # The base scenario (from the paper's file) is already LowPass: an untagged mapping in the
    # user's file changes its fields. (Reached only if the paper's file chose an alternative.)
    base_file = write(tmp_path, "scenario_3: {compensation: !LowPass {cutoff: 300}}\n", "p.yaml")
    monkeypatch.setattr(config_files, "paper_scenarios_file", lambda: base_file)
    user = write(tmp_path, "scenario_3: {compensation: {cutoff: 400}}\n")
    assert load_scenarios(user)[3].compensation == LowPass(cutoff=400.0)


def test_optional_tag_does_not_drop_defaults(tmp_path):
    path = write(
        tmp_path,
        """\
        defaults:
          controller: {mode: continuous}
          noise: {delta_u: 0.5}
        scenario_3:
          controller: !IoDecoupling {kp: 20}
          noise: !UniformNoise {delta_q: 0.25}
        """,
    )
    s3 = load_scenarios(path)[3]
    assert s3.controller.mode == "continuous"
    assert (s3.noise.delta_q, s3.noise.delta_u) == (0.25, 0.5)


@pytest.mark.parametrize(
    "text, key, tag, allowed",
    [
        pytest.param(
            "scenario_1: {compensation: !Lowpass {cutoff: 300}}",
            "compensation",
            "!Lowpass",
            "!NoCompensation, !LowPass, !Kalman",
        ),
        pytest.param(
            "scenario_1: {controller: !LowPass {cutoff: 300}}",
            "controller",
            "!LowPass",
            "!IoDecoupling",
        ),
        pytest.param("defaults: {noise: !Kalman {}}", "noise", "!Kalman", "!UniformNoise"),
    ],
)
def test_unknown_tag_names_key_and_allowed_tags(tmp_path, text, key, tag, allowed):
    error = load_error(tmp_path, text)
    message = str(error)
    assert f"{key}: unknown tag {tag}; allowed: {allowed}" in message, message
    assert (error.key, error.value, error.entry) == (key, tag, text.split(":")[0])


def test_tag_on_a_scalar_is_an_error(tmp_path):
    error = load_error(tmp_path, "scenario_1: {compensation: !LowPass 300}")
    assert "must be followed by a mapping" in str(error), str(error)


def test_tag_on_a_scalar_names_the_tag(tmp_path):
    error = load_error(tmp_path, "scenario_1: {compensation: !LowPass 300}")
    assert "the tag !LowPass must be followed by a mapping (line 1" in str(error), str(error)


@pytest.mark.parametrize(
    "text",
    [
        "scenario_1: {compensation: {cutoff: 300}}",  # the tag forgotten
        "scenario_1: {compensation: 3}",
        "scenario_1: {compensation: null}",
    ],
)
def test_compensation_errors_name_the_tags(tmp_path, text):
    error = load_error(tmp_path, text)
    assert error.key.startswith("compensation") and error.entry == "scenario_1"
    assert "!LowPass" in str(error) and "!Kalman" in str(error), str(error)


# --- The old flat format ----------------------------------------------------------------------


def test_moved_keys_are_the_old_flat_fields():
    current = {f.name for f in dataclasses.fields(Scenario)}
    # Every old field is either still at the top or listed with its new place; the values of
    # controller and compensation moved (test_moved_values_say_what_to_write).
    assert set(MOVED_KEYS) == OLD_FLAT_FIELDS - current
    assert current & OLD_FLAT_FIELDS == OLD_FLAT_FIELDS - set(MOVED_KEYS)
    assert {"controller", "compensation"} <= current


# old key -> (a value in YAML, the loaded scenario's new place of that value, what it holds
# there[, the value in the hint's new form if it differs])
OLD_VALUES = {
    "delta_q": ("1.0e-3", lambda s: s.noise.delta_q, 1e-3),
    "delta_v": ("1.0e-4", lambda s: s.noise.delta_v, 1e-4),
    "delta_u": ("1", lambda s: s.noise.delta_u, 1.0),
    "noise_period": ("2.0e-3", lambda s: s.noise.period, 2e-3),
    "kp": ("20", lambda s: float(s.controller.kp), 20.0),
    "kd": ("60", lambda s: float(s.controller.kd), 60.0),
    "control_period": ("2.0e-3", lambda s: s.controller.period, 2e-3),
    "max_condition_number": ("500", lambda s: s.controller.max_condition_number, 500.0),
    "lowpass_cutoff": ("300", lambda s: s.compensation, LowPass(cutoff=300.0)),
    "kalman_accel_std": ("2.0e-5", lambda s: s.compensation, Kalman(accel_std=2e-5)),
    "model_file": ("arm.sdf", lambda s: s.robot.model_file, "arm.sdf"),
    "initial_joint_positions": (
        "[0.5, -1.0, -0.2]",
        lambda s: s.robot.initial_joint_positions,
        {"joint1": 0.5, "joint2": -1.0, "joint3": -0.2},
        "{joint1: 0.5, joint2: -1.0, joint3: -0.2}",  # by joint name now
    ),
    "trajectory": (
        "{radius: 0.25}",
        lambda s: s.robot.end_effectors[0].trajectory,
        CircleTrajectory(radius=0.25),
    ),
}
# The placeholder of each hint in MOVED_KEYS: a list, a mapping of joints, a mapping, a value.
HINT_PLACEHOLDER = re.compile(r"\[\.\.\.\]|\{joint1: \.\.\., \.\.\.\}|\{\.\.\.\}|\.\.\.")


@pytest.mark.parametrize("key", sorted(MOVED_KEYS))
def test_old_flat_key_says_where_it_moved(tmp_path, key):
    value = OLD_VALUES[key][0]
    error = load_error(tmp_path, f"scenario_1: {{{key}: {value}}}")
    raw = yaml.safe_load(value)
    expected = f"unknown key {key!r} (value {raw!r}); it moved: write {MOVED_KEYS[key]}"
    assert expected in str(error), str(error)
    assert (error.key, error.value, error.entry) == (key, raw, "scenario_1")
    # Old metadata (a flat dict, e.g. from --resume) is refused the same way.
    with pytest.raises(ConfigError, match=f"it moved: write {MOVED_KEYS[key].split(':')[0]}"):
        scenario_from_dict({"id": 1, key: raw})


@pytest.mark.parametrize(
    "key",
    sorted(MOVED_KEYS),
)
def test_old_flat_key_hint_can_be_followed(tmp_path, key):
    value, new_place, expected, *new_form = OLD_VALUES[key]
    (tmp_path / "arm.sdf").write_text("<sdf/>")
    assert len(HINT_PLACEHOLDER.findall(MOVED_KEYS[key])) == 1, MOVED_KEYS[key]
    hint = HINT_PLACEHOLDER.sub(lambda _: (new_form or [value])[0], MOVED_KEYS[key])
    s = load_scenarios(write(tmp_path, f"scenario_1:\n  {hint}\n"))[1]
    if key == "model_file":
        expected = str((tmp_path / "arm.sdf").resolve())
    assert new_place(s) == expected


@pytest.mark.parametrize(
    "text, key, expected",
    [
        (
            "scenario_1: {controller: sampled}",
            "controller",
            "controller = 'sampled': the mode moved: controller: !IoDecoupling {mode: sampled}",
        ),
        (
            "scenario_1: {controller: continuous}",
            "controller",
            "controller: !IoDecoupling {mode: continuous}",
        ),
        (
            "scenario_1: {compensation: lowpass}",
            "compensation",
            "compensation = 'lowpass': write compensation: !NoCompensation {} (none), "
            "!LowPass {} or !Kalman {}",
        ),
        ("defaults: {compensation: kalman}", "compensation", "!Kalman {}"),
        ("scenario_1: {compensation: none}", "compensation", "!NoCompensation {} (none)"),
    ],
)
def test_moved_values_say_what_to_write(tmp_path, text, key, expected):
    error = load_error(tmp_path, text)
    assert expected in str(error), str(error)
    assert error.key == key and error.entry == text.split(":")[0]
    assert error.value == text.split(": ")[-1].rstrip("}")


# --- Round trips ------------------------------------------------------------------------------


def custom_scenario(base: Scenario, **changes) -> Scenario:
    controller = replace(
        base.controller,
        kp=np.array([[3.0, 1.0, 0.0], [1.0, 3.0, 0.0], [0.0, 0.0, 3.0]]),
        kd=[4.0, 5.0, 6.0],
        mode="continuous",
    )
    # A mapping of joints without joint2, a tilted circle and a turning orientation.
    robot = replace(
        base.robot,
        initial_joint_positions={"joint1": 0.5, "joint3": -0.2},
        end_effectors=[
            EndEffector(
                trajectory=CircleTrajectory(radius=0.3, normal=[0.0, 1.0, 1.0]),
                orientation=OrientationTrajectory(rate=0.1, axis=[1.0, 0.0, 0.0]),
            )
        ],
    )
    return replace(base, controller=controller, robot=robot, **changes)


@pytest.mark.parametrize(
    "compensation", [NoCompensation(), LowPass(cutoff=300.0), Kalman(accel_std=2e-5)]
)
def test_plain_data_round_trips(paper, compensation):
    s = custom_scenario(paper[6], compensation=compensation)
    data = scenario_to_dict(s)
    text = json.dumps(data)  # plain data only
    assert json.loads(text) == data  # what run.py compares on --resume
    assert data["controller"]["kp"] == [[3.0, 1.0, 0.0], [1.0, 3.0, 0.0], [0.0, 0.0, 3.0]]
    assert data["controller"]["kd"] == [4.0, 5.0, 6.0]
    assert data["noise"]["delta_q"] == 1e-2  # what results' meta["scenario"] holds
    assert data["simulator_config"]["integration_scheme"] == "runge_kutta3"
    assert data["robot"]["initial_joint_positions"] == {"joint1": 0.5, "joint3": -0.2}
    assert data["robot"]["end_effectors"][0]["trajectory"]["normal"] == [0.0, 1.0, 1.0]
    assert data["robot"]["end_effectors"][0]["orientation"] == {"rate": 0.1, "axis": [1, 0, 0]}
    # pydrake's raw form: a non-first alternative carries its tag.
    if isinstance(compensation, NoCompensation):
        assert data["compensation"] == {}
    else:
        fields = dataclasses.asdict(compensation)
        assert data["compensation"] == {"_tag": f"!{type(compensation).__name__}", **fields}
    back = scenario_from_dict(json.loads(text))
    assert back == s and scenario_to_dict(back) == data
    assert type(back.compensation) is type(compensation)
    assert back != paper[6]


def _every_shipped_scenario():
    from ffsat_drake.campaigns.plan import load_campaign, plan

    top = Path(__file__).parents[1]
    for robot in ROBOTS:
        yield from load_scenarios(None, robot=robot).values()
    for path in ("examples/own_robot/own_robot.yaml", "studies/disturbances/scenarios.yaml"):
        yield from load_scenarios(top / path).values()
    for path in sorted(top.glob("studies/**/*.yaml")):
        if path.name != "scenarios.yaml":
            yield from (run.scenario for run in plan(load_campaign(path)))


def test_plain_data_is_drakes_yaml_form(paper):
    """scenario_to_dict walks the types itself (planning is fast): it gives exactly pydrake's
    typed YAML round trip, on every scenario the project ships or plans and on every
    alternative of every part."""
    from pydrake.common.yaml import yaml_dump_typed, yaml_load_data

    extra = [custom_scenario(paper[6], compensation=c) for c in (LowPass(), Kalman())]
    extra += [replace(paper[4], joint_sensor=Encoder(), base_sensor=BaseNoise(attitude=1e-5))]
    extra += [replace(paper[4], joint_sensor=GaussianNoise(sigma_q=1e-3))]
    count = 0
    for s in [*_every_shipped_scenario(), *extra]:
        assert scenario_to_dict(s) == yaml_load_data(yaml_dump_typed(s))
        count += 1
    assert count > 2000


@pytest.mark.parametrize("compensation", [NoCompensation(), LowPass(cutoff=300.0)])
def test_pickle_and_deepcopy(paper, compensation):
    # Pickle (process pools) and deepcopy keep everything, SimulatorConfig included.
    s = custom_scenario(paper[6], compensation=compensation)
    for c in (pickle.loads(pickle.dumps(s)), copy.deepcopy(s)):
        assert c == s and isinstance(c.simulator_config, SimulatorConfig)
        assert c.simulator_config is not s.simulator_config
        assert c.compensation == compensation and c.controller.kp.shape == (3, 3)
        assert scenario_to_dict(c) == scenario_to_dict(s)
    assert pickle.loads(pickle.dumps(s)) != paper[6]


def test_dump_scenarios_round_trip(paper, tmp_path):
    s = custom_scenario(paper[6])
    everything = dict(paper) | {6: s, 12: replace(s, id=12)}
    text = dump_scenarios(everything)
    path = tmp_path / "dump.yaml"
    path.write_text(text)
    # dump_scenarios writes a file load_scenarios reads back to the same scenarios.
    assert load_scenarios(path) == everything


def dumped_alternatives(paper):
    s = custom_scenario(paper[6], compensation=LowPass(cutoff=300.0))
    return dict(paper) | {6: s, 12: replace(s, id=12, compensation=Kalman(accel_std=2e-5))}


def test_dump_scenarios_is_drakes_yaml(paper):
    everything = {i: s for i, s in dumped_alternatives(paper).items() if i in (0, 6, 12)}
    text = dump_scenarios(everything)
    # Drake's dump of each scenario under its key, in the order given (ids 6 before 12).
    expected = "".join(
        yaml_dump_typed(s, child_name=f"scenario_{i}") for i, s in everything.items()
    )
    assert text == expected
    assert dump_scenarios(everything.values()) == text  # a mapping or an iterable
    assert text.startswith("scenario_0:\n")
    assert text.index("\nscenario_6:\n") < text.index("\nscenario_12:\n")
    assert "compensation: !LowPass" in text and "compensation: !Kalman" in text
    # Drake's own loader reads every entry back, equal (with maps not merged into the
    # defaults, as load_scenarios reads them: a mapping of joints is given whole).
    for i, s in everything.items():
        back = yaml_load_typed(
            schema=Scenario, data=text, child_name=f"scenario_{i}", retain_map_defaults=False
        )
        assert back == s and type(back.compensation) is type(s.compensation)


def test_dump_scenarios_round_trip_with_alternatives(paper, tmp_path):
    everything = dumped_alternatives(paper)
    path = tmp_path / "dump.yaml"
    path.write_text(dump_scenarios(everything))
    assert load_scenarios(path) == everything


def test_select(paper):
    assert [s.id for s in select(paper, [3, 0, 8])] == [3, 0, 8]
    assert [s.id for s in select(paper)] == list(range(9))
    with pytest.raises(ConfigError) as info:
        select(paper, [1, 12])
    assert "id 12" in str(info.value) and "0, 1, 2, 3, 4, 5, 6, 7, 8" in str(info.value)
    assert (info.value.key, info.value.value) == ("id", 12)
    with pytest.raises(ConfigError, match="id 2 is selected twice"):
        select(paper, [2, 2])
    with pytest.raises(ConfigError, match="id '3'"):
        select(paper, ["3"])


def test_with_changes(paper):
    s = paper[3]
    t = with_changes(
        s, seed=5, duration=7, mode="continuous", compensation="lowpass", kp=[20, 20, 30], kd=60,
        noise_scale=2.0,
    )  # fmt: skip
    assert (t.seed, t.duration, t.controller.mode) == (5, 7.0, "continuous")
    assert t.compensation == LowPass()
    np.testing.assert_array_equal(t.controller.kp, [20.0, 20.0, 30.0])
    assert t.controller.kd.shape == () and float(t.controller.kd) == 60.0
    assert (t.noise.delta_q, t.noise.delta_v, t.noise.delta_u) == (2e-4, 2e-5, 2e-2)
    assert t.noise.period == s.noise.period and t.description == s.description
    assert validate(t) is t
    assert s == paper[3] and s.compensation == NoCompensation()  # the original is unchanged
    assert with_changes(s) == s
    # An alternative the scenario already has keeps its settings; another starts afresh.
    lowpass = replace(s, compensation=LowPass(cutoff=300.0))
    assert with_changes(lowpass, compensation="lowpass").compensation == LowPass(cutoff=300.0)
    assert with_changes(lowpass, compensation="kalman").compensation == Kalman()
    assert with_changes(lowpass, compensation="none").compensation == NoCompensation()
    # Not validated: validate reports a bad override, naming the key.
    with pytest.raises(ConfigError) as info:
        validate(with_changes(s, compensation="bogus"))
    assert info.value.key == "compensation" and "'bogus'" in str(info.value)
    with pytest.raises(ConfigError, match=r"controller\.mode = 'pid'"):
        validate(with_changes(s, mode="pid"))


# --- Configuration errors -------------------------------------------------------------------


def load_error(tmp_path, text) -> ConfigError:
    path = write(tmp_path, text)
    with pytest.raises(ConfigError) as info:
        load_scenarios(path)
    error = info.value
    assert str(path) in str(error) and error.file == str(path)
    # Never a raw traceback from yaml/Drake internals: no chained exception is shown.
    assert error.__cause__ is None and (error.__context__ is None or error.__suppress_context__)
    return error


# (YAML text, dotted key, the value as shown, a piece of what is allowed)
# fmt: off
CONFIG_ERRORS = [
    # unknown keys, at the top of an entry and nested
    ("scenario_1: {delta_qq: 1.0}", "delta_qq", "1.0", "allowed keys: id, description, seed"),
    ("scenario_1: {noise: {delta_qq: 1.0}}", "noise.delta_qq", "1.0",
     "allowed keys: delta_q, delta_v, delta_u, period"),
    ("scenario_1: {robot: {end_effectors: [{trajectory: {radius_m: 1}}]}}",
     "robot.end_effectors[0].trajectory.radius_m", "1", "allowed keys: radius, omega, center"),
    ("scenario_1: {robot: {end_effectors: [{frame: tool, tsk: pose}]}}",
     "robot.end_effectors[0].tsk", "pose", "allowed keys: frame, task, trajectory, orientation"),
    ("scenario_1: {controller: {gain: 1}}", "controller.gain", "1", "kp, kd, ki, mode"),
    ("scenario_1: {robot: {model: a.sdf}}", "robot.model", "a.sdf", "model_file"),
    ("scenario_1: {simulator_config: {acuracy: 1}}", "simulator_config.acuracy", "1",
     "accuracy, use_error_control"),
    # negative amplitudes
    ("scenario_1: {noise: {delta_q: -1.0e-4}}", "noise.delta_q", "-0.0001", ">= 0 [rad]"),
    ("scenario_1: {noise: {delta_v: -1}}", "noise.delta_v", "-1.0", ">= 0 [rad/s]"),
    ("scenario_2: {noise: {delta_u: -1.0e-3}}", "noise.delta_u", "-0.001", ">= 0 [N m]"),
    # non-finite numbers
    ("scenario_1: {noise: {delta_q: .nan}}", "noise.delta_q", "nan", "finite"),
    ("scenario_1: {noise: {delta_u: .inf}}", "noise.delta_u", "inf", "finite"),
    ("scenario_1: {duration: .inf}", "duration", "inf", "finite"),
    ("scenario_1: {robot: {end_effectors: [{trajectory: {omega: .nan}}]}}",
     "robot.end_effectors[0].trajectory.omega", "nan", "finite"),
    ("scenario_1: {robot: {initial_joint_positions: {joint1: 0, joint2: .nan}}}",
     "robot.initial_joint_positions.joint2", "nan", "a finite number [rad]"),
    # non-positive periods and duration
    ("scenario_1: {duration: 0}", "duration", "0.0", "> 0 [s]"),
    ("scenario_1: {duration: -5}", "duration", "-5.0", "> 0 [s]"),
    ("scenario_1: {controller: {period: 0}}", "controller.period", "0.0", "> 0 [s]"),
    ("scenario_1: {noise: {period: 0}}", "noise.period", "0.0", "> 0 [s]"),
    ("scenario_1: {noise: {period: -1.0e-3}}", "noise.period", "-0.001", "> 0 [s]"),
    ("scenario_1: {log_period: 0.0}", "log_period", "0.0", "> 0 [s]"),
    ("scenario_1: {simulator_config: {max_step_size: 0}}", "simulator_config.max_step_size",
     "0.0", "> 0"),
    ("scenario_1: {simulator_config: {accuracy: 0}}", "simulator_config.accuracy", "0.0",
     "> 0"),
    ("scenario_1: {simulator_config: {accuracy: -1}}", "simulator_config.accuracy", "-1.0",
     "> 0"),
    ("scenario_1: {simulator_config: {target_realtime_rate: -1}}",
     "simulator_config.target_realtime_rate", "-1.0", ">= 0"),
    # gains: wrong shape, not positive, not symmetric, not positive definite, not numbers
    ("scenario_1: {controller: {kp: [1, 2]}}", "controller.kp", "[1.0, 2.0]",
     "list of 3 positive numbers"),
    ("scenario_1: {controller: {kp: [[1, 0], [0, 1]]}}", "controller.kp",
     "[[1.0, 0.0], [0.0, 1.0]]", "3x3"),
    ("scenario_1: {controller: {kd: -50}}", "controller.kd", "-50.0", "positive number"),
    ("scenario_1: {controller: {kd: 0}}", "controller.kd", "0.0", "positive number"),
    ("scenario_1: {controller: {kd: [1, 0, 2]}}", "controller.kd", "[1.0, 0.0, 2.0]",
     "not positive"),
    ("scenario_1: {controller: {kp: [[1, 1, 0], [0, 1, 0], [0, 0, 1]]}}", "controller.kp",
     "[[1.0, 1.0, 0.0]", "not symmetric"),
    ("scenario_1: {controller: {kp: [[1, 2, 0], [2, 1, 0], [0, 0, 1]]}}", "controller.kp",
     "[[1.0, 2.0, 0.0]", "not positive definite"),
    ("scenario_1: {controller: {kp: [1, .inf, 1]}}", "controller.kp", "[1.0, inf, 1.0]",
     "not finite"),
    ("scenario_1: {controller: {kp: stiff}}", "controller.kp", "'stiff'", "must be a gain"),
    ("scenario_1: {controller: {kp: true}}", "controller.kp", "True", "must be a gain"),
    ("scenario_1: {controller: {kp: [[1, 2, 3], [4]]}}", "controller.kp", "[[1, 2, 3], [4]]",
     "must be a gain"),
    # controller mode
    ("scenario_1: {controller: {mode: pid}}", "controller.mode", "'pid'",
     "'continuous', 'sampled'"),
    ("scenario_1: {controller: {mode: 3}}", "controller.mode", "3", "must be a string"),
    ("scenario_1: {controller: 3}", "controller", "3", "kp, kd, ki, mode, period"),
    # the controller's condition-number limit
    ("scenario_1: {controller: {max_condition_number: 1}}", "controller.max_condition_number",
     "1.0", "> 1"),
    ("scenario_1: {controller: {min_singular_value: -1}}", "controller.min_singular_value",
     "-1.0", ">= 0"),
    ("scenario_1: {controller: {null_space: pinv}}", "controller.null_space", "'pinv'",
     "'damp_joints', 'base_rate'"),
    # wrong types
    ("scenario_1: {noise: {delta_q: small}}", "noise.delta_q", "'small'", "must be a number"),
    ("scenario_1: {noise: 1.0e-3}", "noise", "0.001", "delta_q, delta_v, delta_u, period"),
    ("scenario_1: {description: 5}", "description", "5", "must be a string"),
    ("scenario_1: {seed: 1.5}", "seed", "1.5", "must be an integer"),
    ("scenario_1: {seed: -1}", "seed", "-1", "[0, 4294967295]"),
    ("scenario_1: {seed: 4294967296}", "seed", "4294967296", "[0, 4294967295]"),
    ("scenario_1: {robot: {end_effectors: [{trajectory: 3}]}}",
     "robot.end_effectors[0].trajectory", "3", "radius, omega, center, normal"),
    ("scenario_1: {robot: 3}", "robot", "3",
     "model_file, base_body, initial_joint_positions, end_effectors"),
    ("scenario_1: {robot: {end_effectors: 3}}", "robot.end_effectors", "3",
     "a list of mappings of frame, task, trajectory, orientation"),
    ("scenario_1: {robot: {end_effectors: [3]}}", "robot.end_effectors[0]", "3",
     "a mapping of frame, task, trajectory, orientation"),
    ("scenario_1: {robot: {end_effectors: []}}", "robot.end_effectors", "[]",
     "a list of at least 1 mapping(s)"),
    ("scenario_1: {robot: {end_effectors: [{task: joint}]}}", "robot.end_effectors[0].task",
     "'joint'", "'position', 'pose'"),
    # initial joint positions: by joint name (the old list form says so)
    ("scenario_1: {robot: {initial_joint_positions: 0.5}}", "robot.initial_joint_positions",
     "0.5", "must be a mapping of joint names to numbers"),
    ("scenario_1: {robot: {initial_joint_positions: [0, a, 0]}}",
     "robot.initial_joint_positions", "[0, 'a', 0]", "given by joint name now"),
    ("scenario_1: {robot: {initial_joint_positions: [0.5, -1.0, -0.2]}}",
     "robot.initial_joint_positions", "[0.5, -1.0, -0.2]",
     "given by joint name now: write initial_joint_positions: {joint1: 0.6, joint2: -1.0, "
     "joint3: -0.3}; joints not named start at 0"),
    # other ranges
    ("scenario_1: {steady_fraction: 1.0}", "steady_fraction", "1.0", "[0, 1)"),
    ("scenario_1: {steady_fraction: -0.1}", "steady_fraction", "-0.1", "[0, 1)"),
    ("scenario_1: {robot: {end_effectors: [{trajectory: {radius: -0.5}}]}}",
     "robot.end_effectors[0].trajectory.radius", "-0.5", ">= 0 [m]"),
    ("scenario_1: {robot: {end_effectors: [{trajectory: {center: [1, 2]}}]}}",
     "robot.end_effectors[0].trajectory.center", "[1.0, 2.0]", "3 finite numbers [m]"),
    ("scenario_1: {robot: {end_effectors: [{trajectory: {normal: [0, 0, 0]}}]}}",
     "robot.end_effectors[0].trajectory.normal", "[0.0, 0.0, 0.0]", "not be the zero vector"),
    ("scenario_1: {robot: {end_effectors: [{orientation: {axis: [0, 0, 0]}}]}}",
     "robot.end_effectors[0].orientation.axis", "[0.0, 0.0, 0.0]", "not be the zero vector"),
    ("scenario_1: {robot: {model_file: nowhere.sdf}}", "robot.model_file", "nowhere.sdf",
     "existing"),
    ("scenario_1: {simulator_config: {integration_scheme: rk99}}",
     "simulator_config.integration_scheme", "'rk99'", "runge_kutta3"),
    ("scenario_1: {simulator_config: {start_time: 1}}", "simulator_config.start_time", "1.0",
     "must be 0"),
    ("scenario_1: {simulator_config: {use_error_control: maybe}}",
     "simulator_config.use_error_control", "'maybe'", "true or false"),
    # ids: mismatched, in defaults
    ("scenario_1: {id: 2}", "id", "2", "does not match the key 'scenario_1'"),
    ("scenario_1: {id: true}", "id", "True", "does not match the key 'scenario_1'"),
    ("defaults: {id: 2}", "id", "2", "cannot be set in 'defaults'"),
]
# The same, inside a tagged alternative (need the tags to load).
TAGGED_CONFIG_ERRORS = [
    ("scenario_1: {compensation: !LowPass {cutoff: 0}}", "compensation.cutoff", "0.0",
     "> 0 [rad/s]"),
    ("scenario_1: {compensation: !LowPass {cutoff: 0.1}}", "compensation.cutoff", "0.1",
     "unstable"),
    ("scenario_1: {compensation: !LowPass {cutoff: fast}}", "compensation.cutoff", "'fast'",
     "must be a number"),
    ("scenario_1: {compensation: !LowPass {cutof: 300}}", "compensation.cutof", "300",
     "allowed keys: cutoff"),
    ("scenario_1: {compensation: !Kalman {accel_std: 0}}", "compensation.accel_std", "0.0",
     "> 0 [rad/s²]"),
    ("scenario_1: {compensation: !Kalman {accel_std: -1.0e-5}}", "compensation.accel_std",
     "-1e-05", "> 0"),
    ("scenario_1: {controller: !IoDecoupling {kp: -1}}", "controller.kp", "-1.0",
     "positive number"),
]
# fmt: on


@pytest.mark.parametrize(
    "text, key, shown, allowed",
    CONFIG_ERRORS + TAGGED_CONFIG_ERRORS,
)
def test_config_errors_name_key_and_value(tmp_path, text, key, shown, allowed):
    error = load_error(tmp_path, text)
    message = str(error)
    assert key in message and shown in message and allowed in message, message
    assert error.key == key and error.entry == text.split(":")[0]


def with_value(key: str, value, base: Scenario | None = None) -> Scenario:
    """``base`` (default: ``Scenario()``) with the field at the dotted ``key`` (a list item as
    ``name[i]``) set to ``value``, as Python code would (``dataclasses.replace`` on each part
    down to it; ``config.with_trajectory`` for an end effector's path)."""
    s = Scenario() if base is None else base
    head, _, sub = key.partition(".")
    match = re.fullmatch(r"(\w+)\[(\d+)\]", head)
    if match is not None:  # a list item: a copy of the list with that item replaced
        name, index = match.group(1), int(match.group(2))
        items = list(getattr(s, name))
        items[index] = with_value(sub, value, items[index]) if sub else value
        return replace(s, **{name: items})
    if not sub:
        return replace(s, **{head: value})
    if head == "robot" and re.fullmatch(r"end_effectors\[(\d+)\]\.trajectory", sub):
        return with_trajectory(s, value, index=int(sub.split("[")[1].split("]")[0]))
    part = getattr(s, head)
    if isinstance(part, SimulatorConfig):
        fields = {f.name: getattr(part, f.name) for f in SimulatorConfig.__fields__}
        return replace(s, **{head: SimulatorConfig(**(fields | {sub: value}))})
    return replace(s, **{head: with_value(sub, value, part)})


# What is out of range for each declared bound (types.py's field metadata).
BAD_FOR_BOUND = {"": math.nan, "> 0": 0.0, ">= 0": -1.0, "> 1": 1.0, "[0, 1)": 1.0}


def bounded_fields():
    """(dotted key, the scenario with that field out of its declared bound, the bad value) for
    every float field of the Scenario and its parts (each compensation alternative included)."""
    parts = [
        ("", Scenario),
        ("noise", UniformNoise),
        ("controller", IoDecoupling),
        ("robot.end_effectors[0].trajectory", CircleTrajectory),
        ("robot.end_effectors[0].orientation", OrientationTrajectory),
        ("robot.end_effectors[0]", EndEffector),
        ("robot", Robot),
        ("compensation", LowPass),
        ("compensation", Kalman),
    ]
    cases = []
    for prefix, kind in parts:
        for f in dataclasses.fields(kind):
            if f.type is not float:
                continue
            bad = BAD_FOR_BOUND[f.metadata["bound"]]
            if not prefix:
                scenario = replace(Scenario(), **{f.name: bad})
            else:
                scenario = with_value(prefix, replace(kind(), **{f.name: bad}))
            key = f"{prefix}.{f.name}" if prefix else f.name
            cases.append(pytest.param(key, scenario, bad, id=key))
    return cases


def test_every_part_has_bounded_fields():
    keys = {case.values[0] for case in bounded_fields()}
    assert keys >= {
        "duration", "log_period", "steady_fraction", "noise.delta_q", "noise.delta_v",
        "noise.delta_u", "noise.period", "controller.period", "controller.max_condition_number",
        "controller.min_singular_value", "controller.null_space_gain",
        "robot.end_effectors[0].trajectory.radius",
        "robot.end_effectors[0].trajectory.omega", "robot.end_effectors[0].orientation.rate",
        "compensation.cutoff", "compensation.accel_std",
    }  # fmt: skip


@pytest.mark.parametrize("key, scenario, bad", bounded_fields())
def test_validation_is_driven_by_the_declared_bounds(key, scenario, bad):
    with pytest.raises(ConfigError) as info:
        validate(scenario, file="f.yaml", entry="scenario_0")
    error = info.value
    assert error.key == key and repr(error.value) == repr(bad)
    assert str(error).startswith(f"f.yaml, scenario_0: {key} = {bad!r}: must be "), str(error)
    assert (error.file, error.entry) == ("f.yaml", "scenario_0")


SPD_NOT = [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]

# (dotted key, a bad value, a piece of what is allowed)
PYTHON_ERRORS = [
    ("noise.delta_q", -1e-4, ">= 0 [rad]"),
    ("noise.delta_u", "big", ">= 0 [N m]"),
    ("noise.period", 0.0, "> 0 [s]"),
    ("controller.period", -1e-3, "> 0 [s]"),
    ("controller.kp", SPD_NOT, "not positive definite"),
    ("controller.kd", [1.0, 2.0], "has shape (2,)"),
    ("controller.mode", "discrete", "one of 'continuous', 'sampled'"),
    ("controller", "sampled", "must be !IoDecoupling"),  # the old flat value
    ("compensation", "lowpass", "!NoCompensation or !LowPass or !Kalman"),
    ("seed", -3, "[0, 4294967295]"),
    ("seed", 2**32, "[0, 4294967295]"),
    ("seed", 2.5, "an integer"),
    ("steady_fraction", 1.0, "[0, 1)"),
    ("duration", math.inf, "> 0 [s]"),
    ("simulator_config.accuracy", 0.0, "> 0"),
    ("simulator_config.start_time", 1.0, "must be 0"),
    ("simulator_config.integration_scheme", "rk99", "runge_kutta3"),
    ("robot.end_effectors[0].trajectory.center", [1.0, 2.0], "3 finite numbers [m]"),
    ("robot.end_effectors[0].trajectory.normal", [0.0, 0.0, 0.0], "not be the zero vector"),
    ("robot.end_effectors[0].task", "joint", "one of 'position', 'pose'"),
    ("robot.end_effectors[0]", "tool", "must be a mapping of EndEffector fields"),
    ("robot.end_effectors", [], "a list of at least 1 mapping(s)"),
    ("controller.null_space", "pinv", "one of 'damp_joints', 'base_rate'"),
    ("robot.initial_joint_positions", [0.0, "a", 0.0], "a mapping of joint names to numbers"),
    ("robot.initial_joint_positions", [0.6, -1.0, -0.3], "a mapping of joint names to numbers"),
    ("robot.initial_joint_positions", "abc", "a mapping of joint names to numbers"),
    ("robot.model_file", "nowhere.sdf", "existing file"),
    ("id", -1, "an integer >= 0"),
]


@pytest.mark.parametrize(
    "key, value, allowed",
    [pytest.param(*case, id=f"{case[0]}={case[1]!r}") for case in PYTHON_ERRORS],
)
def test_python_values_are_validated_by_type(key, value, allowed):
    # What the CLI and the workers do: replace(...) (or with_changes) then validate(...).
    with pytest.raises(ConfigError) as info:
        validate(with_value(key, value))
    error = info.value
    message = str(error)
    assert f"{key} = {value!r}" in message and allowed in message, message
    assert error.key == key and error.value == value
    if key != "id":
        assert error.entry == "scenario_0" and message.startswith("scenario_0: ")


def test_lowpass_cutoff_is_checked_against_the_gains():
    lowpass = replace(Scenario(), compensation=LowPass())
    assert validate(lowpass) is lowpass
    with pytest.raises(ConfigError) as info:
        validate(with_value("compensation.cutoff", 0.1, base=lowpass))
    assert (info.value.key, info.value.value) == ("compensation.cutoff", 0.1)
    assert "compensation.cutoff = 0.1: makes the sampled loop" in str(info.value)
    assert "kp = 10.0, kd = 50.0 unstable" in str(info.value)


def test_bad_defaults_are_reported_as_defaults(tmp_path):
    error = load_error(tmp_path, "defaults: {noise: {delta_u: -1.0}}\nscenario_9: {}")
    assert ", defaults: noise.delta_u = -1.0" in str(error) and error.entry == "defaults"
    assert error.key == "noise.delta_u" and error.value == -1.0


def test_new_scenario_error_names_its_entry(tmp_path):
    error = load_error(tmp_path, "scenario_42: {log_period: 0}")
    assert ", scenario_42: log_period = 0.0" in str(error) and error.entry == "scenario_42"


@pytest.mark.parametrize(
    "text, expected",
    [
        ("scenario_1: {noise: {delta_q: [1", "is not valid YAML"),
        ("scenario_1:\n  noise: {delta_q: 1}\n duration: 2\n", "is not valid YAML"),
        ("scenario_1: {seed: 1}\nscenario_1: {seed: 2}\n", "'scenario_1' a second time"),
        ("scenario_1: {noise: {delta_q: 1, delta_q: 2}}\n", "'delta_q' a second time"),
        ("scenario_1: {seed: 1, seed: 2}\n", "'seed' a second time"),
        ("defaults: {duration: 1}\ndefaults: {duration: 2}\n", "'defaults' a second time"),
        (
            "scenario_1: {compensation: !LowPass {cutoff: 300, cutoff: 400}}\n",
            "'cutoff' a second time",
        ),
        ("scenario_1: {seed: 1}\nscenario_01: {seed: 2}\n", "both define scenario id 1"),
        ("scenario_x: {seed: 1}\n", "unknown top-level key 'scenario_x'"),
        ("scenarios:\n  scenario_1: {}\n", "unknown top-level key 'scenarios'"),
        ("- scenario_1\n- scenario_2\n", "the top level is list"),
        ("just text\n", "the top level is str"),
        ("scenario_1: 5\n", "5 is not a mapping of scenario fields"),
        ("defaults: [1, 2]\n", "[1, 2] is not a mapping of scenario fields"),
        ("scenario_1: !Custom {seed: 1}\n", "is not a mapping of scenario fields"),
    ],
)
def test_file_errors(tmp_path, text, expected):
    error = load_error(tmp_path, text)
    assert expected in str(error), str(error)


def test_missing_unreadable_and_folder_files(tmp_path):
    with pytest.raises(ConfigError) as info:
        load_scenarios(tmp_path / "nope.yaml")
    assert "nope.yaml: no such file" in str(info.value)
    with pytest.raises(ConfigError, match="is a folder"):
        load_scenarios(tmp_path)
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"\xff\xfe\x00scenario_1")
    with pytest.raises(ConfigError) as info:
        load_scenarios(binary)
    assert "binary.yaml: cannot read it" in str(info.value)


def test_scenario_from_dict_errors():
    with pytest.raises(ConfigError, match="unknown key 'colour'"):
        scenario_from_dict({"id": 1, "colour": "red"})
    with pytest.raises(ConfigError, match="id = -2"):
        scenario_from_dict({"id": -2})
    with pytest.raises(ConfigError) as info:
        scenario_from_dict({"id": 1, "noise": {"delta_u": -1.0}}, file="meta.json")
    assert str(info.value).startswith("meta.json, scenario_1: noise.delta_u = -1.0")
    with pytest.raises(ConfigError, match="unknown tag !Bogus"):
        scenario_from_dict({"id": 1, "compensation": {"_tag": "!Bogus"}})
    with pytest.raises(ConfigError, match="controller: !IoDecoupling {mode: continuous}"):
        scenario_from_dict({"id": 1, "controller": "continuous"})
    with pytest.raises(ConfigError, match="must be a mapping"):
        scenario_from_dict([("id", 1)])
    assert scenario_from_dict({"id": 5}).seed == 1005
    assert scenario_from_dict({"id": 5}) == Scenario(id=5, seed=1005)
    assert scenario_from_dict({"id": 5, "compensation": {"_tag": "!Kalman"}}).compensation == (
        Kalman()
    )


def test_paper_file_is_found_through_models_dir():
    assert config.paper_scenarios_file().name == "paper_scenarios.yaml"
    assert config.paper_scenarios_file().parent == models_dir()


def docstring_example() -> str:
    doc = config_files.__doc__
    return doc.split("alike)::\n", 1)[1].split("\n\nEvery field", 1)[0]


def test_module_docstring_example_is_the_nested_format():
    example = docstring_example()
    assert "noise: {delta_u: 0.05}" in example and "compensation: !LowPass" in example


def test_module_docstring_example_loads(tmp_path, paper):
    loaded = load_scenarios(write(tmp_path, docstring_example()))
    assert list(loaded) == list(range(10))
    assert loaded[3].noise.delta_u == 0.05 and loaded[3].noise.delta_q == paper[3].noise.delta_q
    assert all(s.duration == 20.0 for s in loaded.values())
    s9 = loaded[9]
    assert s9.seed == 1009 and s9.controller.kp.shape == () and s9.controller.kd.shape == (3,)
    assert s9.compensation == LowPass(cutoff=300.0)
