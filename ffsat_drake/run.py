"""``python -m ffsat_drake.run``: simulates the paper's scenarios and writes the results (the
README lists them) — one ``scenario_<id>.npz`` per scenario, ``summary.csv``/``summary.md`` and the
figures — into ``--out``.

A run is a campaign of one seed per scenario (``campaigns.plan.single_runs``), through the
campaigns' runner: its pool, its store (``campaign.csv``: one row per finished scenario, keyed by
``campaigns.plan.run_key``), its interrupt handling and its folder lock. :class:`ScenarioFiles`
is what ``run`` writes beside the rows: each scenario's arrays and error figures as soon as it
finishes, and the report over every row of the folder — ``summary.csv``/``summary.md`` (one row
per scenario, of this command and of earlier ones in the same folder) and the paper's figures.
``--resume`` skips a scenario whose run key has an ``ok`` row and an intact ``.npz`` of that key.
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from ffsat_drake import cli
from ffsat_drake.analysis.conclusions import compare, statement, transient_note
from ffsat_drake.analysis.metrics import METRICS
from ffsat_drake.campaigns.executors import local_pool
from ffsat_drake.campaigns.folder import FolderInUse, OutputError, describe_os_error, folder_lock
from ffsat_drake.campaigns.plan import Run, single_runs
from ffsat_drake.campaigns.runner import CampaignFiles, run_campaign
from ffsat_drake.campaigns.store import CAMPAIGN_FILE, read_campaign, run_columns
from ffsat_drake.config import (
    LAWS,
    ConfigError,
    Scenario,
    law_name,
    load_scenarios,
    select,
    validate,
    with_changes,
)
from ffsat_drake.control import MODES
from ffsat_drake.results import load_results, save_results, saved_run_key, scenario_of
from ffsat_drake.util import write_atomically

PROG = "python -m ffsat_drake.run"
#: The statuses of a scenario whose results are in the folder.
DONE = ("ok", "resumed")
#: The columns of summary.csv, in order.
SUMMARY_COLUMNS = [
    "scenario",
    "status",
    "delta_q",
    "delta_v",
    "delta_u",
    "seed",
    *METRICS,
    "wall_time",
    "error",
]


def results_path(out: Path, scenario_id: int) -> Path:
    return out / f"scenario_{scenario_id}.npz"


def conclusion_lines(rows: Sequence[dict], *, window_start: float) -> list[str]:
    """The paper's conclusions (``analysis.conclusions.compare``) from the steady-window RMS
    error of the successful scenarios in the summary ``rows``, one run each (the single-run
    rule), with the transient note if the window starts at ``window_start`` < 60 s."""
    values = {r["scenario"]: [r["rms_e_steady"]] for r in rows if r["status"] in DONE}
    lines = [statement(c) for c in compare(values)]
    note = transient_note(window_start)
    return lines + [note] if lines and note else lines


def write_summary(out: Path, rows: Sequence[dict], *, window_start: float = 60.0) -> str:
    """Writes ``summary.csv`` and ``summary.md`` (atomically: the table, the metrics' legend
    and :func:`conclusion_lines`) of the summary ``rows`` (:data:`SUMMARY_COLUMNS`) and returns
    the Markdown table."""
    rows = sorted(rows, key=lambda r: r["scenario"])

    def write_csv(f):
        writer = csv.DictWriter(f, fieldnames=SUMMARY_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)

    def cell(value):
        return f"{value:.3g}" if isinstance(value, float) else str(value)

    lines = ["| " + " | ".join(SUMMARY_COLUMNS) + " |", "|" + "---|" * len(SUMMARY_COLUMNS)]
    lines += ["| " + " | ".join(cell(r[c]) for c in SUMMARY_COLUMNS) + " |" for r in rows]
    legend = [f"- `{k}`: {desc} [{unit}]" for k, (desc, unit) in METRICS.items()]
    markdown = "\n".join(lines) + "\n"
    text = "# Summary\n\n" + markdown + "\n" + "\n".join(legend) + "\n"
    conclusions = conclusion_lines(rows, window_start=window_start)
    if conclusions:
        text += "\n## The paper's conclusions\n\n" + "".join(f"- {c}\n" for c in conclusions)
    write_atomically(out / "summary.csv", write_csv, mode="w")
    write_atomically(out / "summary.md", lambda f: f.write(text), mode="w")
    return markdown


def _summary_row(row: Mapping, status: str) -> dict:
    """A summary row from a campaign.csv row (``status``: the summary's, e.g. "resumed")."""
    return {**{c: row[c] for c in SUMMARY_COLUMNS}, "status": status, "run_key": row["run_key"]}


def _interrupted_row(run: Run) -> dict:
    s = run.scenario
    row = {"scenario": s.id, "status": "interrupted", "seed": s.seed, "error": ""}
    row.update(delta_q=s.noise.delta_q, delta_v=s.noise.delta_v, delta_u=s.noise.delta_u)
    row.update({key: math.nan for key in (*METRICS, "wall_time")})
    return {**row, "run_key": run.key}


class ScenarioFiles(CampaignFiles):
    """``run``'s files beside the store: ``scenario_<id>.npz`` (its run key in ``meta``) and
    ``fig_errors_scenario_<id>*.png`` as each scenario finishes, and the report over the folder's
    rows (:meth:`summary`): summary.csv/summary.md and the paper's figures. With ``resume`` a
    scenario is done if its run key has an ``ok`` row and its ``.npz`` is intact and of that key;
    a damaged one is reported through ``progress`` and simulated again."""

    keep_results = True

    def __init__(self, *, resume: bool, figures: bool, progress: Callable[[str], None]):
        self._resume, self._figures, self._progress = resume, figures, progress
        self._runs: list[Run] = []
        self._resumed: set[str] = set()
        self._arrays: dict[str, dict | None] = {}  # run key -> its saved arrays (None: absent)

    def _saved(self, out: Path, scenario_id: int, key: str, *, then: str) -> dict | None:
        """The arrays of run ``key`` in ``scenario_<id>.npz`` (None if that file holds another
        run, or none; if it is damaged, reported with ``then``: what happens instead)."""
        if key not in self._arrays:
            path, results = results_path(out, scenario_id), None
            if path.exists():
                try:
                    results = load_results(path)
                    saved = saved_run_key(results)
                except Exception as e:  # noqa: BLE001 - BadZipFile, EOFError, ValueError, ...
                    detail = " ".join(f"{type(e).__name__}: {e}".split())
                    self._progress(f"note: {path} is damaged ({detail}); {then}")
                    saved = None
                results = results if saved == key else None
            self._arrays[key] = results
        return self._arrays[key]

    def done(self, out: Path, run: Run, row: dict) -> bool:
        if not self._resume or row["status"] != "ok":
            return False
        then = f"scenario {run.scenario.id} is simulated again"
        if self._saved(out, run.scenario.id, run.key, then=then) is None:
            return False
        self._resumed.add(run.key)
        return True

    def start(self, out: Path, runs: Sequence[Run]) -> None:
        self._runs = list(runs)

    def label(self, run: Run) -> str:
        return f"scenario {run.scenario.id}"

    def recorded(self, out: Path, run: Run, report: dict, rows: Sequence[dict]) -> None:
        from ffsat_drake.analysis import plots

        if "results" in report:
            save_results(results_path(out, run.scenario.id), report["results"], run_key=run.key)
            self._arrays[run.key] = report["results"]
            if self._figures:
                plots.plot_all_errors(run.scenario.id, report["results"], out)
        self._write_summary(out, self.summary(rows))

    def summary(self, rows: Sequence[dict], unfinished: Sequence[Run] = ()) -> list[dict]:
        """One summary row per scenario of the folder: for this command's scenarios their own
        run's row (status "resumed" if it was not run again, "interrupted" if it did not
        finish), for every other scenario the latest row of the store."""
        by_id = {row["scenario"]: _summary_row(row, row["status"]) for row in rows}
        for row in rows:
            if row["run_key"] in self._resumed:
                by_id[row["scenario"]] = _summary_row(row, "resumed")
        mine = {run.key: run for run in self._runs}
        for row in rows:  # this command's rows last: they win over earlier ones of their id
            if row["run_key"] in mine and row["run_key"] not in self._resumed:
                by_id[row["scenario"]] = _summary_row(row, row["status"])
        for run in unfinished:
            by_id[run.scenario.id] = _interrupted_row(run)
        return [by_id[i] for i in sorted(by_id)]

    def _write_summary(self, out: Path, summary: Sequence[dict]) -> str:
        starts = [
            scenario_of(results)["duration"] * scenario_of(results)["steady_fraction"]
            for results in (self._summary_arrays(out, summary)).values()
        ]
        return write_summary(out, summary, window_start=min(starts, default=60.0))

    def _summary_arrays(self, out: Path, summary: Sequence[dict]) -> dict[int, dict]:
        """The saved arrays of each successful summary row (by scenario id)."""
        arrays = {}
        for row in summary:
            if row["status"] in DONE:
                results = self._saved(
                    out, row["scenario"], row["run_key"], then="it is left out of the figures"
                )
                if results is not None:
                    arrays[row["scenario"]] = results
        return arrays

    def write(
        self, out: Path, runs: Sequence[Run], rows: Sequence[dict], *, unfinished: Sequence[Run]
    ) -> dict:
        from ffsat_drake.analysis import plots

        summary = self.summary(rows, unfinished)
        self._write_summary(out, summary)
        arrays = self._summary_arrays(out, summary)
        if self._figures and arrays:
            shown = {i: arrays[i] for i in (0, 4, 8) if i in arrays} or dict(
                [next(iter(sorted(arrays.items())))]
            )
            plots.plot_xy_trajectory(shown, out / "fig_xy_trajectory.png")
            plots.plot_euler_angles(shown, out / "fig_euler_angles.png")
            plots.plot_scenarios_overview(
                {r["scenario"]: r for r in summary if r["status"] != "failed"},
                out / "fig_scenarios_overview.png",
            )
        return {"summary": summary}


def run(
    *,
    scenarios: Sequence[Scenario],
    out: Path,
    jobs: int = 1,
    resume: bool = False,
    figures: bool = True,
    progress: Callable[[str], None] = print,
    display: cli.Progress | None = None,
    max_wall_time: float = 0.0,
) -> tuple[list[dict], bool]:
    """Runs ``scenarios`` into ``out``; returns (the summary rows of these scenarios, whether
    every one succeeded). ``progress`` gets a line per finished scenario; a live ``display``
    (on a terminal) also shows each running scenario's simulated time and the time left.
    ``max_wall_time`` [s] > 0 stops a scenario still running after it
    (``simulation.run_one``: status ``stopped``).

    A KeyboardInterrupt is re-raised after what finished has been written, with the summary
    marking the unfinished scenarios ``interrupted``; ``campaigns.folder.FolderInUse`` if
    another command uses ``out``, ``campaigns.folder.OutputError`` if a file cannot be written
    (what finished before is kept).
    """
    out = Path(out)
    if (out / "summary.csv").exists() and not (out / CAMPAIGN_FILE).exists():
        progress(
            f"note: {out} was written by a version before campaign.csv: its summary.csv is "
            "replaced by this command's and --resume finds nothing to skip"
        )
    files = ScenarioFiles(resume=resume, figures=figures, progress=progress)
    live = display is not None and display.live
    try:
        with local_pool(min(jobs, max(len(scenarios), 1))) as executor:
            result = run_campaign(
                runs=single_runs(scenarios),
                out=out,
                executor=executor,
                outputs=files,
                progress=progress,
                status=cli.runs_status(display, files.label) if live else None,
                max_wall_time=max_wall_time,
            )
    finally:
        if live:
            display.close()
    ids = {s.id for s in scenarios}
    summary = [row for row in result["summary"] if row["scenario"] in ids]
    return [{c: row[c] for c in SUMMARY_COLUMNS} for row in summary], result["ok"]


def _parser() -> argparse.ArgumentParser:
    parser = cli.make_parser(
        prog=PROG,
        description=(
            "Simulate the paper's noise scenarios (Table 1) with the input-output decoupling "
            "controller (or a baseline law, --law) and write results, a summary and the figures."
        ),
        out="results",
    )
    parser.add_argument(
        "--seed",
        type=int,
        metavar="N",
        help="noise seed for every selected scenario (default: each scenario's own fixed seed)",
    )
    parser.add_argument(
        "--controller",
        choices=MODES,
        help="controller mode (default: each scenario's, sampled: a 1 ms zero-order hold)",
    )
    parser.add_argument(
        "--law",
        choices=list(LAWS),
        help="the control law (default: each scenario's, the paper's io_decoupling; the others "
        "are the field's baselines, with their stated default gains, always sampled)",
    )
    parser.add_argument(
        "--resume",
        action="store_true",
        help="skip scenarios already run with the same configuration (their run key in "
        "DIR/campaign.csv, with an intact scenario_<id>.npz of that run)",
    )
    parser.add_argument(
        "--animation",
        type=Path,
        metavar="FILE.html",
        help=(
            "instead of the normal run: simulate only the first selected scenario with a Meshcat "
            "3D visualiser and write its replay as one standalone HTML page (no --out results; "
            "the folder must exist)"
        ),
    )
    parser.add_argument(
        "--allow-mesh-dir",
        type=Path,
        action="append",
        default=[],
        metavar="DIR",
        help="with --animation: a folder whose mesh files the page may embed besides the "
        "model's own folder and package (repeatable); a mesh elsewhere is refused",
    )
    return parser


def _configure(args: argparse.Namespace) -> list[Scenario]:
    """The scenarios the command line asks for, validated; raises ConfigError/UsageError."""
    cli.check_jobs(args.jobs)
    cli.check_max_wall_time(args.max_wall_time)
    scenarios = load_scenarios(args.config, robot=args.robot or "paper")
    chosen = select(scenarios, args.scenarios) if args.scenarios else list(scenarios.values())
    changed = [
        validate(
            with_changes(
                s,
                duration=args.duration,
                seed=args.seed,
                law=args.law,
                mode=args.controller,
                compensation=args.compensation,
            )
        )
        for s in chosen
    ]
    for s in changed:
        if args.controller is not None and not s.controller.has_modes:
            raise cli.UsageError(
                f"--controller {args.controller}: only the io_decoupling law has modes; "
                f"{law_name(s.controller)} always runs sampled at its period"
            )
    return changed


@cli.stoppable
def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as e:  # --help, or a usage error already printed as one line
        return int(e.code or 0)
    try:  # the files first: bad input is refused before the simulation's modules load
        scenarios = _configure(args)
    except (ConfigError, cli.UsageError) as e:
        return cli.error_line(PROG, e)
    from ffsat_drake.animation import (
        AnimationPathError,
        check_html_path,
        check_meshes,
        record_animation,
    )
    from ffsat_drake.plant import ModelError
    from ffsat_drake.simulation import check_scenario
    from ffsat_drake.trajectory import UnreachableTrajectoryError

    try:
        for scenario in scenarios:
            check_scenario(scenario)
        if args.animation is None:
            cli.check_out(args.out)
            wheels = any(s.reaction_wheels.axes for s in scenarios)
            target = any(s.target.present for s in scenarios)
            columns = run_columns(wheels=wheels, target=target)
            read_campaign(args.out / CAMPAIGN_FILE, columns)  # a --vary's?
        else:
            check_html_path(args.animation)
            check_meshes(scenarios[0], args.allow_mesh_dir)
    except (
        ConfigError,
        cli.UsageError,
        ModelError,
        UnreachableTrajectoryError,
        AnimationPathError,
    ) as e:
        return cli.error_line(PROG, e)
    if args.animation is not None:  # one scenario, in this process, with Meshcat
        scenario = scenarios[0]
        print(f"recording scenario {scenario.id} ({scenario.duration:g} s) into {args.animation}")
        try:
            record_animation(scenario, args.animation, allowed_mesh_dirs=args.allow_mesh_dir)
        except Exception as e:  # noqa: BLE001 - a failed simulation, reported as one line
            what = f"scenario {scenario.id} failed: {type(e).__name__}: {e}"
            return cli.error_line(PROG, what, code=cli.EXIT_FAILED)
        print(f"wrote {args.animation}")
        return cli.EXIT_OK
    display = cli.Progress()
    try:
        with folder_lock(args.out, note=display.line):  # before a word of output
            print(
                f"running {len(scenarios)} scenario(s) on {min(args.jobs, len(scenarios))} "
                f"process(es) into {args.out}/",
                flush=True,
            )
            _, ok = run(
                scenarios=scenarios,
                out=args.out,
                jobs=args.jobs,
                resume=args.resume,
                progress=display.line,
                display=display,
                max_wall_time=args.max_wall_time,
            )
    except FolderInUse as e:
        return cli.error_line(PROG, e)
    except OutputError as e:
        return cli.error_line(PROG, e, code=cli.EXIT_FAILED)
    except OSError as e:  # outside the runs (the lock file, the terminal): one line too
        return cli.error_line(PROG, describe_os_error(e), code=cli.EXIT_FAILED)
    except KeyboardInterrupt as e:
        print(
            f"interrupted: finished scenarios are kept in {args.out}/ (summary.md lists them)",
            file=sys.stderr,
        )
        return cli.exit_code(e)
    print()
    print((args.out / "summary.md").read_text().split("\n\n", 1)[1].split("\n\n")[0])
    return cli.EXIT_OK if ok else cli.EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main(command=True))
