"""``python -m ffsat_drake.run``: simulates the paper's scenarios and writes the results (the
README lists them) — one ``scenario_<id>.npz`` per scenario, ``summary.csv``/``summary.md`` and the
figures — into ``--out``.

Scenarios run in parallel worker processes, each building its own diagram from a plain
``Scenario`` value. Every finished scenario is written at once (atomically), so a failed
scenario or an interrupted run (Ctrl-C) loses nothing that had finished.
"""

from __future__ import annotations

import argparse
import csv
import functools
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

from ffsat_drake import cli
from ffsat_drake.analysis.conclusions import compare, statement, transient_note
from ffsat_drake.analysis.metrics import METRICS, summarize
from ffsat_drake.campaigns.executors import (
    SimulatedTimes,
    interrupt_deferred,
    local_pool,
    map_unordered,
)
from ffsat_drake.config import (
    LAWS,
    ConfigError,
    IoDecoupling,
    Scenario,
    law_name,
    load_scenarios,
    select,
    validate,
    with_changes,
)
from ffsat_drake.io_decoupling import MODES
from ffsat_drake.results import matching_results, meta, save_results
from ffsat_drake.simulation import run_one
from ffsat_drake.util import write_atomically

PROG = "python -m ffsat_drake.run"


def _summary_row(scenario: Scenario, outcome: dict, metrics: dict | None) -> dict:
    row = {
        "scenario": scenario.id,
        "status": outcome["status"],
        "delta_q": scenario.noise.delta_q,
        "delta_v": scenario.noise.delta_v,
        "delta_u": scenario.noise.delta_u,
        "seed": scenario.seed,
    }
    row.update({key: (metrics or {}).get(key, float("nan")) for key in METRICS})
    row["wall_time"] = outcome.get("wall_time", float("nan"))
    row["error"] = outcome.get("error", "")
    return row


def conclusion_lines(rows: Sequence[dict], *, window_start: float) -> list[str]:
    """The paper's conclusions (``analysis.conclusions.compare``) from the steady-window RMS
    error of the successful scenarios in the summary ``rows``, one run each (the single-run
    rule), with the transient note if the window starts at ``window_start`` < 60 s."""
    values = {r["scenario"]: [r["rms_e_steady"]] for r in rows if r["status"] in ("ok", "resumed")}
    lines = [statement(c) for c in compare(values)]
    note = transient_note(window_start)
    return lines + [note] if lines and note else lines


def write_summary(out: Path, rows: Sequence[dict], *, window_start: float = 60.0) -> str:
    """Writes ``summary.csv`` and ``summary.md`` (atomically: the table, the metrics' legend
    and :func:`conclusion_lines`) and returns the Markdown table."""
    rows = sorted(rows, key=lambda r: r["scenario"])
    columns = list(rows[0]) if rows else ["scenario"]

    def write_csv(f):
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)

    def cell(value):
        return f"{value:.3g}" if isinstance(value, float) else str(value)

    lines = ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns)]
    lines += ["| " + " | ".join(cell(r[c]) for c in columns) + " |" for r in rows]
    legend = [f"- `{k}`: {desc} [{unit}]" for k, (desc, unit) in METRICS.items()]
    markdown = "\n".join(lines) + "\n"
    text = "# Summary\n\n" + markdown + "\n" + "\n".join(legend) + "\n"
    conclusions = conclusion_lines(rows, window_start=window_start)
    if conclusions:
        text += "\n## The paper's conclusions\n\n" + "".join(f"- {c}\n" for c in conclusions)
    write_atomically(out / "summary.csv", write_csv, mode="w")
    write_atomically(out / "summary.md", lambda f: f.write(text), mode="w")
    return markdown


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
    """Runs ``scenarios`` into ``out``; returns (summary rows, whether every scenario succeeded).
    ``progress`` gets a line per finished scenario; a live ``display`` (on a terminal) also
    shows each running scenario's simulated time and the time left. ``max_wall_time`` [s] > 0
    stops a scenario still running after it (``simulation.run_one``: status ``stopped``).

    A KeyboardInterrupt is re-raised after what finished has been written, with the summary
    marking the unfinished scenarios ``interrupted``.
    """
    from ffsat_drake.analysis import plots

    out.mkdir(parents=True, exist_ok=True)
    by_id = {s.id: s for s in scenarios}
    window_start = min((s.duration * s.steady_fraction for s in scenarios), default=60.0)
    rows: dict[int, dict] = {}
    results: dict[int, dict] = {}

    def finish(scenario: Scenario, outcome: dict) -> None:
        with interrupt_deferred():
            record(scenario, outcome)

    def record(scenario: Scenario, outcome: dict) -> None:
        metrics = None
        if "results" in outcome:
            results[scenario.id] = outcome["results"]
            metrics = summarize(outcome["results"], steady_fraction=scenario.steady_fraction)
            if outcome["status"] == "ok":
                save_results(out / f"scenario_{scenario.id}.npz", outcome["results"])
            if figures:
                plots.plot_all_errors(scenario.id, outcome["results"], out)
        rows[scenario.id] = _summary_row(scenario, outcome, metrics)
        write_summary(out, list(rows.values()), window_start=window_start)
        detail = (
            f"steady RMS |e| = {metrics['rms_e_steady']:.3e} m"
            if metrics
            else outcome.get("error", "")
        )
        progress(
            f"[{len(rows)}/{len(by_id)}] scenario {scenario.id}: {outcome['status']} "
            f"({outcome.get('wall_time', 0.0):.1f} s) {detail}"
        )

    todo = []
    for scenario in scenarios:
        saved = matching_results(out / f"scenario_{scenario.id}.npz", scenario) if resume else None
        if saved is None:
            todo.append(scenario)
        else:
            wall = meta(saved).get("wall_time", float("nan"))
            finish(scenario, {"status": "resumed", "results": saved, "wall_time": wall})
    live = display is not None and display.live
    jobs = min(jobs, max(len(todo), 1))
    total = sum(s.duration for s in scenarios)

    def redraw() -> None:
        running = {i: t for i, t in sorted(times.times.items()) if i not in rows}
        simulated = sum(by_id[i].duration for i in rows) + sum(running.values())
        extra = "  ".join(
            f"scenario {i} {t:.0f}/{by_id[i].duration:g} s" for i, t in running.items()
        )
        display.status(len(rows), len(by_id), extra, fraction=simulated / total)

    times = SimulatedTimes(redraw, shared=jobs > 1) if live else None
    try:
        calls = [(scenario, times.times if times else None) for scenario in todo]
        with local_pool(jobs) as executor:
            for i, outcome, lost in map_unordered(
                functools.partial(run_one, max_wall_time=max_wall_time)
                if max_wall_time
                else run_one,
                calls,
                executor=executor,
                on_wait=redraw if live else None,
            ):
                if lost is not None:  # the worker died: this scenario failed, the others go on
                    outcome = {
                        "status": "failed",
                        "error": f"worker lost: {type(lost).__name__}: {lost}",
                    }
                finish(todo[i], outcome)
    except KeyboardInterrupt:
        for scenario in scenarios:
            if scenario.id not in rows:
                rows[scenario.id] = _summary_row(scenario, {"status": "interrupted"}, None)
        write_summary(out, list(rows.values()), window_start=window_start)
        raise
    finally:
        if times is not None:
            times.close()
            display.close()
        if figures and results:
            shown = {i: results[i] for i in (0, 4, 8) if i in results} or dict(
                [next(iter(sorted(results.items())))]
            )
            plots.plot_xy_trajectory(shown, out / "fig_xy_trajectory.png")
            plots.plot_euler_angles(shown, out / "fig_euler_angles.png")
            plots.plot_scenarios_overview(
                {i: r for i, r in rows.items() if r["status"] != "failed"},
                out / "fig_scenarios_overview.png",
            )
    ok = all(r["status"] in ("ok", "resumed") for r in rows.values())
    return [rows[i] for i in sorted(rows)], ok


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
        help="skip scenarios whose saved results were made with the same configuration",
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
        if args.controller is not None and not isinstance(s.controller, IoDecoupling):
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
        scenarios = _configure(args)
        for scenario in scenarios:
            check_scenario(scenario)
        if args.animation is None:
            cli.check_out(args.out)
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
    print(
        f"running {len(scenarios)} scenario(s) on {min(args.jobs, len(scenarios))} process(es) "
        f"into {args.out}/",
        flush=True,
    )
    display = cli.Progress()
    try:
        rows, ok = run(
            scenarios=scenarios,
            out=args.out,
            jobs=args.jobs,
            resume=args.resume,
            progress=display.line,
            display=display,
            max_wall_time=args.max_wall_time,
        )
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
