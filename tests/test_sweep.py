"""The Monte Carlo campaign CLI: the plan (seeds, grid, run identity), campaign.csv and
statistics.csv, local and Dask executors agreeing run for run, resuming an interrupted campaign,
failed runs, and bad input (one line, exit code 2)."""

import dataclasses
import functools
import math
import os
import signal
import subprocess
import sys
import textwrap
from concurrent.futures import Executor, Future
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

import numpy as np
import pytest
from sweep_helpers import read_rows as _rows
from sweep_helpers import run_sweep as _main

from ffsat_drake import sweep as W
from ffsat_drake.analysis import statistics
from ffsat_drake.analysis.metrics import METRICS, TIMING_METRICS
from ffsat_drake.builders import model_acceleration_gain
from ffsat_drake.campaigns.executors import LOST, evaluate
from ffsat_drake.campaigns.plan import Campaign, load_campaign, plan, run_key
from ffsat_drake.campaigns.report import (
    CONCLUSION_FILE,
    DISTRIBUTION_FIGURE,
    NOISE_FIGURE,
    STATISTICS_COLUMNS,
    conclusions,
    write_conclusion,
)
from ffsat_drake.campaigns.runner import run_campaign
from ffsat_drake.campaigns.store import RUN_COLUMNS, CampaignWriter, format_value, read_campaign
from ffsat_drake.config import ConfigError, default_simulator_config, load_scenarios, with_paths
from ffsat_drake.loop_analysis import delay_margin
from ffsat_drake.results import load_results

SWEEP = [sys.executable, "-m", "ffsat_drake.sweep"]


# ---------------------------------------------------------------------------------------------
# The plan: no simulation.


def test_plan_seeds_grid_and_order():
    campaign = Campaign(scenarios=[4, 7], seeds=3, scale_noise=[0.1, 1.0], kp=[10.0, 20.0])
    runs = plan(campaign)
    assert len(runs) == 2 * 3 * 2 * 2
    assert len({r.key for r in runs}) == len(runs)
    # Seed k of scenario i is the scenario's own seed (1000 + i) + 1000 k: k = 0 is the paper's.
    assert sorted({(r.scenario.id, r.scenario.seed) for r in runs}) == [
        (4, 1004),
        (4, 2004),
        (4, 3004),
        (7, 1007),
        (7, 2007),
        (7, 3007),
    ]
    assert [r.seed_index for r in runs] == sorted(r.seed_index for r in runs)  # seed-major
    scaled = next(r for r in runs if r.scenario.id == 4 and r.scale == 0.1)
    assert scaled.scenario.noise.delta_q == pytest.approx(1e-3)
    assert scaled.scenario.noise.delta_u == 0.0
    assert {r.kp for r in runs} == {"10.0", "20.0"} and {r.kd for r in runs} == {"50.0"}
    assert float(runs[0].scenario.controller.kd) == 50.0  # the scenario's own Kd: no Kd grid
    # A base seed gives every scenario the same seeds (common random numbers).
    based = plan(Campaign(scenarios=[4, 7], seeds=2, seed=5))
    assert sorted({r.scenario.seed for r in based}) == [5, 1005]


def test_plan_with_laws():
    """Every law on every scenario and seed; the paper law's runs are the plain campaign's (same
    keys, so campaigns share them); a baseline keeps its own gains under a Kp grid."""
    laws = ["io_decoupling", "gjm_rmrc", "joint_pd"]
    runs = plan(Campaign(scenarios=[0, 4], seeds=2, laws=laws, kp=[10.0, 20.0]))
    assert len(runs) == 2 * 2 * (2 + 1 + 1)  # the Kp grid multiplies io_decoupling only
    assert len({r.key for r in runs}) == len(runs)
    assert [r.law for r in runs[:4]] == ["io_decoupling", "io_decoupling", "gjm_rmrc", "joint_pd"]
    baseline = next(r for r in runs if r.law == "gjm_rmrc")
    assert (baseline.kp, baseline.kd) == ("-", "-") and baseline.group[1] == "gjm_rmrc"
    plain = plan(Campaign(scenarios=[0, 4], seeds=2, kp=[10.0, 20.0]))
    assert {r.key for r in plain} == {r.key for r in runs if r.law == "io_decoupling"}


STUDIES = Path(__file__).resolve().parents[1] / "studies"


def _delay_outcome(row: dict) -> str:
    """Past the delay margin of scenario 61's gains (K_p 10, K_d 50, 1 ms periods: 30.8 ms,
    ``loop_analysis.delay_margin``, checked against a sampled model in test_actuation_and_delay) the
    loop stops; inside it, it tracks."""
    late = float(row["measurement_delay"]) * 1e-3 > delay_margin(kp=10.0, kd=50.0, period=1e-3)
    return "stop" if late else "ok"


@functools.cache
def _payload_gamma_indefinite(mass: float) -> bool:
    """Γ = Ḡ Ḡ_model⁻¹ of scenario 62 with an unknown payload of ``mass`` has an eigenvalue with
    real part ≤ 0 at the start (test_payload checks Γ against Drake's forward dynamics)."""
    base = load_scenarios(STUDIES / "disturbances" / "scenarios.yaml")[62]
    gamma = model_acceleration_gain(with_paths(base, {"payload.mass": mass}))
    return bool(np.linalg.eigvals(gamma).real.min() <= 0)


def _payload_outcome(row: dict) -> str | None:
    """Without a payload the loop tracks; with Γ indefinite the linearised loop is unstable and
    it stops; in between the linearisation at the start says nothing of the lap (None: either
    outcome; the README gives what was measured)."""
    mass = float(row["payload.mass"])
    if mass == 0.0:
        return "ok"
    return "stop" if _payload_gamma_indefinite(mass) else None


@pytest.mark.parametrize(
    "folder, campaign_file, size, outcome",
    [
        ("laws", "laws/campaign.yaml", 9 * 4 * 20, None),  # scenarios x laws x seeds
        ("disturbances/encoders", "disturbances/encoders.yaml", 9 * 20, None),  # resolutions
        ("disturbances/delay", "disturbances/delay.yaml", 16 * 20, _delay_outcome),
        ("disturbances/delay_seeds", "disturbances/delay_seeds.yaml", 2 * 60, _delay_outcome),
        ("disturbances/base_attitude", "disturbances/base_attitude.yaml", 5 * 20, None),
        ("disturbances/base_rate", "disturbances/base_rate.yaml", 4 * 20, None),
        ("disturbances/payload", "disturbances/payload.yaml", 11 * 2 * 20, _payload_outcome),
        ("free_flying", "free_flying/campaign.yaml", 9 * 15, None),  # scenarios x seeds
    ],
)
def test_the_shipped_campaigns_are_what_this_code_plans(folder, campaign_file, size, outcome):
    """studies/ holds the measured campaigns of the README: each folder's rows are exactly the
    runs its campaign file plans today, each once, and ok, except where the loop's model says it
    cannot track (``outcome`` "stop"): there every run stopped at its dynamic singularity. A run
    key hashes the run's full configuration, so a change to a scenario, a law's gains or a
    default that would alter a run shows here (the numbers' own guard is the paper's saved
    run)."""
    runs = plan(load_campaign(STUDIES / campaign_file))
    rows = read_campaign(STUDIES / folder / "campaign.csv", columns=None)
    assert len(runs) == size
    assert sorted(row["run_key"] for row in rows) == sorted(run.key for run in runs)
    expected = [outcome(row) if outcome else "ok" for row in rows]
    assert all(row["status"] == "ok" for row, x in zip(rows, expected, strict=True) if x == "ok")
    stops = [row for row, x in zip(rows, expected, strict=True) if x == "stop"]
    assert all("dynamic singularity" in row["error"] for row in stops)
    assert all(row["status"] == "ok" or "dynamic singularity" in row["error"] for row in rows)


def test_law_comparison_from_known_rows(tmp_path):
    """Made-up rows: under large state noise law B's error is exactly 2x law A's (same spread),
    so the ranking names A, with ratio 2 and an interval above 1; conclusion.md says so."""
    from ffsat_drake.campaigns import comparison

    runs = plan(Campaign(scenarios=[0, 4, 5], seeds=4, laws=["gjm_rmrc", "gjm_transpose"]))
    spread = [1.0, 1.5, 0.7, 1.2]
    level = {"gjm_rmrc": 1e-3, "gjm_transpose": 2e-3}
    metrics = {m: 1.0 for m in comparison.COMPARED}
    rows = [
        {"run_key": r.key, "status": "ok", **metrics,
         "rms_e_steady": level[r.law] * spread[r.seed_index] * (0.1 if r.scenario.id == 0 else 1)}
        for r in runs
    ]  # fmt: skip
    ranking = {r["noise_class"]: r for r in comparison.rank_by_noise_class(runs, rows)}
    large = ranking[next(name for name in comparison.NOISE_CLASSES if name.startswith("large"))]
    assert large["best"] == "gjm_rmrc" and large["counts"] == {"gjm_rmrc": 8, "gjm_transpose": 8}
    ratio = large["ratios"]["gjm_transpose"]
    assert ratio["ratio"] == pytest.approx(2.0, rel=1e-13)
    assert 1.0 < ratio["ci_low"] < 2.0 < ratio["ci_high"]  # resolved, and it holds the truth
    assert set(ranking) == {"no noise", large["noise_class"]}  # no run of the other classes
    assert large["growth"]["gjm_rmrc"] == pytest.approx(10.0, rel=1e-13)  # 0.1x in scenario 0
    text = (write_conclusion(tmp_path, runs, rows), (tmp_path / CONCLUSION_FILE).read_text())
    assert "**gjm_rmrc** has the smallest steady RMS |e|" in text[1]
    assert "gjm_transpose 2x (95 % CI" in text[1]
    assert "gjm_rmrc tracks best" in text[0]


def test_run_key_is_the_full_configuration():
    (run,) = plan(Campaign(scenarios=[4], seeds=1, duration=2.0))
    s = run.scenario
    assert run_key(s) == run.key
    replace = dataclasses.replace
    finer = default_simulator_config()
    finer.accuracy = 1e-9
    changed = {
        "seed": replace(s, seed=7),
        "duration": replace(s, duration=3.0),
        "kd": replace(s, controller=replace(s.controller, kd=np.array(40.0))),
        "noise period": replace(s, noise=replace(s.noise, period=2e-3)),
        "log_period": replace(s, log_period=0.02),
        "integrator": replace(s, simulator_config=finer),
    }
    for name, scenario in changed.items():
        assert run_key(scenario) != run.key, name
    assert run_key(replace(s, description="renamed")) == run.key


def test_a_numpy_float_is_written_as_the_python_float(tmp_path):
    """numpy 2's repr of a float64 is "np.float64(...)", which the reader cannot parse: the
    store writes it as the same Python float, so the row survives (bit for bit)."""
    x = np.float64(2.0) / 3.0
    assert format_value(x) == format_value(float(x)) == repr(2.0 / 3.0)
    assert format_value(np.float64("nan")) == "" and format_value(3) == "3"
    row = dict.fromkeys(RUN_COLUMNS, "")
    row.update(run_key="k", scenario=4, seed_index=0, seed=1004, law="io_decoupling",
               scale=1.0, kp=10.0, kd=50.0, delta_q=x, delta_v=x, delta_u=x, duration=5.0,
               rms_e_steady=x, wall_time=1.0, cpu_time=1.0, status="ok", worker="w")  # fmt: skip
    writer = CampaignWriter(tmp_path / "campaign.csv")
    writer.write(row)
    writer.close()
    (read,) = read_campaign(tmp_path / "campaign.csv")
    assert read["rms_e_steady"] == read["delta_q"] == float(x)


def test_campaign_file(tmp_path):
    (tmp_path / "mine.yaml").write_text("scenario_9: {noise: {delta_u: 0.002}}\n")
    path = tmp_path / "c.yaml"
    path.write_text(
        textwrap.dedent(
            """\
            scenarios: [9, 4]
            seeds: 2
            scale_noise: [0.5, 2]
            kd: 40
            duration: 1.5
            config: mine.yaml
            """
        )
    )
    campaign = load_campaign(path)
    assert campaign.scenarios == [9, 4] and campaign.seeds == 2 and campaign.kd == [40.0]
    assert campaign.config == str(tmp_path / "mine.yaml")
    runs = plan(campaign)
    assert len(runs) == 2 * 2 * 2
    assert {r.scenario.noise.delta_u for r in runs if r.scenario.id == 9} == {0.001, 0.004}
    assert {r.scenario.duration for r in runs} == {1.5}
    path.write_text("seeds: 2\nnoise_scale: [1]\n")
    with pytest.raises(ConfigError, match="unknown key 'noise_scale'"):
        load_campaign(path)
    path.write_text("seeds: two\n")
    with pytest.raises(ConfigError, match="seeds = 'two'"):
        load_campaign(path)


def test_conclusions_from_known_rows(tmp_path):
    """The paper's comparisons on made-up rows: state noise (4, 5) 10x torque noise (7, 8)."""
    runs = plan(Campaign(scenarios=[4, 5, 7, 8, 0], seeds=3, duration=100.0))
    spread = {0: 1.0, 1: 2.0, 2: 0.5}  # same spread in every scenario: gmean 1
    level = {4: 1e-3, 5: 1e-3, 7: 1e-4, 8: 1e-4, 0: 1e-6}
    rows = [
        {
            "run_key": r.key,
            "status": "ok",
            "rms_e_steady": level[r.scenario.id] * spread[r.seed_index],
        }
        for r in runs
    ]
    rows[-1] = {**rows[-1], "status": "failed", "rms_e_steady": math.nan}  # left out
    found = {c["name"]: c for c in conclusions(runs, rows)}
    assert set(found) == {"state_vs_torque", "torque_large_vs_small", "torque_on_state"}
    main = found["state_vs_torque"]
    assert main["a"] == [4, 5] and main["b"] == [7, 8] and (main["n_a"], main["n_b"]) == (6, 6)
    assert main["ratio"] == pytest.approx(10.0, rel=2e-14)
    assert main["ci_low"] > 1.0
    assert found["torque_large_vs_small"]["ratio"] == pytest.approx(1.0, rel=1e-14)
    text = write_conclusion(tmp_path, runs, rows)
    lines = text.splitlines()
    assert lines[0].startswith(
        "large state noise (scenarios 4, 5) raises the steady error over torque noise alone "
        "(scenarios 7, 8) by 10.0x (95 % CI "
    )
    assert lines[0].endswith("as the paper finds (section 8)")
    assert lines[1].startswith(
        "the larger torque noise (scenario 8) against the smaller (scenario 7): steady error "
        "ratio 1.00x"
    )
    assert "not resolved: the interval contains 1" in lines[1]
    assert "no significant effect, as the paper finds (section 7.2)" in lines[2]
    written = (tmp_path / CONCLUSION_FILE).read_text()
    assert all(line in written for line in lines) and "Note:" not in written  # 100 s runs
    # Without both sides there is nothing to conclude.
    alone = [r for r in runs if r.scenario.id in (0, 4)]
    assert conclusions(alone, rows) == []
    assert write_conclusion(tmp_path, alone, rows).startswith("No conclusion")


# ---------------------------------------------------------------------------------------------
# Campaigns.


def _metrics_by_key(path):
    """The reproducible part of each row (the timing metrics are wall time: left out)."""
    metrics = [m for m in METRICS if m not in TIMING_METRICS]
    return {
        row["run_key"]: (row["scenario"], row["seed"], row["status"], [row[m] for m in metrics])
        for row in _rows(path)
    }


@pytest.fixture(scope="module")
def local_campaign(tmp_path_factory):
    out = tmp_path_factory.mktemp("local")
    args = ["--scenarios", 4, 7, "--seeds", 2, "--duration", 1, "--jobs", 2, "--out", out]
    assert W.main([str(a) for a in args]) == 0
    return out


def test_campaign_files(local_campaign):
    rows = _rows(local_campaign / "campaign.csv")
    assert list(rows[0]) == RUN_COLUMNS and len(rows) == 4
    assert {(r["scenario"], r["seed"]) for r in rows} == {
        ("4", "1004"),
        ("4", "2004"),
        ("7", "1007"),
        ("7", "2007"),
    }
    assert all(r["status"] == "ok" and r["error"] == "" for r in rows)
    assert {r["delta_q"] for r in rows if r["scenario"] == "4"} == {"0.01"}
    stats = _rows(local_campaign / "statistics.csv")
    assert list(stats[0]) == STATISTICS_COLUMNS
    assert len(stats) == 2 * len(METRICS)
    # The statistics are those of the campaign rows.
    for scenario in ("4", "7"):
        values = [float(r["rms_e_steady"]) for r in rows if r["scenario"] == scenario]
        (s,) = [r for r in stats if r["scenario"] == scenario and r["metric"] == "rms_e_steady"]
        d = statistics.describe(values)
        assert int(s["count"]) == 2 and float(s["mean"]) == pytest.approx(np.mean(values))
        assert float(s["std"]) == pytest.approx(np.std(values, ddof=1), rel=1e-14)
        assert float(s["ci_high"]) == pytest.approx(d["ci_high"], rel=1e-14)
        assert float(s["ci_low"]) < float(s["mean"]) < float(s["ci_high"])
    conclusion = (local_campaign / "conclusion.md").read_text()
    assert "- large state noise (scenario 4) " in conclusion
    assert "torque noise alone (scenario 7)" in conclusion
    assert "95 % CI" in conclusion and "Welch" in conclusion and "n = 2 and 2 runs" in conclusion
    assert "Note: the steady window starts at 0.6 s" in conclusion  # 1 s runs: transient
    assert (local_campaign / DISTRIBUTION_FIGURE).stat().st_size > 10_000
    assert not (local_campaign / NOISE_FIGURE).exists()  # no noise grid
    assert not (local_campaign / "runs").exists()
    assert "seeds: 2" in (local_campaign / "campaign.yaml").read_text()


@pytest.mark.slow
def test_dask_local_cluster_gives_identical_runs(local_campaign, tmp_path, capsys):
    args = ["--scenarios", 4, 7, "--seeds", 2, "--duration", 1, "--out", tmp_path]
    code, out, err = _main(capsys, *args, "--dask", "local", "--jobs", 2)
    assert code == 0, err
    assert "on the Dask cluster at tcp://127.0.0.1:" in out and "(2 worker(s))" in out
    dask = _metrics_by_key(tmp_path / "campaign.csv")
    local = _metrics_by_key(local_campaign / "campaign.csv")
    assert dask == local  # same run keys, bit-identical metrics (exact float text)
    workers = {row["worker"] for row in _rows(tmp_path / "campaign.csv")}
    assert len(workers) >= 1 and all(":" in w for w in workers)


@pytest.mark.slow
def test_dask_scheduler_address(local_campaign, tmp_path, capsys):
    """--dask ADDRESS: an existing scheduler (here a LocalCluster's), with and without workers."""
    from dask.distributed import LocalCluster

    kwargs = dict(threads_per_worker=1, processes=True, dashboard_address=":0")
    with LocalCluster(n_workers=0, **kwargs) as empty:
        code, _, err = _main(
            capsys, "--scenarios", 4, "--seeds", 1, "--duration", 1, "--out", tmp_path / "none",
            "--dask", empty.scheduler_address, "--dask-timeout", 1,
        )  # fmt: skip
        assert code == 2 and len(err.strip().splitlines()) == 1
        assert "the scheduler has no worker after 1 s; start some with `dask worker tcp://" in err
    with LocalCluster(n_workers=1, **kwargs) as cluster:
        args = ["--scenarios", 4, 7, "--seeds", 2, "--duration", 1, "--out", tmp_path / "out"]
        code, out, err = _main(capsys, *args, "--dask", cluster.scheduler_address)
    assert code == 0, err
    assert f"on the Dask cluster at {cluster.scheduler_address} (1 worker(s))" in out
    assert _metrics_by_key(tmp_path / "out" / "campaign.csv") == _metrics_by_key(
        local_campaign / "campaign.csv"
    )


@pytest.mark.slow
def test_grid_and_saved_runs(tmp_path, capsys):
    args = ["--scenarios", 8, "--seeds", 2, "--duration", 1, "--jobs", 1, "--out", tmp_path]
    code, out, _ = _main(capsys, *args, "--scale-noise", 0.5, 2, "--kp", 10, 20, "--save-runs")
    assert code == 0
    rows = _rows(tmp_path / "campaign.csv")
    assert len(rows) == 2 * 2 * 2
    assert {(r["scale"], r["kp"], r["delta_u"]) for r in rows} == {
        ("0.5", "10.0", "0.005"),
        ("0.5", "20.0", "0.005"),
        ("2.0", "10.0", "0.02"),
        ("2.0", "20.0", "0.02"),
    }
    stats = _rows(tmp_path / "statistics.csv")
    assert len(stats) == 4 * len(METRICS)
    assert (tmp_path / NOISE_FIGURE).stat().st_size > 10_000
    saved = sorted((tmp_path / "runs").glob("scenario_8_seed_*.npz"))
    assert len(saved) == 8
    row = rows[0]
    results = load_results(
        tmp_path / "runs" / f"scenario_8_seed_{row['seed']}_{row['run_key']}.npz"
    )
    e = np.linalg.norm(results["e"], axis=1)
    assert float(row["final_e"]) == e[-1]  # the saved arrays are the run of the row
    assert np.abs(results["noise_u"]).max() <= float(row["delta_u"])


@pytest.mark.slow
def test_failed_runs_are_recorded_and_the_campaign_goes_on(tmp_path, capsys):
    config = tmp_path / "singular.yaml"
    # cond(Ḡ) ~ 10 at the start
    config.write_text("scenario_9: {controller: {max_condition_number: 2.0}}\n")
    out = tmp_path / "out"
    args = ["--config", config, "--scenarios", 9, 0, "--seeds", 2, "--duration", 1]
    args += ["--jobs", 2, "--out", out]
    code, stdout, _ = _main(capsys, *args)
    assert code == 1
    rows = _rows(out / "campaign.csv")
    failed = [r for r in rows if r["scenario"] == "9"]
    assert len(rows) == 4 and len(failed) == 2
    assert all(r["status"] == "failed" and "SingularityError" in r["error"] for r in failed)
    assert all(r["rms_e_steady"] == "" for r in failed)
    assert all(r["status"] == "ok" for r in rows if r["scenario"] == "0")
    stats = [r for r in _rows(out / "statistics.csv") if r["metric"] == "rms_e_steady"]
    assert [(s["scenario"], s["ok"], s["failed"], s["count"]) for s in stats] == [
        ("9", "0", "2", "0"),
        ("0", "2", "0", "2"),
    ]
    # A failed simulation is deterministic: done, unless --retry-failed.
    code, stdout, _ = _main(capsys, *args)
    assert code == 1 and "4 already in" in stdout and len(_rows(out / "campaign.csv")) == 4
    code, stdout, _ = _main(capsys, *args, "--retry-failed")
    assert code == 1 and "2 to run" in stdout and len(_rows(out / "campaign.csv")) == 6


class _FakeExecutor(Executor):
    """An executor that simulates nothing: each call gets a made-up ``evaluate`` report at
    once, except the calls of the seeds in ``lose``, whose worker "dies"."""

    def __init__(self, lose=()):
        self.lose = set(lose)
        self.calls = []

    def submit(self, fn, /, *args, **kwargs):
        assert fn is evaluate
        scenario, seed = args[:2]  # evaluate(scenario, seed, ...)
        self.calls.append((scenario.id, seed))
        future = Future()
        if seed in self.lose:
            future.set_exception(BrokenProcessPool("a process was terminated abruptly"))
        else:
            level = 1e-3 if scenario.id == 4 else 1e-4
            future.set_result(
                {
                    "status": "ok",
                    "metrics": {m: level * seed / 1000 for m in METRICS},
                    "error": "",
                    "wall_time": 0.5,
                    "cpu_time": 0.4,
                    "worker": "fake:1",
                }
            )
        return future


def test_a_lost_run_is_recorded_and_redone_on_resume(tmp_path):
    """A run whose worker died (the executor's future raises) is a ``lost`` row, with the error,
    while the others are kept; running the campaign again redoes that run only."""
    runs = plan(Campaign(scenarios=[4, 7], seeds=2, duration=1.0))
    lines = []
    executor = _FakeExecutor(lose={2007})
    result = run_campaign(
        runs=runs, out=tmp_path, executor=executor, figures=False, progress=lines.append
    )
    assert sorted(executor.calls) == [(4, 1004), (4, 2004), (7, 1007), (7, 2007)]
    assert not result["ok"] and result["ran"] == 4
    rows = _rows(tmp_path / "campaign.csv")
    (lost,) = [r for r in rows if r["status"] == LOST]
    assert (lost["scenario"], lost["seed"], lost["rms_e_steady"]) == ("7", "2007", "")
    assert lost["error"] == "BrokenProcessPool: a process was terminated abruptly"
    assert {r["status"] for r in rows if r is not lost} == {"ok"}
    assert any(": lost (nan s) BrokenProcessPool" in line for line in lines), lines

    executor = _FakeExecutor()
    result = run_campaign(
        runs=runs, out=tmp_path, executor=executor, figures=False, progress=lines.append
    )
    assert executor.calls == [(7, 2007)]
    assert result["ok"] and result["todo"] == result["ran"] == 1
    rows = _rows(tmp_path / "campaign.csv")
    assert len(rows) == 5 and rows[-1]["seed"] == "2007" and rows[-1]["status"] == "ok"
    stats = {
        r["scenario"]: r for r in _rows(tmp_path / "statistics.csv") if r["metric"] == "final_e"
    }
    assert (stats["7"]["ok"], stats["7"]["count"]) == ("2", "2")  # the lost row is superseded


def test_damaged_rows_are_reported_and_their_runs_redone(tmp_path):
    """A line of campaign.csv that is not UTF-8 or not a complete row (a disk error, a hand
    edit) is reported in one line and its run redone; every other row stays and resumes."""
    runs = plan(Campaign(scenarios=[4, 7], seeds=2, duration=1.0))
    run_campaign(runs=runs, out=tmp_path, executor=_FakeExecutor(), figures=False, progress=print)
    path = tmp_path / "campaign.csv"
    header, *lines = path.read_bytes().splitlines(keepends=True)
    seeds = [line.split(b",")[3] for line in lines]
    lines[0] = lines[0][:10] + b"\xff" + lines[0][11:]  # not UTF-8
    lines[2] = b",".join(lines[2].split(b",")[:-3]) + b"\n"  # cells missing
    path.write_bytes(header + b"".join(lines))
    notes, executor = [], _FakeExecutor()
    result = run_campaign(
        runs=runs, out=tmp_path, executor=executor, figures=False, progress=notes.append
    )
    assert sorted(seed for _, seed in executor.calls) == sorted(int(seeds[i]) for i in (0, 2))
    assert result["ok"] and result["todo"] == 2
    assert notes[0].endswith(
        "campaign.csv: 2 damaged line(s) left out (line 2, 4: not UTF-8 or not a complete row); "
        "their runs are simulated again"
    )
    assert "4 run(s) planned: 2 already in" in notes[1]
    rows = read_campaign(path)
    assert len(rows) == 4 and len({r["run_key"] for r in rows}) == 4


@pytest.mark.slow
def test_interrupted_campaign_resumes_without_redoing_runs(
    tmp_path, capsys, wait_for, interruptible
):
    out = tmp_path / "out"
    args = ["--scenarios", "0", "7", "--seeds", "4", "--duration", "1", "--jobs", "1"]
    args += ["--no-figures", "--out", str(out)]
    process = subprocess.Popen(
        SWEEP + args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    path = out / "campaign.csv"

    def two_rows():  # the header and two complete rows (each row is flushed as one line)
        return path.exists() and path.read_text().count("\n") >= 3

    wait_for(two_rows, process, what="two rows in campaign.csv")
    os.kill(process.pid, signal.SIGINT)
    _, stderr = process.communicate(timeout=60)
    assert process.returncode == 130, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    before = path.read_text()
    done = len(before.splitlines()) - 1
    assert 2 <= done < 8

    code, stdout, _ = _main(capsys, *args)
    assert code == 0
    assert f"{done} already in" in stdout and f"{8 - done} to run" in stdout
    assert stdout.count("] scenario ") == 8 - done  # the run counter: only the missing runs
    lines = [line for line in stdout.splitlines() if "] scenario " in line]
    assert all(" left" in line for line in lines[:-1]) and " left" not in lines[-1]  # the pace
    after = path.read_text()
    assert after.startswith(before)  # appended, the finished rows untouched
    rows = _rows(path)
    assert len(rows) == 8 and len({r["run_key"] for r in rows}) == 8

    # A damaged last line (a run killed mid-write) is dropped and that run redone; more seeds
    # extend the campaign with the new seeds only.
    lines = after.splitlines(keepends=True)
    path.write_text("".join(lines[:-1]) + lines[-1][:25])
    code, stdout, _ = _main(capsys, *args[:4], "5", *args[5:])
    assert code == 0 and "7 already in" in stdout and "3 to run" in stdout
    rows = _rows(path)
    assert len(rows) == 10 and len({r["run_key"] for r in rows}) == 10
    assert sorted(int(r["seed_index"]) for r in rows) == [0, 0, 1, 1, 2, 2, 3, 3, 4, 4]


# ---------------------------------------------------------------------------------------------
# Bad input.


@pytest.mark.parametrize(
    "args, message",
    [
        (["--scenarios", "4"], "--seeds is required"),
        (["--seeds", "0"], "--seeds must be a positive integer, got 0"),
        (["--seeds", "x"], "invalid int value: 'x'"),
        (["--seeds", "2", "--scenarios", "42"], "no scenario with id 42"),
        (["--seeds", "2", "--scale-noise", "-1"], "--scale-noise -1.0: the values must be"),
        (["--seeds", "2", "--kp", "0"], "--kp 0.0: the values must be finite numbers > 0"),
        (["--seeds", "2", "--kd", "5", "5"], "--kd lists 5.0 more than once"),
        (["--seeds", "2", "--duration", "-1"], "duration = -1.0"),
        (["--seeds", "2", "--jobs", "0"], "--jobs must be a positive integer, got 0"),
        (["--seeds", "2", "--seed", "-3"], "--seed must be an integer >= 0, got -3"),
        (["--seeds", "2", "--seed", str(2**32 - 1)], "seed = 4294968295"),
        (["--campaign", "/nonexistent/c.yaml"], "no such file (expected a campaign YAML file)"),
        (["--seeds", "1", "--config", "/nonexistent/s.yaml"], "/nonexistent/s.yaml"),
        (["--seeds", "1", "--dask-timeout", "0"], "--dask-timeout must be a number > 0"),
        (["--seeds", "1", "--dask-timeout", "inf"], "must be a number > 0 and finite, got inf"),
        (["--seeds", "1", "--laws", "pid"], "argument --laws: invalid choice: 'pid'"),
        (["--seeds", "1", "--laws", "joint_pd", "joint_pd"], "--laws lists 'joint_pd' more"),
    ],
)
def test_bad_input_exits_2_with_one_line(args, message, tmp_path, capsys):
    code, out, err = _main(capsys, *args, "--out", tmp_path / "out")
    assert code == 2
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert "Traceback" not in err
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


def test_campaign_file_that_is_not_a_mapping(tmp_path, capsys):
    campaign = tmp_path / "c.yaml"
    campaign.write_text("- 4\n- 7\n")
    code, _, err = _main(capsys, "--campaign", campaign, "--out", tmp_path / "out")
    assert code == 2 and "Traceback" not in err
    expected = "the top level is list [4, 7]; expected a plain mapping of the keys scenarios, seeds"
    assert expected in err


@pytest.mark.slow
def test_unreachable_scheduler_exits_2_with_one_line(tmp_path):
    result = subprocess.run(
        SWEEP
        + ["--scenarios", "4", "--seeds", "1", "--duration", "1", "--out", str(tmp_path)]
        + ["--dask", "tcp://127.0.0.1:1", "--dask-timeout", "1"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert lines[0].startswith(
        "python -m ffsat_drake.sweep: error: --dask tcp://127.0.0.1:1: no Dask scheduler "
        "reachable there within 1 s"
    )
    assert not (tmp_path / "campaign.csv").exists()


def test_dask_not_installed_exits_2(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "dask", None)  # import dask -> ImportError
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    code, _, err = _main(
        capsys, "--scenarios", 4, "--seeds", 1, "--dask", "local", "--out", tmp_path
    )
    assert code == 2 and len(err.strip().splitlines()) == 1
    assert "--dask needs Dask: pip install 'ffsat_drake[cluster]'" in err


def test_other_campaign_file_is_not_overwritten(tmp_path, capsys):
    (tmp_path / "campaign.csv").write_text("scenario,seed,whatever\n4,1,2\n")
    code, _, err = _main(capsys, "--scenarios", 4, "--seeds", 1, "--out", tmp_path)
    assert code == 2 and "has other columns than this version writes" in err
    assert (tmp_path / "campaign.csv").read_text() == "scenario,seed,whatever\n4,1,2\n"
