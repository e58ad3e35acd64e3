"""Live progress: the simulated time reported without changing a step, and the status line."""

from __future__ import annotations

import io

import numpy as np
import pytest

from ffsat_drake import cli
from ffsat_drake.config import load_scenarios, with_changes
from ffsat_drake.simulation import REPORT_FRACTION, simulate


@pytest.fixture(scope="module")
def short_scenario_4():
    return with_changes(load_scenarios()[4], duration=0.5)


def test_reporting_the_simulated_time_changes_no_number(short_scenario_4):
    plain = simulate(short_scenario_4)
    heard = []
    reported = simulate(short_scenario_4, report=heard.append)
    for key in plain:
        if key != "meta":
            assert np.array_equal(plain[key], reported[key]), key
    # Every REPORT_FRACTION of the duration, increasing, from the start to (almost) the end.
    assert heard == sorted(heard) and heard[0] == 0.0
    step = REPORT_FRACTION * short_scenario_4.duration
    assert np.all(np.diff(heard) >= step - 1e-12)
    assert heard[-1] >= short_scenario_4.duration - step - 1e-3  # within a step and a tick
    # A report comes at the first step end past its due time; steps end at the 1 ms ticks.
    tick = short_scenario_4.controller.period
    assert short_scenario_4.duration / (step + tick) <= len(heard) <= 1 / REPORT_FRACTION + 1


class _Clock:
    def __init__(self):
        self.now = 100.0

    def __call__(self):
        return self.now


def test_status_line_on_a_terminal_only(monkeypatch):
    clock = _Clock()
    monkeypatch.setattr(cli.time, "monotonic", clock)
    quiet = io.StringIO()
    progress = cli.Progress(stream=quiet, live=False)
    progress.status(1, 4, "scenario 2 3/10 s")
    progress.line("[1/4] scenario 0: ok")
    assert quiet.getvalue() == "[1/4] scenario 0: ok\n"

    shown = io.StringIO()
    progress = cli.Progress(stream=shown, live=True)
    clock.now += 30.0
    progress.status(1, 4, "scenario 2 3/10 s", fraction=0.25)
    # 30 s for a quarter of the work: 90 s left.
    assert shown.getvalue() == "\r[1/4 done, 30 s, ~1 min 30 s left] scenario 2 3/10 s"
    progress.line("[2/4] scenario 1: ok")
    text = shown.getvalue()
    assert text.endswith("\r[2/4] scenario 1: ok\n")  # the status cleared before the line
    # Without a fraction the estimate comes from the runs done.
    progress.status(2, 4)
    assert shown.getvalue().endswith("[2/4 done, 30 s, ~30 s left]")


def test_run_shows_the_running_scenario(tmp_path, short_scenario_4):
    from ffsat_drake.run import run

    shown = io.StringIO()
    display = cli.Progress(stream=shown, live=True)
    scenario = with_changes(short_scenario_4, duration=0.2)
    rows, ok = run(
        scenarios=[scenario], out=tmp_path, figures=False, progress=display.line, display=display
    )
    assert ok and rows[0]["status"] == "ok"
    text = shown.getvalue()
    assert "[0/1 done" in text and "scenario 4 0/0.2 s" in text
    assert "[1/1] scenario 4: ok" in text
