"""A campaign's grid over any scenario field (``--vary PATH=V1,V2``, ``vary:`` in a campaign file):
the dotted paths (``config.paths``), the plan and its groups, the CSV columns, the report's
figure, the command line (bad input: one line, exit 2, nothing simulated; resume), and the run
keys of campaigns without a grid, which must not change."""

import dataclasses
import textwrap
from pathlib import Path

import numpy as np
import pytest
from scripts import load_script
from sweep_helpers import read_rows as _rows
from sweep_helpers import run_sweep as _main

from ffsat_drake import sweep as W
from ffsat_drake.analysis.metrics import METRICS
from ffsat_drake.campaigns import plan as P
from ffsat_drake.campaigns.plan import Campaign, load_campaign, parse_vary, plan
from ffsat_drake.campaigns.report import (
    STATISTICS_COLUMNS,
    VARY_METRICS,
    statistics_columns,
    vary_figure_name,
    write_outputs,
)
from ffsat_drake.campaigns.store import RUN_COLUMNS, run_columns, with_path_columns
from ffsat_drake.config import (
    ConfigError,
    Encoder,
    GjmRmrc,
    LowPass,
    Scenario,
    get_path,
    parse_value,
    scenario_to_dict,
    set_path,
    split_path,
    with_paths,
)

replace = dataclasses.replace


# ---------------------------------------------------------------------------------------------
# Run keys without a grid.


def test_the_run_key_of_a_campaign_without_vary_is_unchanged():
    """A campaign begun before --vary existed must resume: these are the keys the code before
    that change (commit ac4aedd) computed, hard-coded; since run keys hash the model's bytes,
    studies/migrate_run_keys.py recognises them (its legacy_run_key) and rekeys the rows."""
    legacy_run_key = load_script("studies/migrate_run_keys.py").legacy_run_key
    assert legacy_run_key(Scenario()) == "6046544b066bb1e3"  # the key before --vary
    (run,) = plan(Campaign(scenarios=[4], seeds=1))
    assert legacy_run_key(run.scenario) == "369c987333375340"  # the key before --vary
    assert run.group == (4, "io_decoupling", 1.0, "10.0", "50.0") and run.varied == ()
    # A varied neutral value (no delay) is the very run of the plain campaign: they share it.
    (same, delayed) = plan(Campaign(scenarios=[4], seeds=1, vary={"measurement_delay": [0, 1]}))
    assert same.key == run.key != delayed.key


# ---------------------------------------------------------------------------------------------
# config.paths: no simulation.


def test_paths_get_and_set_without_changing_the_scenario():
    s = Scenario()
    assert split_path("robot.end_effectors.0.trajectory.radius") == (
        "robot", "end_effectors", 0, "trajectory", "radius",
    )  # fmt: skip
    cases = {
        "measurement_delay": ("2", 2),
        "torque_limit": ("5", 5.0),
        "noise.delta_v": ("1e-3", 1e-3),
        "robot.end_effectors.0.trajectory.radius": ("0.4", 0.4),
        "robot.initial_joint_positions.joint1": ("0.5", 0.5),
        "simulator_config.accuracy": ("1e-6", 1e-6),
        "simulator_config.use_error_control": ("false", False),
        "controller.mode": ("continuous", "continuous"),
    }
    for path, (text, value) in cases.items():
        before = get_path(s, path)
        changed = with_paths(s, {path: text})
        assert get_path(changed, path) == value and type(get_path(changed, path)) is type(value)
        assert get_path(s, path) == before, path  # a new scenario, the old one as it was
    nested = set_path(s, "robot.end_effectors.0.trajectory.radius", 0.4)
    assert s.robot.end_effectors[0].trajectory.radius == 0.5
    assert nested.robot is not s.robot and nested.robot.end_effectors is not s.robot.end_effectors
    assert (
        nested.robot.end_effectors[0].trajectory.center
        == s.robot.end_effectors[0].trajectory.center
    )
    # A YAML number is checked against the field's type; a gain is set as a scalar.
    assert parse_value(s, "duration", 2) == 2.0 and parse_value(s, "measurement_delay", 3) == 3
    kp = with_paths(s, {"controller.kp": 20}).controller.kp
    assert isinstance(kp, np.ndarray) and float(kp) == 20.0 and float(s.controller.kp) == 10.0


def test_a_path_into_a_tagged_alternative_needs_the_scenarios_alternative():
    encoder = replace(Scenario(), joint_sensor=Encoder())
    assert with_paths(encoder, {"joint_sensor.ticks_per_revolution": "1024"}).joint_sensor == (
        Encoder(ticks_per_revolution=1024)
    )
    with pytest.raises(ConfigError) as e:
        set_path(Scenario(), "joint_sensor.ticks_per_revolution", "1024")
    assert str(e.value).startswith(
        "joint_sensor.ticks_per_revolution: scenario 0's joint_sensor is !AdditiveNoise, which "
        "has no field 'ticks_per_revolution'"
    )
    rmrc = replace(Scenario(), controller=GjmRmrc())
    with pytest.raises(ConfigError) as e:
        set_path(rmrc, "controller.kp", "20")
    fields = ", ".join(f.name for f in dataclasses.fields(GjmRmrc))
    assert str(e.value) == (
        "controller.kp: scenario 0's controller is !GjmRmrc, which has no field 'kp' "
        f"(its fields: {fields})"
    )
    assert with_paths(rmrc, {"controller.kv": "20"}).controller.kv == 20.0


@pytest.mark.parametrize(
    "path, value, message",
    [
        ("noise.foo", "1", "noise.foo: noise (UniformNoise) has no field 'foo' (its fields: "),
        ("noise..x", "1", "'noise..x': a field path is names joined by dots"),
        ("noise", "1", "noise is not a single value (UniformNoise); name one of its parts"),
        ("duration.x", "1", "duration.x: duration is a single value, it has no field 'x'"),
        ("robot.end_effectors.3.frame", "x", "robot.end_effectors is a list of 1; index it"),
        ("robot.initial_joint_positions.joint9", "1", "has no key 'joint9'; its keys: joint1"),
        ("measurement_delay", "1.5", "measurement_delay = '1.5': must be an integer"),
        ("measurement_delay", 1.5, "measurement_delay = 1.5: must be an integer"),
        ("simulator_config.use_error_control", "maybe", "must be true or false"),
        # Bounds from the fields' metadata, through config.validate:
        ("measurement_delay", "-1", "measurement_delay = -1: must be an integer >= 0"),
        ("noise.delta_v", "-1e-3", "noise.delta_v = -0.001: must be a finite number >= 0"),
        ("controller.mode", "fast", "controller.mode = 'fast': must be one of"),
        ("controller.kp", "0", "kp"),
    ],
)
def test_a_bad_path_or_value_is_one_line(path, value, message):
    with pytest.raises(ConfigError) as e:
        with_paths(Scenario(), {path: value})
    assert message in str(e.value) and "\n" not in str(e.value), str(e.value)


# ---------------------------------------------------------------------------------------------
# The plan: no simulation.


def test_plan_is_the_product_of_the_grids_and_groups_separate_the_values():
    vary = {"measurement_delay": ["0", "2"], "noise.delta_v": [1e-3, "1e-2", 0.1]}
    runs = plan(Campaign(scenarios=[4, 7], seeds=2, vary=vary))
    assert len(runs) == 2 * 3 * 2 * 2
    assert len({r.key for r in runs}) == len(runs)
    assert P.varied_paths(runs) == ["measurement_delay", "noise.delta_v"]
    assert [r.seed_index for r in runs] == sorted(r.seed_index for r in runs)  # seed-major
    groups = {}
    for r in runs:
        groups.setdefault(r.group, []).append(r)
        assert r.varied == tuple((p, get_path(r.scenario, p)) for p in vary)  # as run
    assert len(groups) == 2 * 2 * 3 and all(len(g) == 2 for g in groups.values())
    assert (4, "io_decoupling", 1.0, "10.0", "50.0", 2, 0.01) in groups
    # With laws: a path every law has.
    laws = plan(Campaign(scenarios=[4], seeds=1, laws=["gjm_rmrc", "joint_pd"],
                         vary={"torque_limit": [0, 5]}))  # fmt: skip
    assert {(r.law, r.group[-1]) for r in laws} == {
        ("gjm_rmrc", 0.0), ("gjm_rmrc", 5.0), ("joint_pd", 0.0), ("joint_pd", 5.0),
    }  # fmt: skip


def test_vary_composes_with_the_campaigns_other_settings():
    """Law, compensation and duration first, then vary, then the noise scale and the seeds."""
    cut = plan(Campaign(scenarios=[4], seeds=1, compensation="lowpass",
                        vary={"compensation.cutoff": [300, 400]}))  # fmt: skip
    assert [r.scenario.compensation for r in cut] == [LowPass(300.0), LowPass(400.0)]
    scaled = plan(Campaign(scenarios=[4], seeds=1, scale_noise=[2.0],
                           vary={"noise.delta_q": [1e-3]}))  # fmt: skip
    assert scaled[0].scenario.noise.delta_q == 2e-3  # the scale multiplies the varied value
    longer = plan(Campaign(scenarios=[4], seeds=1, duration=1.0, vary={"duration": [0.5]}))
    assert longer[0].scenario.duration == 0.5
    with pytest.raises(ConfigError, match="vary seed: the seeds are --seeds N"):  # issue 27
        plan(Campaign(scenarios=[4], seeds=2, vary={"seed": [5, 1005]}))  # 1005 twice
    with pytest.raises(ConfigError, match="--kp and vary controller.kp both set kp"):
        plan(Campaign(scenarios=[4], seeds=1, kp=[20.0], vary={"controller.kp": [5]}))


@pytest.mark.parametrize(
    "vary, laws, message",
    [
        ({"controller.kp": ["20"]}, ["io_decoupling", "gjm_rmrc"],
         "vary: controller.kp: scenario 4's controller is !GjmRmrc, which has no field 'kp'"),
        ({"measurement_delay": ["1", "1"]}, None, "vary: measurement_delay lists 1 more than once"),
        ({"description": ["a", "b"]}, None,
         "description = 'a' and description = 'b' are the same run of scenario 4"),
        ({"measurement_delay": ["-1"]}, None, "measurement_delay = -1: must be an integer >= 0"),
    ],
)  # fmt: skip
def test_plan_refuses_a_bad_grid(vary, laws, message):
    with pytest.raises(ConfigError) as e:
        plan(Campaign(scenarios=[4], seeds=1, laws=laws, vary=vary))
    assert message in str(e.value) and "\n" not in str(e.value)


def test_vary_in_a_campaign_file(tmp_path):
    path = tmp_path / "c.yaml"
    path.write_text(
        textwrap.dedent(
            """\
            scenarios: [4]
            seeds: 1
            vary:
              measurement_delay: [0, 1, 2]
              noise.delta_v: 1e-3
            """
        )
    )
    campaign = load_campaign(path)
    assert campaign.vary == {"measurement_delay": [0, 1, 2], "noise.delta_v": [1e-3]}
    runs = plan(campaign)
    assert [r.varied for r in runs] == [
        (("measurement_delay", d), ("noise.delta_v", 1e-3)) for d in (0, 1, 2)
    ]
    # The effective campaign (campaign.yaml) reads back to the same plan.
    again = tmp_path / "again.yaml"
    again.write_text(P.campaign_yaml(Campaign(scenarios=[4], seeds=1, vary=parse_vary(
        ["measurement_delay=0,1,2", "noise.delta_v=1e-3"]))))  # fmt: skip
    assert [r.key for r in plan(load_campaign(again))] == [r.key for r in runs]
    refused = ("[1, 2]", "{measurement_delay: [[a]]}", "{}", "{measurement_delay: [{a: 1}]}",
               "{measurement_delay: [[]]}")  # fmt: skip
    for text in (f"vary: {value}\n" for value in refused):
        path.write_text("seeds: 1\n" + text)
        with pytest.raises(ConfigError, match="vary = "):
            load_campaign(path)
    # A list of numbers is a value (a gain per task output); the field's type decides.
    path.write_text("scenarios: [4]\nseeds: 1\nvary: {measurement_delay: [[1]]}\n")
    with pytest.raises(ConfigError, match=r"measurement_delay = \[1.0\]: must be an integer"):
        plan(load_campaign(path))


def test_vary_a_gain_per_task_output():
    """``controller.ki`` (and kp, kd) vary by a number or a list of m numbers, on the command
    line (``[...]`` is one value) as in a file: a scalar is the scalar field of before (its run
    key and its label unchanged), a list is Ki = diag(ki), labelled by its JSON text (then the
    path's every label is text: one kind per column), and its length is checked against m."""
    assert parse_vary(["controller.ki=0, [1, 2, 3],[2,2,2]"]) == {
        "controller.ki": ["0", "[1, 2, 3]", "[2,2,2]"]
    }
    base = dict(scenarios=[4], seeds=1, duration=1.0)
    runs = plan(Campaign(**base, vary=parse_vary(["controller.ki=0,[1, 2, 3],[2,2,2]"])))
    assert [r.varied for r in runs] == [
        (("controller.ki", label),) for label in ("0.0", "[1.0, 2.0, 3.0]", "[2.0, 2.0, 2.0]")
    ]
    np.testing.assert_array_equal(runs[1].scenario.controller.ki, [1.0, 2.0, 3.0])
    scalar = plan(Campaign(**base, vary={"controller.ki": ["0", 2]}))
    assert [r.varied for r in scalar] == [(("controller.ki", 0.0),), (("controller.ki", 2.0),)]
    plain = scenario_to_dict(scalar[1].scenario)["controller"]["ki"]  # hashed by run_key
    assert plain == 2.0 and type(plain) is float  # as the float field's was: the same key
    assert runs[0].key == scalar[0].key  # ki = 0 is the neutral value, as text or a number
    in_file = plan(Campaign(**base, vary={"controller.ki": [0, [1, 2, 3], [2.0, 2.0, 2.0]]}))
    assert [r.key for r in in_file] == [r.key for r in runs]
    for values, message in (
        (["[1, 2]"], "vary: scenario_4: controller.ki = [1.0, 2.0]: must be a finite number >= 0"),
        (
            ["[1, 2, 3]", "[1.0, 2, 3]"],
            "vary: controller.ki lists '[1.0, 2.0, 3.0]' more than once",
        ),
        (["[1, a]"], "vary: controller.ki = '[1, a]': must be a number or a list of numbers"),
        (["[" * 5000], "vary: controller.ki = '[[[[["),
    ):
        with pytest.raises(ConfigError) as e:
            plan(Campaign(**base, vary={"controller.ki": values}))
        assert str(e.value).startswith(message) and "\n" not in str(e.value)


def test_parse_vary():
    assert parse_vary(["measurement_delay=0, 1,2", "noise.delta_v=1e-3"]) == {
        "measurement_delay": ["0", "1", "2"],
        "noise.delta_v": ["1e-3"],
    }
    for specs, message in (
        (["measurement_delay"], "expected PATH=V1,V2,..."),
        (["=1,2"], "expected PATH=V1,V2,..."),
        (["measurement_delay=1,,2"], "expected PATH=V1,V2,..."),
        (["torque_limit=1", "torque_limit=2"], "--vary torque_limit is given twice"),
    ):
        with pytest.raises(ConfigError, match=message):
            parse_vary(specs)


def test_columns():
    assert run_columns() == RUN_COLUMNS and statistics_columns() == STATISTICS_COLUMNS
    columns = run_columns(["noise.delta_v", "duration", "measurement_delay"])
    at = columns.index("duration")
    assert columns[at + 1 : at + 3] == ["noise.delta_v", "measurement_delay"]
    assert columns.count("duration") == 1 and len(columns) == len(RUN_COLUMNS) + 2
    assert with_path_columns(STATISTICS_COLUMNS, ["seed"])[: 11] == [
        "scenario", "law", "scale", "kp", "kd", "delta_q", "delta_v", "delta_u", "duration",
        "seed", "runs",
    ]  # fmt: skip


# ---------------------------------------------------------------------------------------------
# The report from made-up rows: no simulation.


def _fake_rows(runs, level):
    return [
        {"run_key": r.key, "status": "ok",
         **{m: level(r) * (1 + 0.1 * r.seed_index) for m in METRICS}}
        for r in runs
    ]  # fmt: skip


def test_one_varied_path_draws_a_figure_per_metric(tmp_path):
    runs = plan(Campaign(scenarios=[4, 7], seeds=2, laws=["gjm_rmrc", "joint_pd"],
                         vary={"measurement_delay": [0, 1, 3]}))  # fmt: skip
    rows = _fake_rows(runs, lambda r: 1e-3 * (1 + r.scenario.measurement_delay))
    written = write_outputs(tmp_path, runs, rows, figures=True)
    for metric in VARY_METRICS:
        figure = tmp_path / vary_figure_name("measurement_delay", metric)
        assert figure.name == f"fig_vary_measurement_delay_{metric}.png"
        assert figure.stat().st_size > 10_000
    assert not list(tmp_path.glob("fig_laws_*"))  # they would pool the delays
    stats = [r for r in _rows(tmp_path / "statistics.csv") if r["metric"] == "rms_e_steady"]
    assert list(stats[0]) == statistics_columns(["measurement_delay"])
    assert len(stats) == 2 * 2 * 3
    assert {(s["law"], s["measurement_delay"], s["count"]) for s in stats} >= {
        ("gjm_rmrc", "0", "2"), ("joint_pd", "3", "2"),
    }  # fmt: skip
    mean = {(s["scenario"], s["law"], s["measurement_delay"]): float(s["mean"]) for s in stats}
    assert mean[("4", "gjm_rmrc", "3")] == pytest.approx(4e-3 * 1.05)  # one group, one delay
    conclusion = (tmp_path / "conclusion.md").read_text()
    for delay in (0, 1, 3):
        assert f"## The control laws compared at measurement_delay = {delay}" in conclusion
    assert "| comparison | law | scale | Kp | Kd | measurement_delay | A |" in conclusion
    assert "measurement_delay = 3]" in written["conclusion"]


def test_several_varied_paths_draw_a_line_per_value_of_the_others(tmp_path):
    runs = plan(Campaign(scenarios=[4], seeds=2,
                         vary={"measurement_delay": [0, 1], "torque_limit": [0, 5]}))  # fmt: skip
    write_outputs(tmp_path, runs, _fake_rows(runs, lambda r: 1e-3), figures=True)
    for metric in VARY_METRICS:  # x: the first path
        assert (tmp_path / vary_figure_name("measurement_delay", metric)).stat().st_size > 10_000
    assert not list(tmp_path.glob("fig_vary_torque_limit_*"))
    stats = _rows(tmp_path / "statistics.csv")
    assert list(stats[0]) == statistics_columns(["measurement_delay", "torque_limit"])
    assert len(stats) == 4 * len(METRICS)


# What the varied field does (campaigns.grid): made-up rows whose ratios are known exactly.

_LEVEL = {(0, 0.0): 1e-3, (1, 0.0): 4e-3, (3, 0.0): 2e-2, (0, 5.0): 5e-4, (1, 5.0): 1e-3,
          (3, 5.0): 3e-3}  # fmt: skip
_STOP = "InputOutputDecouplingController at t = {:.9g} s: dynamic singularity: cond(Gbar) = 1e9"


def _study_rows(runs):
    """_LEVEL times a per-seed factor (which cancels in a ratio of geometric means); at delay 3
    without a limit, seeds 1 and 2 stop (at 2.5 s and 1.25 s)."""
    rows = []
    for r in runs:
        level = _LEVEL[(r.scenario.measurement_delay, r.scenario.torque_limit)]
        row = {"run_key": r.key, "status": "ok", "error": "",
               **{m: level * (1 + 0.5 * r.seed_index) for m in METRICS}}  # fmt: skip
        if level == 2e-2 and r.seed_index > 0:
            row = {**row, "status": "failed", "error": _STOP.format(5.0 / 2**r.seed_index),
                   **{m: np.nan for m in METRICS}}  # fmt: skip
        rows.append(row)
    return rows


def test_the_grid_section_gives_each_points_ratios_and_stops(tmp_path):
    from ffsat_drake.campaigns.grid import grid_markdown, grid_points, stopped_at

    vary = {"measurement_delay": [0, 1, 3], "torque_limit": [0.0, 5.0]}
    runs = plan(Campaign(scenarios=[4], seeds=3, vary=vary))
    points = grid_points(runs, _study_rows(runs))
    assert [(p["line"]["torque_limit"], p["x"]) for p in points] == [
        (0.0, 0),
        (0.0, 1),
        (0.0, 3),
        (5.0, 0),
        (5.0, 1),
        (5.0, 3),
    ]  # lines over the first path, in grid order
    at = {(p["x"], p["line"]["torque_limit"]): p for p in points}
    for (delay, limit), p in at.items():
        level = _LEVEL[(delay, limit)]
        if (delay, limit) == (3, 0.0):  # two of three runs stopped: no interval for a ratio
            assert (p["ok"], p["runs"], p["stopped"]) == (1, 3, [1.25, 2.5])
            assert p["to_first"] is None and p["rms_e_steady"]["mean"] == level
            continue
        assert (p["ok"], p["stopped"]) == (3, [])
        assert p["rms_e_steady"]["mean"] == pytest.approx(level * 1.5, rel=1e-12)  # 1, 1.5, 2
        first = p["to_first"]
        if delay == 0:  # the line's first point: the reference
            assert first is None
        else:  # the same spread on both sides: an interval about the ratio
            assert first["ratio"] == pytest.approx(level / _LEVEL[(0, limit)], rel=1e-12)
            assert first["ci_low"] < first["ratio"] < first["ci_high"]
        if limit == 0.0 or delay == 3:  # the first line; one successful run there
            assert p["to_first_line"] is None
        else:
            other = p["to_first_line"]
            assert other["ratio"] == pytest.approx(level / _LEVEL[(delay, 0.0)], rel=1e-12)
    assert at[(1, 5.0)]["to_first_line"]["ratio"] == pytest.approx(0.25, rel=1e-12)
    assert at[(0, 0.0)]["min_gjm_sigma"] == 1e-3  # the smallest of 1, 1.5, 2 x 1e-3
    text, statements = grid_markdown(runs, _study_rows(runs))
    assert statements == [
        "scenario 4, io_decoupling, Kp 10.0, Kd 50.0, torque_limit = 0.0: runs first stop at "
        "measurement_delay = 3 (2 of 3, the earliest at t = 1.25 s)",
        "scenario 4, io_decoupling, Kp 10.0, Kd 50.0, torque_limit = 5.0: no run stopped "
        "(measurement_delay up to 3)",
    ]
    assert (
        "| 0 | 3/3 | 0.0015 (0.000258 to 0.00274) | 1 | - | 0.0015 | 0.0015 | 0.001 | 0 |" in text
    )
    assert "| 3 | 1/3 | 0.02 | - | - | 0.02 | 0.02 | 0.02 | 2, from t = 1.25 s |" in text
    assert "| 1 | 3/3 | 0.0015 (0.000258 to 0.00274) | 2 (0.908 to 4.4) | 0.25 (0.114 to " in text
    assert stopped_at("lost: the worker died") != stopped_at("lost: the worker died")  # NaN
    write_outputs(tmp_path, runs, _study_rows(runs), figures=False)
    conclusion = (tmp_path / "conclusion.md").read_text()
    assert "## What the varied field does" in conclusion and statements[0] in conclusion
    assert "No conclusion" not in conclusion  # the grid's section is this study's conclusion


# ---------------------------------------------------------------------------------------------
# The command line: a tiny campaign (0.05 s runs).

ARGS = ["--scenarios", 4, "--seeds", 2, "--duration", 0.05, "--jobs", 1]


@pytest.fixture(scope="module")
def vary_campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("vary")
    args = [*ARGS, "--vary", "measurement_delay=0,1", "--out", out]
    assert W.main([str(a) for a in args]) == 0
    return out


def test_campaign_files_have_a_column_per_varied_path(vary_campaign):
    rows = _rows(vary_campaign / "campaign.csv")
    assert list(rows[0]) == run_columns(["measurement_delay"]) and len(rows) == 4
    assert sorted((r["seed"], r["measurement_delay"]) for r in rows) == [
        ("1004", "0"), ("1004", "1"), ("2004", "0"), ("2004", "1"),
    ]  # fmt: skip
    assert all(r["status"] == "ok" for r in rows)
    stats = [r for r in _rows(vary_campaign / "statistics.csv") if r["metric"] == "rms_u"]
    assert [(s["measurement_delay"], s["count"]) for s in stats] == [("0", "2"), ("1", "2")]
    for s in stats:  # the delay's own runs
        values = [
            float(r["rms_u"]) for r in rows if r["measurement_delay"] == s["measurement_delay"]
        ]
        assert float(s["mean"]) == pytest.approx(np.mean(values), rel=1e-14)
    assert stats[0]["mean"] != stats[1]["mean"]  # the delay is simulated
    for metric in VARY_METRICS:
        assert (vary_campaign / vary_figure_name("measurement_delay", metric)).exists()
    assert "measurement_delay" in (vary_campaign / "campaign.yaml").read_text()


def test_resume_runs_nothing_twice(vary_campaign, capsys):
    args = [*ARGS, "--vary", "measurement_delay=0,1", "--out", vary_campaign]
    code, out, _ = _main(capsys, *args)
    assert code == 0 and "4 already in" in out and "0 to run" in out
    assert len(_rows(vary_campaign / "campaign.csv")) == 4
    # The same folder without the grid has other columns: refused before any run.
    code, _, err = _main(capsys, *ARGS, "--out", vary_campaign)
    assert code == 2 and "has other columns than this version writes" in err


@pytest.mark.parametrize(
    "vary, message",
    [
        ("measurement_delay", "--vary 'measurement_delay': expected PATH=V1,V2,..."),
        ("noise.foo=1", "vary: noise.foo: noise (UniformNoise) has no field 'foo'"),
        ("measurement_delay=-1", "measurement_delay = -1: must be an integer >= 0"),
        ("measurement_delay=one", "measurement_delay = 'one': must be an integer"),
        ("controller.k=2", "scenario 4's controller is !IoDecoupling, which has no field 'k'"),
    ],
)
def test_a_bad_vary_exits_2_with_one_line_and_runs_nothing(vary, message, tmp_path, capsys,
                                                          monkeypatch):  # fmt: skip
    def no_run(**kwargs):
        raise AssertionError("a run was started")

    monkeypatch.setattr(W, "run_campaign", no_run)
    code, _, err = _main(capsys, *ARGS, "--vary", vary, "--out", tmp_path / "out")
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "out").exists()


STUDIES = Path(__file__).resolve().parent.parent / "studies" / "disturbances"


@pytest.mark.parametrize(
    ("study", "points"),
    [("encoders", 9), ("delay", 16), ("payload", 22), ("base_attitude", 5), ("base_rate", 4)],
)
def test_the_disturbance_studies_plan(study, points):
    """The shipped study files (README "Disturbances") stay valid as the code moves: each plans
    its grid × 20 seeds of validated scenarios, one group per grid point."""
    campaign = load_campaign(STUDIES / f"{study}.yaml")
    runs = plan(campaign)
    assert len(runs) == points * 20
    assert len({run.key for run in runs}) == len(runs)
    assert len({run.group for run in runs}) == points
