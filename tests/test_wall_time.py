"""A run's wall-clock budget (``--max-wall-time S``, ``simulation.run_one``'s
``max_wall_time``): a run still going after it is recorded as ``stopped`` with how far it got,
the others go on, and a budget that is not reached changes nothing.

Why it exists: a 10-bit encoder whose rate is differentiated at the 1 ms tick reads rate steps
of 2π/1024/1 ms = 6.1 rad/s; the paper's gains turn them into torques of ~2e3 N m from the
first tick (~4e2 at 12 bits), the loop diverges (joint rates ~2e3 rad/s by t = 0.4 s) and the
error-controlled integrator follows it with ever smaller steps: 20 simulated seconds never end.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from ffsat_drake import run, simulation, sweep
from ffsat_drake.campaigns.grid import stopped_at
from ffsat_drake.campaigns.plan import Campaign, plan
from ffsat_drake.campaigns.runner import run_campaign
from ffsat_drake.config import Encoder
from ffsat_drake.simulation import run_one


def test_a_run_over_its_budget_is_stopped_with_where_it_got(paper):
    scenario = dataclasses.replace(paper[0], duration=50.0)
    outcome = run_one(scenario, max_wall_time=0.5)
    assert outcome["status"] == "stopped" and "results" not in outcome
    assert "wall-time limit of 0.5 s" in outcome["error"]
    # The simulated time reached, in the form the campaign report reads: short of the end.
    assert 0 <= stopped_at(outcome["error"]) < scenario.duration
    assert outcome["wall_time"] >= 0.5


def test_a_budget_not_reached_changes_nothing(paper):
    scenario = dataclasses.replace(paper[4], duration=0.3)
    free, bounded = run_one(scenario), run_one(scenario, max_wall_time=3600.0)
    assert free["status"] == bounded["status"] == "ok"
    for key in ("t", "q", "v", "u", "noise_q"):
        np.testing.assert_array_equal(free["results"][key], bounded["results"][key])


@pytest.mark.parametrize("module", [run, sweep])
@pytest.mark.parametrize("value", ["-1", "nan", "inf"])
def test_a_bad_budget_is_one_line_and_exit_2(module, value, tmp_path, capsys):
    args = ["--max-wall-time", value, "--scenarios", "0", "--out", str(tmp_path / "out")]
    args += ["--seeds", "1"] if module is sweep else []
    assert module.main(args) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "--max-wall-time must be a finite number >= 0" in err
    assert not (tmp_path / "out").exists()  # refused before anything ran


def test_run_records_a_stopped_scenario_and_exits_1(tmp_path, capsys):
    out = tmp_path / "out"
    args = ["--scenarios", "0", "--duration", "50", "--jobs", "1", "--max-wall-time", "0.5"]
    assert run.main([*args, "--out", str(out)]) == 1
    assert "| 0 | stopped |" in (out / "summary.md").read_text()
    assert "scenario 0: stopped" in capsys.readouterr().out


@pytest.mark.slow
def test_a_coarse_differentiated_encoder_is_stopped_not_left_to_crawl(tmp_path):
    """The audit's case: 20 s with a 10-bit differentiated encoder did not end in 12 minutes.
    With a 20 s budget the run stops long before its end, and a sweep records it as stopped."""
    config = tmp_path / "encoder.yaml"
    config.write_text(
        "defaults: {joint_sensor: !Encoder {ticks_per_revolution: 1024, "
        "velocity: differentiated}}\n"
    )
    out = tmp_path / "out"
    args = ["--scenarios", "4", "--seeds", "1", "--duration", "20", "--jobs", "1"]
    args += ["--config", str(config), "--max-wall-time", "20", "--no-figures"]
    assert sweep.main([*args, "--out", str(out)]) == 1
    rows = (out / "campaign.csv").read_text().splitlines()
    assert len(rows) == 2 and ",stopped," in rows[1]
    assert math.isfinite(reached := stopped_at(rows[1])) and reached < 20.0


def test_a_stopped_run_is_redone_on_resume(tmp_path):
    """The budget, not the configuration, ended it: a campaign run again tries it again."""
    runs = plan(Campaign(scenarios=[0], seeds=1, duration=50.0))
    first = run_campaign(runs=runs, out=tmp_path, figures=False, max_wall_time=0.3)
    assert not first["ok"] and [r["status"] for r in first["rows"]] == ["stopped"]
    again = run_campaign(runs=runs, out=tmp_path, figures=False, max_wall_time=0.3)
    assert again["todo"] == again["ran"] == 1


def test_the_crawl_note_needs_steps_far_below_the_ticks(paper):
    """A run crawls when its mean step is under 5 % of the control period (1 ms here): the
    paper's sampled run takes steps of about 1 ms (its ticks end every step), the continuous
    law ~2.7e-4 s, the audit's 10-bit encoder run ~2.5e-5 s by t = 0.4 s (15 861 steps)."""
    s = paper[4]
    assert simulation.crawl_note(s, 0.4, 15861, 12.0).startswith("scenario 4 seed 1004 crawls")
    assert "--max-wall-time" in simulation.crawl_note(s, 0.4, 15861, 12.0)
    assert simulation.crawl_note(s, 0.4, 400, 12.0) is None  # 1 ms steps
    assert simulation.crawl_note(s, 2.0, 7281, 12.0) is None  # the continuous law's
    assert simulation.crawl_note(s, 0.4, 39, 12.0) is None  # 10 ms
    assert simulation.crawl_note(s, 0.0, 0, 12.0) is None


@pytest.mark.slow  # a 4 s budget
def test_a_crawling_run_says_so_early(paper, monkeypatch, capsys):
    """The audit's crawl, told on stderr while it goes on (here after 1 s of wall time instead
    of 10, and stopped by a 4 s budget): a log shows why the run takes so long."""
    monkeypatch.setattr(simulation, "CRAWL_NOTE_AFTER", 1.0)
    sensor = Encoder(ticks_per_revolution=1024, velocity="differentiated")
    scenario = dataclasses.replace(paper[4], duration=20.0, joint_sensor=sensor)
    outcome = run_one(scenario, max_wall_time=4.0)
    assert outcome["status"] == "stopped"
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "note: scenario 4 seed 1004 crawls: t = " in err
