"""The campaign loop: every planned run not yet in the store, on an executor, each row written as
it finishes, then the report.
"""

from __future__ import annotations

import functools
import time
from collections.abc import Callable, Sequence
from concurrent.futures import Executor
from pathlib import Path

from ffsat_drake.campaigns.executors import (
    SimulatedTimes,
    evaluate,
    interrupt_deferred,
    lost,
    map_unordered,
)
from ffsat_drake.campaigns.plan import Campaign, Run, campaign_yaml, varied_paths
from ffsat_drake.campaigns.report import varying, write_outputs
from ffsat_drake.campaigns.store import (
    CAMPAIGN_FILE,
    DONE_STATUSES,
    CampaignWriter,
    latest_rows,
    read_campaign,
    row_of,
    run_columns,
)
from ffsat_drake.results import save_results
from ffsat_drake.util import format_duration, write_atomically


def _write_campaign_yaml(out: Path, campaign: Campaign) -> None:
    write_atomically(out / "campaign.yaml", lambda f: f.write(campaign_yaml(campaign)), mode="w")


def run_campaign(
    *,
    runs: Sequence[Run],
    out: Path,
    executor: Executor | None = None,
    retry_failed: bool = False,
    save_runs: bool = False,
    figures: bool = True,
    campaign: Campaign | None = None,
    progress: Callable[[str], None] = print,
    status: Callable[[int, int, list], None] | None = None,
    max_wall_time: float = 0.0,
) -> dict:
    """Runs the ``runs`` not yet in ``out/campaign.csv`` on ``executor`` (None: in this
    process; see ``executors.map_unordered``), appending each row as it finishes, then writes
    the statistics, conclusion and figures. Returns {"rows", "todo", "ran", "ok", "statistics",
    "conclusion", "wall_time"}. A KeyboardInterrupt is re-raised after the finished rows and
    the statistics so far are written. ``campaign``, if given, is saved as campaign.yaml.

    ``progress`` gets a line per finished run. For a live display, ``status(done, todo,
    running)`` is called while the runs go on, ``running`` a list of (run, simulated time) of
    the runs under way (local processes or this one: a Dask worker cannot write back).
    ``max_wall_time`` [s] > 0 stops a run still going after it (status ``stopped``, redone on
    resume as a lost run is: the budget, not the configuration, ended it)."""
    start = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    path = out / CAMPAIGN_FILE
    columns = run_columns(varied_paths(runs))
    rows = read_campaign(path, columns)
    done_statuses = ("ok",) if retry_failed else DONE_STATUSES
    latest = latest_rows(runs, rows)
    todo = [r for r in runs if r.key not in latest or latest[r.key]["status"] not in done_statuses]
    others = len({row["run_key"] for row in rows} - {r.key for r in runs})
    progress(
        f"{len(runs)} run(s) planned: {len(runs) - len(todo)} already in {path}, "
        f"{len(todo)} to run"
        + (f" ({others} other run(s) in the file are not part of this campaign)" if others else "")
    )
    varying_names = varying(runs)
    ran = 0
    writer = CampaignWriter(path, columns)
    if campaign is not None:  # first, so that a killed campaign's folder still says what it is
        _write_campaign_yaml(out, campaign)
    times = None
    try:
        by_key, finished = {run.key: run for run in todo}, set()

        def on_wait() -> None:
            running = [
                (by_key[key], t)
                for key, t in list(times.times.items())
                if key in by_key and key not in finished
            ]
            status(ran, len(todo), running)

        times = SimulatedTimes(on_wait, shared=executor is not None) if status else None
        shared = times.times if times else None
        calls = [(run.scenario, run.scenario.seed, save_runs, shared, run.key) for run in todo]

        loop_start = time.perf_counter()
        for i, report, error in map_unordered(
            functools.partial(evaluate, max_wall_time=max_wall_time) if max_wall_time else evaluate,
            calls,
            executor=executor,
            on_wait=on_wait if status else None,
        ):
            run = todo[i]
            report = report if error is None else lost(error)
            row = row_of(run, report)
            with interrupt_deferred():
                writer.write(row)
                rows.append(row)
                if save_runs and "results" in report:
                    runs_dir = out / "runs"
                    runs_dir.mkdir(exist_ok=True)
                    save_results(
                        runs_dir / f"scenario_{run.scenario.id}_seed_{run.scenario.seed}_"
                        f"{run.key}.npz",
                        report["results"],
                    )
            ran += 1
            finished.add(run.key)
            grid = "".join(f" {name} {run.point[name]}" for name in varying_names)
            detail = (
                f"rms_e_steady = {row['rms_e_steady']:.3e} m"
                if report["status"] == "ok"
                else report["error"]
            )
            left = len(todo) - ran  # at the pace so far (every worker busy)
            pace = (time.perf_counter() - loop_start) / ran
            progress(
                f"[{ran}/{len(todo)}] scenario {run.scenario.id} seed {run.scenario.seed}{grid}: "
                f"{report['status']} ({report['wall_time']:.1f} s) {detail}"
                + (f"; ~{format_duration(left * pace)} left" if left else "")
            )
    finally:
        if times is not None:
            times.close()
        writer.close()
        written = write_outputs(out, runs, rows, figures=figures)
        if campaign is not None:
            _write_campaign_yaml(out, campaign)
    latest = latest_rows(runs, rows)
    ok = len(latest) == len(runs) and all(r["status"] == "ok" for r in latest.values())
    return {
        "rows": rows,
        "todo": len(todo),
        "ran": ran,
        "ok": ok,
        "wall_time": time.perf_counter() - start,
        **written,
    }
