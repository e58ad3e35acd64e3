"""``python -m ffsat_drake.run``: simulates the paper's scenarios and writes the results contract
(DESIGN.md) — one ``scenario_<id>.npz`` per scenario, ``summary.csv``/``summary.md`` and the
figures — into ``--out``.

Scenarios run in parallel worker processes, each building its own diagram from a plain
``Scenario`` value. Every finished scenario is written at once (atomically), so a failed
scenario or an interrupted run (Ctrl-C) loses nothing that had finished.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import json
import os
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from ffsat_drake import cli
from ffsat_drake.compensation import COMPENSATIONS
from ffsat_drake.metrics import METRICS, summarize
from ffsat_drake.scenarios import (
    CONTROLLER_MODES,
    ConfigError,
    Scenario,
    load_scenarios,
    scenario_to_dict,
    select,
    validate,
)


def run_one(scenario: Scenario) -> dict:
    """Simulates one scenario; never raises for a failed simulation (the error is returned),
    so a worker's failure is recorded and the others go on."""
    from ffsat_drake.simulation import simulate

    start = time.perf_counter()
    try:
        results = simulate(scenario)
    except Exception as e:  # noqa: BLE001 - a failed scenario is data, not a crash
        return {
            "id": scenario.id,
            "status": "failed",
            "error": f"{type(e).__name__}: {e}",
            "wall_time": time.perf_counter() - start,
        }
    return {
        "id": scenario.id,
        "status": "ok",
        "results": results,
        "wall_time": time.perf_counter() - start,
    }


def save_results(path: Path, results: dict[str, np.ndarray]) -> None:
    """Writes one scenario's arrays as ``.npz``, atomically (temporary file, then rename)."""
    cli.write_atomically(path, lambda f: np.savez(f, **results))


def load_results(path: Path) -> dict[str, np.ndarray]:
    """Reads a ``scenario_<id>.npz`` back into a dict of arrays."""
    with np.load(path) as data:
        return {key: data[key] for key in data.files}


def _matching_results(path: Path, scenario: Scenario) -> dict | None:
    """The saved results at ``path`` if their metadata records this exact scenario."""
    try:
        results = load_results(path)
        meta = json.loads(str(results["meta"]))
    except (OSError, ValueError, KeyError):
        return None
    return results if meta.get("scenario") == scenario_to_dict(scenario) else None


def _summary_row(scenario: Scenario, outcome: dict, metrics: dict | None) -> dict:
    row = {
        "scenario": scenario.id,
        "status": outcome["status"],
        "delta_q": scenario.delta_q,
        "delta_v": scenario.delta_v,
        "delta_u": scenario.delta_u,
        "seed": scenario.seed,
    }
    row.update({key: (metrics or {}).get(key, float("nan")) for key in METRICS})
    row["wall_time"] = outcome.get("wall_time", float("nan"))
    row["error"] = outcome.get("error", "")
    return row


def write_summary(out: Path, rows: Sequence[dict]) -> str:
    """Writes ``summary.csv`` and ``summary.md`` (atomically) and returns the Markdown table."""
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
    cli.write_atomically(out / "summary.csv", write_csv, mode="w")
    cli.write_atomically(
        out / "summary.md",
        lambda f: f.write("# Summary\n\n" + markdown + "\n" + "\n".join(legend) + "\n"),
        mode="w",
    )
    return markdown


def run(
    *,
    scenarios: Sequence[Scenario],
    out: Path,
    jobs: int = 1,
    resume: bool = False,
    figures: bool = True,
    progress: Callable[[str], None] = print,
) -> tuple[list[dict], bool]:
    """Runs ``scenarios`` into ``out``; returns (summary rows, whether every scenario succeeded).

    A KeyboardInterrupt is re-raised after what finished has been written, with the summary
    marking the unfinished scenarios ``interrupted``.
    """
    from ffsat_drake import plots

    out.mkdir(parents=True, exist_ok=True)
    by_id = {s.id: s for s in scenarios}
    rows: dict[int, dict] = {}
    results: dict[int, dict] = {}

    def finish(scenario: Scenario, outcome: dict) -> None:
        with cli.interrupt_deferred():
            record(scenario, outcome)

    def record(scenario: Scenario, outcome: dict) -> None:
        metrics = None
        if "results" in outcome:
            results[scenario.id] = outcome["results"]
            metrics = summarize(outcome["results"], steady_fraction=scenario.steady_fraction)
            if outcome["status"] == "ok":
                save_results(out / f"scenario_{scenario.id}.npz", outcome["results"])
            if figures:
                plots.plot_errors(
                    scenario.id,
                    outcome["results"],
                    out / f"fig_errors_scenario_{scenario.id}.png",
                )
        rows[scenario.id] = _summary_row(scenario, outcome, metrics)
        write_summary(out, list(rows.values()))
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
        saved = _matching_results(out / f"scenario_{scenario.id}.npz", scenario) if resume else None
        if saved is None:
            todo.append(scenario)
        else:
            wall = json.loads(str(saved["meta"])).get("wall_time", float("nan"))
            finish(scenario, {"status": "resumed", "results": saved, "wall_time": wall})
    try:
        calls = [(scenario,) for scenario in todo]
        for i, outcome, lost in cli.map_unordered(
            run_one, calls, jobs=min(jobs, max(len(todo), 1))
        ):
            if lost is not None:  # the worker died: this scenario is failed, the others go on
                outcome = {
                    "status": "failed",
                    "error": f"worker lost: {type(lost).__name__}: {lost}",
                }
            finish(todo[i], outcome)
    except KeyboardInterrupt:
        for scenario in scenarios:
            if scenario.id not in rows:
                rows[scenario.id] = _summary_row(scenario, {"status": "interrupted"}, None)
        write_summary(out, list(rows.values()))
        raise
    finally:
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
    parser = cli.Parser(
        prog="python -m ffsat_drake.run",
        description=(
            "Simulate the paper's noise scenarios (Table 1) with the input-output decoupling "
            "controller and write results, a summary and the figures."
        ),
    )
    parser.add_argument(
        "--scenarios",
        type=int,
        nargs="+",
        metavar="ID",
        help="scenario ids to run (default: every scenario, 0-8 for the paper's)",
    )
    parser.add_argument(
        "--duration", type=float, metavar="S", help="simulated time per scenario [s] (100)"
    )
    parser.add_argument(
        "--seed",
        type=int,
        metavar="N",
        help="noise seed for every selected scenario (default: each scenario's own fixed seed)",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("results"), metavar="DIR", help="output folder (results)"
    )
    parser.add_argument(
        "--config",
        type=Path,
        metavar="FILE.yaml",
        help="YAML file whose scenarios extend or override the paper's (see README)",
    )
    parser.add_argument(
        "--controller",
        metavar="MODE",
        help=f"controller mode, one of {', '.join(CONTROLLER_MODES)} (sampled: 1 ms ZOH)",
    )
    parser.add_argument(
        "--compensation",
        metavar="NAME",
        help=f"noise compensation between the sensors and the controller, one of "
        f"{', '.join(COMPENSATIONS)} (default: each scenario's, none as in the paper)",
    )
    parser.add_argument(
        "--jobs",
        type=int,
        metavar="N",
        default=os.cpu_count() or 1,
        help="worker processes (default: the number of CPU cores)",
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
    return parser


def _configure(args: argparse.Namespace) -> list[Scenario]:
    """The scenarios the command line asks for, validated; raises ConfigError/UsageError."""
    if args.jobs < 1:
        raise cli.UsageError(f"--jobs must be a positive integer, got {args.jobs}")
    scenarios = load_scenarios(args.config)
    chosen = select(scenarios, args.scenarios) if args.scenarios else list(scenarios.values())
    overrides = {
        key: value
        for key, value in (
            ("duration", args.duration),
            ("seed", args.seed),
            ("controller", args.controller),
            ("compensation", args.compensation),
        )
        if value is not None
    }
    chosen = [dataclasses.replace(s, **overrides) for s in chosen]
    for scenario in chosen:
        validate(scenario)
    return chosen


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as e:  # --help, or a usage error already printed as one line
        return int(e.code or 0)
    from ffsat_drake.animation import AnimationPathError, check_html_path, record_animation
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
    except (
        ConfigError,
        cli.UsageError,
        ModelError,
        UnreachableTrajectoryError,
        AnimationPathError,
    ) as e:
        print(f"python -m ffsat_drake.run: error: {e}", file=sys.stderr)
        return cli.EXIT_USAGE
    if args.animation is not None:  # one scenario, in this process, with Meshcat
        scenario = scenarios[0]
        print(f"recording scenario {scenario.id} ({scenario.duration:g} s) into {args.animation}")
        try:
            record_animation(scenario, args.animation)
        except Exception as e:  # noqa: BLE001 - a failed simulation, reported as one line
            print(
                f"python -m ffsat_drake.run: error: scenario {scenario.id} failed: "
                f"{type(e).__name__}: {e}",
                file=sys.stderr,
            )
            return cli.EXIT_FAILED
        print(f"wrote {args.animation}")
        return cli.EXIT_OK
    print(
        f"running {len(scenarios)} scenario(s) on {min(args.jobs, len(scenarios))} process(es) "
        f"into {args.out}/",
        flush=True,
    )
    try:
        rows, ok = run(
            scenarios=scenarios,
            out=args.out,
            jobs=args.jobs,
            resume=args.resume,
            progress=lambda line: print(line, flush=True),
        )
    except KeyboardInterrupt:
        print(
            f"interrupted: finished scenarios are kept in {args.out}/ (summary.md lists them)",
            file=sys.stderr,
        )
        return cli.EXIT_INTERRUPTED
    print()
    print((args.out / "summary.md").read_text().split("\n\n", 1)[1].split("\n\n")[0])
    return cli.EXIT_OK if ok else cli.EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
