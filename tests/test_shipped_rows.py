"""The shipped studies' numbers are this code's: one row of the laws comparison, one of a
disturbance study, one of the base held by reaction wheels, one of the capture study and one of
a held box detumbled, simulated again at their full duration, give every metric of the shipped
row exactly (bit for bit: the CSV stores floats as their repr), but the timings; the wheeled
runs their wheels' metrics too, the boxes' the capture's."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from ffsat_drake.analysis.metrics import METRICS, TIMING_METRICS
from ffsat_drake.campaigns.executors import evaluate
from ffsat_drake.campaigns.plan import load_campaign, plan
from ffsat_drake.campaigns.store import CAMPAIGN_FILE, read_campaign

STUDIES = Path(__file__).parents[1] / "studies"


@pytest.mark.slow  # 100 s simulated each
@pytest.mark.parametrize(
    "campaign_file, folder, match",
    [  # the paper's law without noise; a 10 ms delay under Table 1's scenario 5 noise
        ("laws/campaign.yaml", "laws", {"scenario": 0, "seed": 14000, "law": "io_decoupling"}),
        ("disturbances/delay.yaml", "disturbances/delay",
         {"scenario": 61, "seed": 16061, "measurement_delay": "10"}),
        # the base held by the wheels under Table 1's large torque noise: the wheels' metrics too
        ("free_flying/campaign.yaml", "free_flying", {"scenario": 8, "seed": 1008}),
        # the box caught at 5 deg/s under scenario 4's noise: the capture's metrics too
        ("capture/campaign.yaml", "capture", {"scenario": 142, "seed": 1142}),
        # a tumbling box held and detumbled by the wheels: the capture's metrics too
        ("detumble/campaign.yaml", "detumble", {"scenario": 90, "seed": 1090}),
    ],
)  # fmt: skip
def test_a_shipped_row_is_simulated_again_exactly(campaign_file, folder, match):
    rows = read_campaign(STUDIES / folder / CAMPAIGN_FILE, columns=None)
    (row,) = [r for r in rows if all(r[k] == v for k, v in match.items())]
    assert row["status"] == "ok"
    (run,) = [r for r in plan(load_campaign(STUDIES / campaign_file)) if r.key == row["run_key"]]
    report = evaluate(run.scenario, run.scenario.seed)
    assert report["status"] == "ok", report["error"]
    assert set(METRICS) <= set(report["metrics"])
    for metric in report["metrics"]:
        if metric not in TIMING_METRICS:  # NaN (a capture run's detumble_time) matches NaN
            value, shipped = report["metrics"][metric], row[metric]
            assert value == shipped or (math.isnan(value) and math.isnan(shipped)), metric
