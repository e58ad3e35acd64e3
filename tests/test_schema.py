"""The one walk over the Scenario type tree (``config.schema``): it visits every field once, and
the readers written on it (the path parser, the validator, the loader) agree on the paths."""

import dataclasses
import math
import re
import typing

import numpy as np
import pytest
from pydrake.systems.analysis import SimulatorConfig

from ffsat_drake.config import (
    ConfigError,
    Encoder,
    GjmRmrc,
    Kalman,
    Scenario,
    get_path,
    path_type,
    scenario_from_dict,
    scenario_to_dict,
    set_path,
    validate,
    with_paths,
)
from ffsat_drake.config.paths import LEAF_TYPES
from ffsat_drake.config.schema import walk, walk_types


def _declared(kind, seen: list) -> None:
    """Every (class, field name) of the tree under ``kind``, found by its own recursion over
    ``dataclasses.fields`` and ``typing.get_args`` (not the walk's)."""
    if kind is SimulatorConfig:
        seen.extend((kind, f.name) for f in SimulatorConfig.__fields__)
        return
    for f in dataclasses.fields(kind):
        seen.append((kind, f.name))
        candidates = [f.type, *typing.get_args(f.type)]
        for child in candidates:
            if child is SimulatorConfig or dataclasses.is_dataclass(child):
                _declared(child, seen)


def test_the_type_walk_visits_every_field_of_the_tree_exactly_once():
    expected: list = []
    _declared(Scenario, expected)
    visited = [(owner, f.name) for _, owner, f in walk_types(Scenario)]
    assert len(visited) == len(set(visited))  # once each
    assert set(visited) == set(expected) and len(visited) == len(expected)
    paths = {path for path, _, _ in walk_types(Scenario)}
    some = ("controller.ki", "joint_sensor.ticks_per_revolution", "simulator_config.accuracy",
            "robot.end_effectors[].trajectory.radius")  # fmt: skip
    assert set(some) <= paths


def _leaves(scenario):
    return [(p, f, v) for p, f, v in walk(scenario) if not f.is_part and f.item is None]


SCENARIOS = {
    "default": Scenario(),
    "alternatives": Scenario(controller=GjmRmrc(), joint_sensor=Encoder(), compensation=Kalman()),
}


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_path_of_the_value_walk_is_read_and_set_by_the_path_parser(name):
    """The walk's paths are config.paths' paths: each leaf reads back its value, and each one a
    value can be parsed to is set by ``set_path`` to that value (the same scenario again)."""
    scenario = SCENARIOS[name]
    leaves = _leaves(scenario)
    assert len(leaves) > 40
    for path, f, value in leaves:
        got = get_path(scenario, path)
        assert np.array_equal(got, value) if f.type is np.ndarray else got == value, path
        if f.type in LEAF_TYPES:
            assert path_type(scenario, path) is f.type
            same = set_path(scenario, path, value.tolist() if f.type is np.ndarray else value)
            assert same == scenario, path


def _bad_value(f):
    """A value each leaf's validator must refuse (None: a field no value of its type breaks)."""
    if f.type is float:
        return math.nan
    if f.type is int:
        return -1
    if f.type is bool:
        return "yes"
    if f.type is str:
        return 7
    return None


def _message_key(path: str) -> str:
    return re.sub(r"\.(\d+)\.", r"[\1].", path)


@pytest.mark.parametrize("name", SCENARIOS)
def test_every_leaf_the_walk_yields_is_validated(name):
    """Each leaf set (in Python, past the path parser's typing) to a value outside its type or
    bound is a ConfigError naming that leaf, as the validator's messages name it."""
    scenario = validate(SCENARIOS[name])
    checked = 0
    for path, f, _ in _leaves(scenario):
        bad = _bad_value(f)
        if bad is None or path in ("id", "seed", "description") or "simulator_config" in path:
            continue  # id and seed: their own tests; simulator_config: pydrake types it
        segments = path.split(".")
        holder = scenario
        for segment in segments[:-1]:
            holder = holder[int(segment)] if segment.isdigit() else getattr(holder, segment)
        changed = set_path(scenario, path, getattr(holder, segments[-1]))  # a copy of the tree
        holder = changed
        for segment in segments[:-1]:
            holder = holder[int(segment)] if segment.isdigit() else getattr(holder, segment)
        setattr(holder, segments[-1], bad)
        with pytest.raises(ConfigError) as info:
            validate(changed)
        assert info.value.key == _message_key(path), path
        checked += 1
    assert checked > 25


@pytest.mark.parametrize("name", SCENARIOS)
def test_the_loader_reads_every_path_the_walk_yields(name):
    """The plain data (the walk over the values) is read back by the strict loader, every leaf
    equal, and a leaf changed in the plain data arrives at the same path."""
    scenario = SCENARIOS[name]
    data = scenario_to_dict(scenario)
    assert scenario_from_dict(data) == scenario
    data["noise"]["delta_v"] = 2e-3
    data["robot"]["end_effectors"][0]["trajectory"]["radius"] = 0.25
    loaded = scenario_from_dict(data)
    assert get_path(loaded, "noise.delta_v") == 2e-3
    assert get_path(loaded, "robot.end_effectors.0.trajectory.radius") == 0.25
    assert loaded == with_paths(
        scenario, {"noise.delta_v": 2e-3, "robot.end_effectors.0.trajectory.radius": 0.25}
    )


# ---------------------------------------------------------------------------------------------
# Validated once, where a scenario is made.


def test_a_scenario_is_validated_once_and_again_only_if_changed(monkeypatch):
    """A loaded scenario is not validated again by simulate; one built or changed in Python
    since is, and a bad field is a ConfigError before anything is built."""
    from ffsat_drake import simulation
    from ffsat_drake.config import is_validated, load_scenarios

    calls = []
    monkeypatch.setattr(simulation, "validate", lambda s: calls.append(s) or validate(s))
    built = []
    monkeypatch.setattr(simulation, "build_diagram", lambda *a, **k: built.append(a) or 1 / 0)
    loaded = load_scenarios()[4]
    assert is_validated(loaded)
    with pytest.raises(ZeroDivisionError):  # reached the build, not validated again
        simulation.simulate(loaded)
    assert calls == [] and len(built) == 1
    loaded.noise.delta_q = 4.0  # changed in place: no longer what passed
    assert not is_validated(loaded)
    with pytest.raises(ConfigError) as info:
        simulation.simulate(loaded)
    assert info.value.key == "noise.delta_q" and len(calls) == 1 and len(built) == 1
    by_hand = dataclasses.replace(Scenario(), duration=0.5)  # a new scenario
    assert not is_validated(by_hand)
    with pytest.raises(ZeroDivisionError):
        simulation.simulate(by_hand)
    assert calls[-1] is by_hand and is_validated(by_hand)


def test_the_plan_validates_each_run_once(monkeypatch):
    from ffsat_drake.campaigns import plan as P

    calls = []
    monkeypatch.setattr(P, "validate", lambda s: calls.append(s) or validate(s))
    campaign = P.Campaign(scenarios=[0, 4], seeds=2, scale_noise=[1.0, 2.0],
                          vary={"measurement_delay": [0, 1]})  # fmt: skip
    runs = P.plan(campaign)
    assert len(runs) == 2 * 2 * 2 * 2 and len(calls) == len(runs)
    assert [id(s) for s in calls] == [id(r.scenario) for r in runs]


# ---------------------------------------------------------------------------------------------
# The campaign file: the same strict check and one yaml_load_typed, bounds from metadata.


def _campaign(tmp_path, text: str):
    from ffsat_drake.config.campaign import load_campaign

    path = tmp_path / "c.yaml"
    path.write_text(text)
    return load_campaign(path)


def test_a_campaign_file_reads_every_field_and_writes_back(tmp_path):
    from ffsat_drake.config.campaign import CAMPAIGN_KEYS, Campaign, campaign_yaml

    assert list(CAMPAIGN_KEYS) == [f.name for f in dataclasses.fields(Campaign)]
    assert _campaign(tmp_path, "") == Campaign()
    (tmp_path / "mine.yaml").write_text("")
    full = Campaign(scenarios=[4, 0], seeds=3, seed=7, scale_noise=[0.5, 2.0], kp=[20.0],
                    kd=[40.0, 60.0], duration=1.5, compensation="lowpass",
                    config=str(tmp_path / "mine.yaml"), robot="dual_arm",
                    laws=["io_decoupling", "joint_pd"],
                    vary={"measurement_delay": [0, 2], "controller.ki": [0.5, [1.0, 2.0, 3.0]],
                          "compensation.cutoff": ["300"], "simulator_config.use_error_control":
                          [True]})  # fmt: skip
    assert _campaign(tmp_path, campaign_yaml(full)) == full
    one = _campaign(tmp_path, "scenarios: 4\nkp: 20\nlaws: joint_pd\nvary: {torque_limit: 2}\n")
    assert one == Campaign(scenarios=[4], kp=[20.0], laws=["joint_pd"],
                           vary={"torque_limit": [2]})  # fmt: skip
    assert type(one.kp[0]) is float and type(one.vary["torque_limit"][0]) is int


def test_the_effective_campaign_file_names_its_scenarios_file_relative_to_its_folder(tmp_path):
    """A campaign folder shipped or moved with its scenarios file reads them where they are
    now: the effective campaign.yaml's ``config`` is relative to the folder it is written in."""
    import shutil

    from ffsat_drake.campaigns.plan import plan

    study = tmp_path / "study"
    (study / "out").mkdir(parents=True)
    (study / "mine.yaml").write_text("scenario_42: {description: mine, duration: 0.5}\n")
    campaign = _campaign(study, "config: mine.yaml\nscenarios: [42]\nseeds: 2\n")
    from ffsat_drake.config.campaign import campaign_yaml

    text = campaign_yaml(campaign, folder=study / "out")
    assert "config: ../mine.yaml\n" in text and str(tmp_path) not in text
    (study / "out" / "campaign.yaml").write_text(text)
    keys = [r.key for r in plan(campaign)]
    shutil.move(study, tmp_path / "moved")
    again = _campaign_file(tmp_path / "moved" / "out" / "campaign.yaml")
    assert again.config == str((tmp_path / "moved" / "mine.yaml").resolve())
    assert [r.key for r in plan(again)] == keys and len(keys) == 2


def test_a_campaign_keeps_its_vary_paths_in_the_files_order(tmp_path):
    """The grid's columns and labels follow the file (pydrake's typed load sorts a map's keys:
    a folder begun with one order must resume with it)."""
    text = "scenarios: [4]\nvary: {torque_limit: [1, 2], measurement_delay: [0, 1]}\n"
    assert list(_campaign(tmp_path, text).vary) == ["torque_limit", "measurement_delay"]


def _campaign_file(path):
    from ffsat_drake.config.campaign import load_campaign

    return load_campaign(path)


@pytest.mark.parametrize(
    "text, message",
    [
        ("colour: red", "unknown key 'colour' (value 'red'); allowed keys: scenarios, seeds, seed, "
         "scale_noise, kp, kd, duration, compensation, config, robot, laws, vary"),
        ("delta_q: 1", "unknown key 'delta_q' (value 1); allowed keys: scenarios"),  # no hint
        ("seeds: two", "seeds = 'two': must be the number of seeds per scenario (an integer >= 1)"),
        ("seeds: 2.0", "seeds = 2.0: must be the number of seeds per scenario"),
        ("seed: true", "seed = True: must be the base seed (an integer >= 0)"),
        ("scenarios: []", "scenarios = []: must be a list of scenario ids"),
        ("scenarios: [1.5]", "scenarios = [1.5]: must be a list of scenario ids"),
        ("kp: [10, x]", "kp = [10, 'x']: must be a number or a list of numbers > 0 (the Kp grid)"),
        ("duration: fast", "duration = 'fast': must be the simulated time of every run [s]"),
        ("compensation: foo", "compensation = 'foo': must be the noise compensation of every run"),
        ("robot: [paper]", "robot = ['paper']: must be a shipped robot, one of paper, "),
        ("laws: [pid]", "laws = ['pid']: must be a list of control laws, each one of "),
        ("laws: pid", "laws = 'pid': must be a list of control laws"),
        ("config: ''", "config = '': must be a scenarios YAML file"),
        ("vary: {a: []}", "vary = {'a': []}: must be a mapping of Scenario field paths"),
        ("vary: {a: [[]]}", "vary = {'a': [[]]}: must be a mapping of Scenario field paths"),
        ("vary: {1: [2]}", "vary = {1: [2]}: must be a mapping of Scenario field paths"),
    ],
)  # fmt: skip
def test_a_campaign_file_mistake_is_one_line_naming_its_key(tmp_path, text, message):
    with pytest.raises(ConfigError) as info:
        _campaign(tmp_path, text + "\n")
    assert str(info.value).startswith(f"{tmp_path / 'c.yaml'}: {message}")
    assert "\n" not in str(info.value) and info.value.key == text.split(":")[0]


def test_the_plan_takes_the_grids_bounds_from_the_campaign_fields():
    from ffsat_drake.campaigns.plan import Campaign, plan

    bounds = {f.name: f.metadata["bound"] for f in dataclasses.fields(Campaign)
              if "bound" in f.metadata}  # fmt: skip
    assert bounds == {"seeds": ">= 1", "seed": ">= 0", "scale_noise": ">= 0", "kp": "> 0",
                      "kd": "> 0"}  # fmt: skip
    plan(Campaign(scenarios=[0], seeds=1, scale_noise=[0.0]))  # >= 0
    with pytest.raises(ConfigError, match=r"^--kp 0.0: the values must be finite numbers > 0$"):
        plan(Campaign(scenarios=[0], seeds=1, kp=[0.0]))
