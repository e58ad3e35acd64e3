"""The campaign loop: every planned run not yet done in the store, on an executor, each row
written as it finishes, then the report; for ``sweep`` (:class:`CampaignFiles`) and ``run`` (a
campaign of one seed per scenario, with its own files: ``run.ScenarioFiles``) alike.

The output folder is locked for the whole loop (``campaigns.folder``: one command per folder);
damaged lines of campaign.csv are reported and their runs redone; a file that cannot be written
(a full disk) stops the loop with one :class:`~ffsat_drake.campaigns.folder.OutputError`, after
every finished run's row is on disk.
"""

from __future__ import annotations

import contextlib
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
from ffsat_drake.campaigns.folder import OutputError, describe_os_error, folder_lock
from ffsat_drake.campaigns.plan import Campaign, Run, campaign_yaml
from ffsat_drake.campaigns.report import varying, write_outputs
from ffsat_drake.campaigns.store import (
    CAMPAIGN_FILE,
    DONE_STATUSES,
    CampaignWriter,
    campaign_columns,
    damaged_note,
    latest_rows,
    read_store,
    row_of,
)
from ffsat_drake.results import save_results
from ffsat_drake.util import format_duration, write_atomically


class CampaignFiles:
    """What a campaign writes beside campaign.csv, and which stored runs count as done. This
    class is ``sweep``'s: statistics.csv, conclusion.md and the figures (``campaigns.report``),
    campaign.yaml (``campaign``, if given) and with ``save_runs`` each run's arrays in runs/;
    a stored ``ok`` or ``failed`` run is done (``ok`` only with ``retry_failed``)."""

    def __init__(
        self,
        *,
        retry_failed: bool = False,
        save_runs: bool = False,
        figures: bool = True,
        campaign: Campaign | None = None,
    ):
        self._done_statuses = ("ok",) if retry_failed else DONE_STATUSES
        self.keep_results = save_runs  # whether the workers send each run's arrays back
        self._figures = figures
        self._campaign = campaign
        self._varying: list[str] = []

    def done(self, out: Path, run: Run, row: dict) -> bool:
        """Is ``run``, whose latest row in the store is ``row``, done (not run again)?"""
        return row["status"] in self._done_statuses

    def start(self, out: Path, runs: Sequence[Run]) -> None:
        """Before the first run: campaign.yaml, so that a killed campaign's folder says what it
        is."""
        self._varying = varying(runs)
        self._write_campaign_yaml(out)

    def label(self, run: Run) -> str:
        """The run in a progress line."""
        grid = "".join(f" {name} {run.point[name]}" for name in self._varying)
        return f"scenario {run.scenario.id} seed {run.scenario.seed}{grid}"

    def recorded(self, out: Path, run: Run, report: dict, rows: Sequence[dict]) -> None:
        """A finished run's own files, after its row (the last of ``rows``) is in the store."""
        if self.keep_results and "results" in report:
            runs_dir = out / "runs"
            runs_dir.mkdir(exist_ok=True)
            name = f"scenario_{run.scenario.id}_seed_{run.scenario.seed}_{run.key}.npz"
            save_results(runs_dir / name, report["results"])

    def write(
        self, out: Path, runs: Sequence[Run], rows: Sequence[dict], *, unfinished: Sequence[Run]
    ) -> dict:
        """The report from the rows so far (``unfinished``: the runs this loop did not get
        to, interrupted); its values are part of :func:`run_campaign`'s result."""
        written = write_outputs(out, runs, rows, figures=self._figures)
        self._write_campaign_yaml(out)
        return written

    def _write_campaign_yaml(self, out: Path) -> None:
        if self._campaign is not None:
            text = campaign_yaml(self._campaign, folder=out)
            write_atomically(out / "campaign.yaml", lambda f: f.write(text), mode="w")


def run_campaign(
    *,
    runs: Sequence[Run],
    out: Path,
    executor: Executor | None = None,
    retry_failed: bool = False,
    save_runs: bool = False,
    figures: bool = True,
    campaign: Campaign | None = None,
    outputs: CampaignFiles | None = None,
    progress: Callable[[str], None] = print,
    status: Callable[[int, int, list], None] | None = None,
    max_wall_time: float = 0.0,
) -> dict:
    """Runs the ``runs`` not done in ``out/campaign.csv`` on ``executor`` (None: in this
    process; see ``executors.map_unordered``), appending each row as it finishes, then writes
    the report: ``outputs``' (default: :class:`CampaignFiles` of ``retry_failed``,
    ``save_runs``, ``figures`` and ``campaign``, the sweep's statistics, conclusion and
    figures; those four are ignored with ``outputs``). Returns
    {"rows", "todo", "ran", "ok", "wall_time", and the report's values}.

    ``out`` is locked meanwhile (``folder.FolderInUse`` if another command holds it). A
    KeyboardInterrupt is re-raised after the finished rows and the report so far are written;
    a file that cannot be written (a full disk) stops the runs: ``folder.OutputError`` once the
    report has been written as far as it can.

    ``progress`` gets a line per finished run. For a live display, ``status(done, todo,
    running)`` is called while the runs go on, ``running`` a list of (run, simulated time) of
    the runs under way (local processes or this one: a Dask worker cannot write back).
    ``max_wall_time`` [s] > 0 stops a run still going after it (status ``stopped``, redone on
    resume as a lost run is: the budget, not the configuration, ended it)."""
    start = time.perf_counter()
    if outputs is None:
        outputs = CampaignFiles(
            retry_failed=retry_failed, save_runs=save_runs, figures=figures, campaign=campaign
        )
    with contextlib.ExitStack() as stack:
        try:
            stack.enter_context(folder_lock(out, note=progress))
        except OSError as e:
            raise OutputError(f"cannot use {out}: {describe_os_error(e)}", e) from None
        result = _loop(runs, out, executor, outputs, progress, status, max_wall_time)
    return {**result, "wall_time": time.perf_counter() - start}


def _loop(runs, out, executor, outputs, progress, status, max_wall_time) -> dict:
    path = out / CAMPAIGN_FILE
    columns = campaign_columns(runs)
    rows, damaged = read_store(path, columns)
    if damaged:
        progress(damaged_note(path, damaged))
    latest = latest_rows(runs, rows)
    todo = [r for r in runs if r.key not in latest or not outputs.done(out, r, latest[r.key])]
    others = len({row["run_key"] for row in rows} - {r.key for r in runs})
    progress(
        f"{len(runs)} run(s) planned: {len(runs) - len(todo)} already in {path}, "
        f"{len(todo)} to run"
        + (f" ({others} other run(s) in the file are not part of this campaign)" if others else "")
    )
    ran, finished, failure = 0, set(), None
    by_key = {run.key: run for run in todo}
    times = writer = None
    try:
        writer = CampaignWriter(path, columns)
        outputs.start(out, runs)

        def on_wait() -> None:
            running = [
                (by_key[key], t)
                for key, t in list(times.times.items())
                if key in by_key and key not in finished
            ]
            status(ran, len(todo), running)

        times = SimulatedTimes(on_wait, shared=executor is not None) if status else None
        shared = times.times if times else None
        keep = outputs.keep_results
        calls = [(run.scenario, run.scenario.seed, keep, shared, run.key) for run in todo]
        loop_start = time.perf_counter()
        task = (
            functools.partial(evaluate, max_wall_time=max_wall_time) if max_wall_time else evaluate
        )
        results = map_unordered(task, calls, executor=executor, on_wait=on_wait if status else None)
        with contextlib.closing(results):  # an error or Ctrl-C here stops the workers at once
            for i, report, error in results:
                run = todo[i]
                report = report if error is None else lost(error)
                row = row_of(run, report)
                with interrupt_deferred():
                    writer.write(row)
                    rows.append(row)
                    ran += 1
                    finished.add(run.key)
                    outputs.recorded(out, run, report, rows)
                detail = (
                    f"steady RMS |e| = {row['rms_e_steady']:.3e} m"
                    if report["status"] == "ok"
                    else report["error"]
                )
                left = len(todo) - ran  # at the pace so far (every worker busy)
                pace = (time.perf_counter() - loop_start) / ran
                progress(
                    f"[{ran}/{len(todo)}] {outputs.label(run)}: {report['status']} "
                    f"({report['wall_time']:.1f} s) {detail}"
                    + (f"; ~{format_duration(left * pace)} left" if left else "")
                )
    except OSError as e:  # a full disk, an unwritable file: what finished is in the store
        failure = e
    finally:
        if times is not None:
            times.close()
        if writer is not None:
            with contextlib.suppress(OSError):  # every row is flushed as it is written
                writer.close()
        unfinished = [r for r in todo if r.key not in finished]
        written = {}
        try:
            written = outputs.write(out, runs, rows, unfinished=unfinished)
        except OSError as e:
            failure = failure or e
    if failure is not None:
        done = sum(r["status"] == "ok" for r in latest_rows(runs, rows).values())
        raise OutputError(
            f"cannot write {describe_os_error(failure)}; stopped: every finished run is kept "
            f"in {path} ({done} of {len(runs)} done, {len(unfinished)} not run)",
            failure,
        )
    latest = latest_rows(runs, rows)
    ok = len(latest) == len(runs) and all(r["status"] == "ok" for r in latest.values())
    return {"rows": rows, "todo": len(todo), "ran": ran, "ok": ok, **written}


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "CampaignFiles",
    "run_campaign",
]
