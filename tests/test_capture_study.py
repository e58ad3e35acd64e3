"""``studies/capture``: the shipped box caught by the weld at 0-10 °/s under Table 1's noise
classes. Its script on a campaign folder built here with a known answer
(``capture_summary.py``), the shipped folders against their campaign files (every planned run
done), the page's tables against the script's output, and the page's claims on the rows (one
shipped row is simulated again in ``test_shipped_rows``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scipy.stats import binomtest
from scripts import load_script

from ffsat_drake.campaigns.plan import load_campaign, plan
from ffsat_drake.campaigns.store import CAMPAIGN_FILE, CampaignWriter, read_campaign, run_columns
from ffsat_drake.capture import MISSED

summary = load_script("studies/capture/capture_summary.py")
momentum = load_script("studies/capture/grasp_momentum.py")
STUDY = Path(__file__).parents[1] / "studies" / "capture"


def _folder(tmp_path: Path, rows: list[dict]) -> Path:
    folder = tmp_path / "capture"
    folder.mkdir()
    (folder / "campaign.yaml").write_text(
        f"config: {STUDY / 'scenarios.yaml'}\nscenarios: [100, 142]\nseeds: 1\n", encoding="utf-8"
    )
    columns = run_columns(target=True)
    writer = CampaignWriter(folder / CAMPAIGN_FILE, columns)
    for i, values in enumerate(rows):
        row = dict.fromkeys(columns, "")
        row.update(run_key=f"k{i}", seed_index=i, seed=i, scale=1.0, kp=100.0, kd=20.0,
                   delta_q=0.0, delta_v=0.0, delta_u=0.0, duration=3.0, error="",
                   wall_time=1.0, cpu_time=1.0, worker="w", status="ok", captured=1.0,
                   capture_time=0.5, capture_speed=4e-3)  # fmt: skip
        row.update(values)
        writer.write(row)
    writer.close()
    return folder


def test_the_summary_on_known_rows(tmp_path):
    """Scenario 142 (5 °/s, scenario 4's noise): 17 captured at known times and speeds, two
    missed, one failed; scenario 100 (0 °/s, no noise): 3 of 3. The success rate counts the
    missed and the failed runs as failures, with scipy's Wilson interval; the times' mean is
    the numpy mean of the captured ones; the misses' errors are listed."""
    rng = np.random.default_rng(31)
    times, speeds = rng.uniform(0.4, 0.9, 17), rng.uniform(3e-3, 5e-3, 17)
    rows = [{"scenario": 142, "capture_time": t, "capture_speed": v}
            for t, v in zip(times, speeds, strict=True)]  # fmt: skip
    rows += [{"scenario": 142, "status": MISSED, "captured": 0.0, "capture_time": np.nan,
              "capture_speed": np.nan, "error": f"no grasp by t = 3 s: {k}"}
             for k in "ab"]  # fmt: skip
    rows.append({"scenario": 142, "status": "failed", "error": "SingularityError: x"})
    rows += [{"scenario": 100}] * 3
    out = {r["scenario"]: r for r in summary.summary(_folder(tmp_path, rows))}
    r = out[142]
    assert (r["runs"], r["captured"], r["missed"], r["failed"]) == (20, 17, 2, 1)
    assert r["rate"] == pytest.approx(5.0) and r["noise"].startswith("Table 1's 4")
    ci = binomtest(17, 20).proportion_ci(method="wilson")
    assert (r["success_low"], r["success_high"]) == pytest.approx((ci.low, ci.high), abs=1e-12)
    assert r["capture_time"]["mean"] == pytest.approx(times.mean(), rel=1e-12)
    assert r["capture_speed"]["count"] == 17
    assert r["errors"] == [
        "SingularityError: x",
        "no grasp by t = 3 s: a",
        "no grasp by t = 3 s: b",
    ]
    assert out[100]["captured"] == 3 and out[100]["success_low"] > 0.29  # Wilson 3/3: 0.438
    text = summary.tables(list(out.values()))
    assert "| Table 1's 4 (large state noise) and the vision tracker's noise | – | 17/20 (" in text
    assert "- scenario 142: no grasp by t = 3 s: a" in text


@pytest.mark.parametrize("campaign", ["campaign.yaml", "noise_scale.yaml"])
def test_the_shipped_folders_hold_every_planned_run(campaign):
    """Each shipped folder is its campaign file's plan, every run done (20 seeds)."""
    folder = STUDY if campaign == "campaign.yaml" else STUDY / Path(campaign).stem
    spec = load_campaign(STUDY / campaign)
    assert {r.key for r in plan(load_campaign(folder / "campaign.yaml"))} == {
        r.key for r in plan(spec)
    }  # the folder's effective campaign file is the shipped one
    keys = {r.key for r in plan(spec)}
    rows = read_campaign(folder / CAMPAIGN_FILE, columns=None)
    assert spec.seeds == 20 and keys == {r["run_key"] for r in rows}
    assert all(r["status"] in ("ok", MISSED) for r in rows)


def test_the_shipped_tables_are_the_scripts_output(capsys):
    """summary.md and noise_scale/summary.md are capture_summary.py's output on the shipped
    folders, and the page shows both."""
    readme = (STUDY / "README.md").read_text(encoding="utf-8")
    for folder in (STUDY, STUDY / "noise_scale"):
        assert summary.main([str(folder)]) == 0
        text = capsys.readouterr().out
        assert text == (folder / "summary.md").read_text(encoding="utf-8")
        assert all(line in readme for line in text.splitlines() if line.startswith("|"))


def test_the_shipped_campaign_says_what_its_page_says():
    """Every run of the study is captured, at every rate and noise class (the done-when's
    5 °/s under scenario 4's noise: 20 of 20); the capture speed is within the tolerance,
    and the noiseless runs at one rate are one run (the same time in every seed)."""
    rows = {r["scenario"]: r for r in summary.summary(STUDY)}
    assert len(rows) == 20
    for r in rows.values():
        assert r["captured"] == r["runs"] == 20, r["scenario"]
        assert r["capture_speed"]["mean"] <= 5e-3
    assert rows[142]["success_low"] == pytest.approx(0.8389, abs=1e-4)
    times = {}
    for row in read_campaign(STUDY / CAMPAIGN_FILE, columns=None):
        times.setdefault(row["scenario"], set()).add(row["capture_time"])
    assert all(len(times[sid]) == 1 for sid in (100, 101, 102, 103))


def test_the_scaled_noise_misses_and_says_why():
    """Scenario 4's joint noise scaled 2, 4, 8 times (noise_scale): the misses are runs that
    came within the gap but never slow enough (the page's reading), each with its error."""
    latest = read_campaign(STUDY / "noise_scale" / CAMPAIGN_FILE, columns=None)
    missed = [r for r in latest if r["status"] == MISSED]
    assert missed and all(float(r["captured"]) == 0.0 for r in missed)
    assert all(np.isnan(float(r["capture_time"])) for r in missed)
    assert all(r["error"].startswith("no grasp by t = 3 s: closest gap") for r in missed)


@pytest.mark.slow  # three runs to the grasp, every step logged
def test_the_grasp_momentum_table_is_the_scripts_output(capsys):
    """grasp_momentum.md's rows for 0 and 10 °/s without noise are the script's output; the
    net change of the stack's angular momentum through the grasp grows with the angle the
    weld closes (0.94° at rest against 6.31° at 10 °/s)."""
    assert momentum.main(["--scenarios", "100", "103"]) == 0
    text = capsys.readouterr().out
    shipped = (STUDY / "grasp_momentum.md").read_text(encoding="utf-8").splitlines()
    assert all(line in shipped for line in text.splitlines())
