"""Scenarios: the paper's Table 1 as loaded, the defaults, user override files, every
configuration error (message names the file, key and value), and the plain-data round trips
the runner relies on (JSON metadata, --resume, worker processes)."""

import dataclasses
import json
import math
import pickle
import textwrap

import numpy as np
import pytest
from pydrake.systems.analysis import SimulatorConfig

from ffsat_drake import scenarios as S
from ffsat_drake.scenarios import (
    CircleTrajectory,
    ConfigError,
    Scenario,
    dump_scenarios,
    gain_matrix,
    load_scenarios,
    scenario_from_dict,
    scenario_to_dict,
    select,
    validate,
)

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


@pytest.fixture(scope="module")
def paper():
    return load_scenarios()


def write(tmp_path, text, name="user.yaml"):
    path = tmp_path / name
    path.write_text(textwrap.dedent(text))
    return path


def test_paper_scenarios_match_table_1(paper):
    assert list(paper) == list(range(9))  # ordered by id
    table = {i: (s.delta_q, s.delta_v, s.delta_u) for i, s in paper.items()}
    assert table == TABLE_1  # exact: 1.0e-4 in the YAML is the double 1e-4
    assert {i: s.id for i, s in paper.items()} == {i: i for i in range(9)}
    assert {i: s.seed for i, s in paper.items()} == {i: 1000 + i for i in range(9)}
    assert all(s.description for s in paper.values())


def test_paper_scenarios_take_the_defaults(paper):
    default = Scenario()
    for s in paper.values():
        # Only the Table 1 columns, the seed, the id and the label differ from the defaults.
        same = dataclasses.replace(
            s, id=0, seed=default.seed, description="", delta_q=0.0, delta_v=0.0, delta_u=0.0
        )
        assert same == default


def test_defaults():
    s = Scenario()
    assert (s.duration, s.controller, s.control_period, s.noise_period, s.log_period) == (
        100.0,
        "sampled",
        1e-3,
        1e-3,
        1e-2,
    )
    np.testing.assert_array_equal(gain_matrix(s.kp), 10.0 * np.eye(3))  # section 7
    np.testing.assert_array_equal(gain_matrix(s.kd), 50.0 * np.eye(3))
    assert s.initial_joint_positions == [0.6, -1.0, -0.3]
    assert s.trajectory == CircleTrajectory(radius=0.5, omega=0.03 * math.pi, center=[2.3, 0.1, 0])
    assert (s.steady_fraction, s.max_condition_number, s.model_file) == (0.6, 1e4, "")
    c = s.simulator_config
    assert (c.integration_scheme, c.accuracy, c.max_step_size) == ("runge_kutta3", 1e-8, 2e-3)
    assert c.use_error_control and not c.publish_every_time_step
    assert (c.target_realtime_rate, c.start_time) == (0.0, 0.0)
    # Mutable defaults are not shared.
    t = Scenario()
    t.initial_joint_positions[0] = 9.0
    t.trajectory.center[0] = 9.0
    t.simulator_config.accuracy = 1.0
    assert Scenario() == s
    assert validate(s) is s


def test_user_file_extends_and_overrides(tmp_path, paper):
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "my.sdf").write_text("<sdf/>")
    path = write(
        tmp_path,
        """\
        defaults:
          duration: 20.0
          simulator_config:
            accuracy: 1.0e-6
        scenario_3:
          delta_u: 5.0e-2
          duration: 30
        scenario_9:
          description: stiffer gains
          delta_q: 1e-3
          kp: [20, 20, 30]
          kd: [[50, 1, 0], [1, 50, 0], [0, 0, 60]]
          trajectory:
            radius: 0.25
          model_file: models/my.sdf
        scenario_10:
          seed: 77
        """,
    )
    loaded = load_scenarios(path)
    assert list(loaded) == list(range(11))
    # A paper id starts from the paper's scenario: only the given fields change.
    s3 = loaded[3]
    assert (s3.delta_q, s3.delta_v, s3.delta_u, s3.seed) == (1e-4, 1e-5, 5e-2, 1003)
    assert s3.duration == 30.0 and isinstance(s3.duration, float)  # the entry beats defaults
    assert s3.description == paper[3].description
    # defaults apply to every scenario, the paper's included, field by field.
    for s in loaded.values():
        assert s.simulator_config.accuracy == 1e-6
        assert s.simulator_config.max_step_size == 2e-3
        assert s.duration == (30.0 if s.id == 3 else 20.0)
    assert (loaded[4].delta_q, loaded[4].delta_u) == (1e-2, 0.0)
    # A new id starts from the dataclass defaults, seed 1000 + id unless given.
    s9 = loaded[9]
    assert (s9.delta_q, s9.delta_v, s9.delta_u, s9.seed) == (1e-3, 0.0, 0.0, 1009)
    np.testing.assert_array_equal(gain_matrix(s9.kp), np.diag([20.0, 20.0, 30.0]))
    np.testing.assert_array_equal(
        gain_matrix(s9.kd), [[50.0, 1.0, 0.0], [1.0, 50.0, 0.0], [0.0, 0.0, 60.0]]
    )
    assert s9.trajectory == CircleTrajectory(radius=0.25)  # omega and center kept
    assert s9.model_file == str((tmp_path / "models" / "my.sdf").resolve())  # relative to file
    assert loaded[10].seed == 77 and loaded[10].delta_u == 0.0
    # The paper's scenarios are untouched by loading a user file.
    assert load_scenarios() == paper


def test_gain_forms():
    np.testing.assert_array_equal(gain_matrix(4), 4.0 * np.eye(3))
    np.testing.assert_array_equal(gain_matrix([1, 2, 3]), np.diag([1.0, 2.0, 3.0]))
    K = [[2.0, 0.5, 0.0], [0.5, 2.0, 0.0], [0.0, 0.0, 1.0]]
    np.testing.assert_array_equal(gain_matrix(K), K)
    # Python overrides are normalised to the loaded representation.
    s = dataclasses.replace(Scenario(), kp=[1, 2, 3], kd=7, duration=5)
    assert s.kp.dtype == float and s.kp.shape == (3,) and s.kd.shape == ()
    assert s.duration == 5.0 and isinstance(s.duration, float)
    assert validate(s) is s


def test_yaml_anchors_and_merge_keys(tmp_path):
    path = write(
        tmp_path,
        """\
        _noisy: &noisy
          delta_q: 1.0e-3
          delta_v: 1.0e-4
        scenario_20:
          <<: *noisy
          delta_v: 2.0e-4
        """,
    )
    s = load_scenarios(path)[20]
    assert (s.delta_q, s.delta_v) == (1e-3, 2e-4)


def test_empty_user_file_changes_nothing(tmp_path, paper):
    assert load_scenarios(write(tmp_path, "")) == paper
    assert load_scenarios(write(tmp_path, "scenario_2:\n", "b.yaml")) == paper


def test_plain_data_round_trips(paper, tmp_path):
    s = dataclasses.replace(
        paper[6],
        kp=np.array([[3.0, 1.0, 0.0], [1.0, 3.0, 0.0], [0.0, 0.0, 3.0]]),
        kd=[4.0, 5.0, 6.0],
        controller="continuous",
    )
    data = scenario_to_dict(s)
    text = json.dumps(data)  # plain data only
    assert json.loads(text) == data  # what run.py compares on --resume
    assert data["kp"] == [[3.0, 1.0, 0.0], [1.0, 3.0, 0.0], [0.0, 0.0, 3.0]]
    assert data["simulator_config"]["integration_scheme"] == "runge_kutta3"
    back = scenario_from_dict(json.loads(text))
    assert back == s and scenario_to_dict(back) == data
    assert back != paper[6]
    # Pickle (process pools) and deepcopy keep everything, SimulatorConfig included.
    for copy in (pickle.loads(pickle.dumps(s)), __import__("copy").deepcopy(s)):
        assert copy == s and isinstance(copy.simulator_config, SimulatorConfig)
        assert copy.simulator_config is not s.simulator_config
    # dump_scenarios writes a file load_scenarios reads back to the same scenarios.
    everything = dict(paper) | {6: s, 12: dataclasses.replace(s, id=12)}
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


# (YAML text, key, the value as shown, a piece of what is allowed)
# fmt: off
CONFIG_ERRORS = [
    # unknown keys, at the top of an entry and nested
    ("scenario_1: {delta_qq: 1.0}", "delta_qq", "1.0", "allowed keys"),
    ("scenario_1: {trajectory: {radius_m: 1}}", "trajectory.radius_m", "1", "radius"),
    ("scenario_1: {simulator_config: {acuracy: 1}}", "simulator_config.acuracy", "1",
     "accuracy, use_error_control"),
    # negative amplitudes
    ("scenario_1: {delta_q: -1.0e-4}", "delta_q", "-0.0001", ">= 0 [rad]"),
    ("scenario_1: {delta_v: -1}", "delta_v", "-1.0", ">= 0 [rad/s]"),
    ("scenario_2: {delta_u: -1.0e-3}", "delta_u", "-0.001", ">= 0 [N m]"),
    # non-finite numbers
    ("scenario_1: {delta_q: .nan}", "delta_q", "nan", "finite"),
    ("scenario_1: {delta_u: .inf}", "delta_u", "inf", "finite"),
    ("scenario_1: {duration: .inf}", "duration", "inf", "finite"),
    ("scenario_1: {trajectory: {omega: .nan}}", "trajectory.omega", "nan", "finite"),
    ("scenario_1: {initial_joint_positions: [0, .nan, 0]}", "initial_joint_positions",
     "[0.0, nan, 0.0]", "3 finite"),
    # non-positive periods and duration
    ("scenario_1: {duration: 0}", "duration", "0.0", "> 0 [s]"),
    ("scenario_1: {duration: -5}", "duration", "-5.0", "> 0 [s]"),
    ("scenario_1: {control_period: 0}", "control_period", "0.0", "> 0 [s]"),
    ("scenario_1: {noise_period: -1.0e-3}", "noise_period", "-0.001", "> 0 [s]"),
    ("scenario_1: {log_period: 0.0}", "log_period", "0.0", "> 0 [s]"),
    ("scenario_1: {simulator_config: {max_step_size: 0}}", "simulator_config.max_step_size",
     "0.0", "> 0"),
    ("scenario_1: {simulator_config: {accuracy: -1}}", "simulator_config.accuracy", "-1.0",
     "> 0"),
    # gains: wrong shape, not positive, not symmetric, not positive definite, not numbers
    ("scenario_1: {kp: [1, 2]}", "kp", "[1.0, 2.0]", "list of 3 positive numbers"),
    ("scenario_1: {kp: [[1, 0], [0, 1]]}", "kp", "[[1.0, 0.0], [0.0, 1.0]]", "3x3"),
    ("scenario_1: {kd: -50}", "kd", "-50.0", "positive number"),
    ("scenario_1: {kd: 0}", "kd", "0.0", "positive number"),
    ("scenario_1: {kd: [1, 0, 2]}", "kd", "[1.0, 0.0, 2.0]", "not positive"),
    ("scenario_1: {kp: [[1, 1, 0], [0, 1, 0], [0, 0, 1]]}", "kp", "[[1.0, 1.0, 0.0]",
     "not symmetric"),
    ("scenario_1: {kp: [[1, 2, 0], [2, 1, 0], [0, 0, 1]]}", "kp", "[[1.0, 2.0, 0.0]",
     "not positive definite"),
    ("scenario_1: {kp: [1, .inf, 1]}", "kp", "[1.0, inf, 1.0]", "not finite"),
    ("scenario_1: {kp: stiff}", "kp", "'stiff'", "must be a gain"),
    ("scenario_1: {kp: [[1, 2, 3], [4]]}", "kp", "[[1, 2, 3], [4]]", "must be a gain"),
    # controller mode
    ("scenario_1: {controller: pid}", "controller", "'pid'", "'sampled', 'continuous'"),
    ("scenario_1: {controller: 3}", "controller", "3", "must be a string"),
    # wrong types
    ("scenario_1: {delta_q: small}", "delta_q", "'small'", "must be a number"),
    ("scenario_1: {seed: 1.5}", "seed", "1.5", "must be an integer"),
    ("scenario_1: {seed: -1}", "seed", "-1", "[0, 4294967295]"),
    ("scenario_1: {seed: 4294967296}", "seed", "4294967296", "[0, 4294967295]"),
    ("scenario_1: {trajectory: 3}", "trajectory", "3", "radius, omega, center"),
    ("scenario_1: {initial_joint_positions: 0.5}", "initial_joint_positions", "0.5",
     "a list of numbers"),
    ("scenario_1: {initial_joint_positions: [1, 2]}", "initial_joint_positions",
     "[1.0, 2.0]", "3 finite"),
    # other ranges
    ("scenario_1: {steady_fraction: 1.0}", "steady_fraction", "1.0", "[0, 1)"),
    ("scenario_1: {max_condition_number: 1}", "max_condition_number", "1.0", "> 1"),
    ("scenario_1: {trajectory: {radius: -0.5}}", "trajectory.radius", "-0.5", ">= 0 [m]"),
    ("scenario_1: {trajectory: {center: [1, 2]}}", "trajectory.center", "[1.0, 2.0]", "3"),
    ("scenario_1: {model_file: nowhere.sdf}", "model_file", "nowhere.sdf", "existing"),
    ("scenario_1: {simulator_config: {integration_scheme: rk99}}",
     "simulator_config.integration_scheme", "'rk99'", "runge_kutta3"),
    ("scenario_1: {simulator_config: {start_time: 1}}", "simulator_config.start_time", "1.0",
     "must be 0"),
    ("scenario_1: {simulator_config: {use_error_control: maybe}}",
     "simulator_config.use_error_control", "'maybe'", "true or false"),
    # ids: mismatched, in defaults
    ("scenario_1: {id: 2}", "id", "2", "does not match the key 'scenario_1'"),
    ("defaults: {id: 2}", "id", "2", "cannot be set in 'defaults'"),
]
# fmt: on


@pytest.mark.parametrize("text, key, shown, allowed", CONFIG_ERRORS)
def test_config_errors_name_key_and_value(tmp_path, text, key, shown, allowed):
    error = load_error(tmp_path, text)
    message = str(error)
    assert key in message and shown in message and allowed in message, message
    assert error.key == key and error.entry == text.split(":")[0]


def test_bad_defaults_are_reported_as_defaults(tmp_path):
    error = load_error(tmp_path, "defaults: {delta_u: -1.0}\nscenario_9: {}")
    assert ", defaults: delta_u = -1.0" in str(error) and error.entry == "defaults"


def test_new_scenario_error_names_its_entry(tmp_path):
    error = load_error(tmp_path, "scenario_42: {log_period: 0}")
    assert ", scenario_42: log_period = 0.0" in str(error) and error.entry == "scenario_42"


@pytest.mark.parametrize(
    "text, expected",
    [
        ("scenario_1: {delta_q: [1", "is not valid YAML"),
        ("scenario_1:\n  delta_q: 1\n delta_v: 2\n", "is not valid YAML"),
        ("scenario_1: {delta_q: 1}\nscenario_1: {delta_v: 2}\n", "'scenario_1' a second time"),
        ("scenario_1: {delta_q: 1, delta_q: 2}\n", "'delta_q' a second time"),
        ("scenario_1: {delta_q: 1}\nscenario_01: {delta_v: 2}\n", "both define scenario id 1"),
        ("scenario_x: {delta_q: 1}\n", "unknown top-level key 'scenario_x'"),
        ("scenarios:\n  scenario_1: {}\n", "unknown top-level key 'scenarios'"),
        ("- scenario_1\n- scenario_2\n", "the top level is list"),
        ("just text\n", "the top level is str"),
        ("scenario_1: 5\n", "5 is not a mapping of scenario fields"),
        ("defaults: [1, 2]\n", "[1, 2] is not a mapping of scenario fields"),
        ("scenario_1: !Custom {delta_q: 1}\n", "is not valid YAML"),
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


def test_overrides_are_validated_the_same_way(paper):
    # What the CLI does: dataclasses.replace(...) then validate(...).
    cases = [
        (dict(duration=-1.0), "scenario_3: duration = -1.0: must be a finite number > 0 [s]"),
        (dict(duration=math.nan), "duration = nan"),
        (dict(seed=-3), "seed = -3"),
        (dict(seed=2.5), "seed = 2.5"),
        (dict(controller="pid"), "controller = 'pid'"),
        (dict(kp=[1.0, 2.0]), "kp = [1.0, 2.0] has shape (2,)"),
        (dict(id=-1), "id = -1"),
    ]
    for overrides, expected in cases:
        with pytest.raises(ConfigError) as info:
            validate(dataclasses.replace(paper[3], **overrides))
        assert expected in str(info.value), str(info.value)
    ok = dataclasses.replace(paper[3], duration=5, seed=0, controller="continuous")
    assert validate(ok) is ok


def test_scenario_from_dict_errors():
    with pytest.raises(ConfigError, match="unknown key 'colour'"):
        scenario_from_dict({"id": 1, "colour": "red"})
    with pytest.raises(ConfigError, match="id = -2"):
        scenario_from_dict({"id": -2})
    with pytest.raises(ConfigError, match="delta_u = -1.0"):
        scenario_from_dict({"id": 1, "delta_u": -1.0}, file="meta.json")
    assert scenario_from_dict({"id": 5}).seed == 1005


def test_paper_file_is_found_through_models_dir():
    assert S.paper_scenarios_file().name == "paper_scenarios.yaml"
    assert S.paper_scenarios_file().parent == S.models_dir()


def test_module_docstring_example_loads(tmp_path, paper):
    doc = S.__doc__
    example = doc.split("alike)::\n", 1)[1].split("\n\nEvery field", 1)[0]
    loaded = load_scenarios(write(tmp_path, example))
    assert list(loaded) == list(range(10))
    assert loaded[3].delta_u == 0.05 and loaded[3].delta_q == paper[3].delta_q
    assert all(s.duration == 20.0 for s in loaded.values())
    assert loaded[9].seed == 1009 and loaded[9].kp.shape == () and loaded[9].kd.shape == (3,)
