"""``studies/detumble``: the box at 5 °/s held and detumbled by the paper_wheels wheels under four
of Table 1's noise classes. The shipped folder against its campaign file (every planned run
done), the page's table against ``summary.py``'s output, and the page's claims on the rows (one
shipped row is simulated again in ``test_shipped_rows``)."""

from __future__ import annotations

import math
from pathlib import Path

from scripts import load_script

from ffsat_drake.campaigns.plan import load_campaign, plan
from ffsat_drake.campaigns.store import CAMPAIGN_FILE, read_campaign
from ffsat_drake.config import load_scenarios
from ffsat_drake.config.capture import DEFAULT_DETUMBLE_THRESHOLD

summary = load_script("studies/detumble/summary.py")
STUDY = Path(__file__).parents[1] / "studies" / "detumble"


def _rows() -> list[dict]:
    return read_campaign(STUDY / CAMPAIGN_FILE, columns=None)


def test_the_shipped_folder_holds_every_planned_run():
    """The folder's rows are its campaign file's plan, each run once and ok."""
    rows = _rows()
    keys = sorted(r.key for r in plan(load_campaign(STUDY / "campaign.yaml")))
    assert len(keys) == 12 and sorted(r["run_key"] for r in rows) == keys
    assert all(r["status"] == "ok" for r in rows)


def test_the_pages_table_is_the_scripts_output(capsys):
    summary.main([str(STUDY)])
    table = capsys.readouterr().out.strip()
    assert table in (STUDY / "README.md").read_text(encoding="utf-8")


def test_the_shipped_campaign_says_what_its_page_says():
    """Without noise and under the small noises the stack is detumbled, the seeds within one
    10 ms log sample of each other, before 1 s; under the large state noise never, its rate at
    the end above the threshold. The logged wheel torque stays within the wheels' limit and,
    but under the large noise, under 3 N m: the hold law's 2.94 N m at the first step (the
    page), with no 15 N m sample at t = 0 (the approach law's first tick on the predictor's
    unlatched state, before 381f1d5) and no time at the limit."""
    limit = load_scenarios(STUDY / "scenarios.yaml")[90].reaction_wheels.max_torque
    by_scenario: dict[int, list[dict]] = {}
    for r in _rows():
        by_scenario.setdefault(int(r["scenario"]), []).append(r)
    assert sorted(by_scenario) == [90, 91, 94, 97]
    for sid, rows in by_scenario.items():
        times = [r["detumble_time"] for r in rows]
        assert all(r["max_wheel_torque"] <= limit for r in rows)
        if sid == 94:
            assert all(math.isnan(t) for t in times)
            assert all(r["final_stack_rate"] > DEFAULT_DETUMBLE_THRESHOLD for r in rows)
            continue
        assert all(t < 1.0 for t in times) and max(times) - min(times) <= 0.01 + 1e-12, sid
        assert all(r["final_stack_rate"] < DEFAULT_DETUMBLE_THRESHOLD for r in rows)
        assert all(r["max_wheel_torque"] < 3.0 and r["wheel_limit_time"] == 0 for r in rows)
