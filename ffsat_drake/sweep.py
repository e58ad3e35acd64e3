"""``python -m ffsat_drake.sweep``: Monte Carlo campaigns — each chosen scenario for N noise seeds,
optionally over a grid of noise scales, gains and any scenario field (``--vary PATH=V1,V2``) —
with statistics, figures and the paper's conclusion as a statistical statement, on local
processes or a Dask cluster (``ffsat_drake.campaigns``: the plan and its seeds, the store, the
report).

Files in ``--out DIR``:

- ``campaign.csv``: one row per finished run, appended and flushed as each run finishes; running
  the same command again resumes an interrupted campaign (``campaigns.store``).
- ``statistics.csv``, ``conclusion.md`` and the figures (``campaigns.report``).
- ``campaign.yaml``: the effective campaign (reusable with ``--campaign``).
- ``runs/scenario_<id>_seed_<seed>_<run_key>.npz`` (the run's arrays) with ``--save-runs``.

The folder is locked while the campaign runs (``campaigns.folder``: a second command on it is
refused); a file that cannot be written (a full disk) stops it with one line and exit code 1.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import sys
from collections.abc import Sequence
from pathlib import Path

from ffsat_drake import cli
from ffsat_drake.campaigns.executors import dask_client, local_pool
from ffsat_drake.campaigns.folder import (
    FolderInUse,
    OutputError,
    describe_os_error,
    folder_lock,
)
from ffsat_drake.campaigns.plan import (
    SEED_STRIDE,
    Campaign,
    load_campaign,
    parse_vary,
    plan,
    varied_paths,
)
from ffsat_drake.campaigns.report import CONCLUSION_FILE, statistics_table
from ffsat_drake.campaigns.runner import run_campaign
from ffsat_drake.campaigns.store import CAMPAIGN_FILE, campaign_columns, read_campaign
from ffsat_drake.config import LAWS, ConfigError

PROG = "python -m ffsat_drake.sweep"


def _parser() -> argparse.ArgumentParser:
    parser = cli.make_parser(
        prog=PROG,
        description=(
            "Monte Carlo campaign: each scenario for N noise seeds, optionally over a grid of "
            "noise scales and gains, with statistics (mean, std, 95 % CI), figures and the "
            "paper's conclusion as a statistical statement. Runs already in DIR/campaign.csv "
            "are not redone."
        ),
        out="campaign",
    )
    parser.add_argument(
        "--seeds",
        type=int,
        metavar="N",
        help="number of noise seeds per scenario and grid point (required)",
    )
    parser.add_argument(
        "--seed",
        type=int,
        metavar="BASE",
        help=f"base seed: seed k = BASE + {SEED_STRIDE}·k for every scenario "
        f"(default: the scenario's own seed + {SEED_STRIDE}·k)",
    )
    parser.add_argument(
        "--scale-noise",
        type=float,
        nargs="+",
        metavar="S",
        help="noise scales: each multiplies delta_q, delta_v, delta_u (1)",
    )
    parser.add_argument(
        "--kp", type=float, nargs="+", metavar="KP", help="Kp grid (default: each scenario's own)"
    )
    parser.add_argument(
        "--kd", type=float, nargs="+", metavar="KD", help="Kd grid (default: each scenario's own)"
    )
    parser.add_argument(
        "--laws",
        nargs="+",
        choices=list(LAWS),
        metavar="LAW",
        help=f"control laws, each run on every scenario and seed ({', '.join(LAWS)}; default: "
        "each scenario's own, the paper's io_decoupling); with more than one, conclusion.md "
        "compares them and fig_laws_*.png show each metric",
    )
    parser.add_argument(
        "--vary",
        action="append",
        metavar="PATH=V1,V2,...",
        help="a grid over any scenario field, named by its dotted path (measurement_delay, "
        "noise.delta_v, joint_sensor.ticks_per_revolution, controller.kp, "
        "robot.end_effectors.0.trajectory.radius, ...), the values parsed to its type; "
        "repeat it for a grid of several fields; the results get a column per path, and with "
        "one path fig_vary_<path>_<metric>.png",
    )
    parser.add_argument(
        "--campaign",
        type=Path,
        metavar="FILE.yaml",
        help="YAML file with the fields above (scenarios, seeds, seed, "
        "scale_noise, kp, kd, duration, compensation, config, robot, laws, vary); the command "
        "line overrides it",
    )
    parser.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run on the Dask scheduler at ADDRESS (e.g. tcp://host:8786), or "
        "'local' for a LocalCluster of --jobs workers on this machine",
    )
    parser.add_argument(
        "--dask-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="seconds to wait for the scheduler and a worker (10)",
    )
    parser.add_argument(
        "--save-runs", action="store_true", help="also save each run's arrays in DIR/runs/"
    )
    parser.add_argument(
        "--retry-failed",
        action="store_true",
        help="redo runs recorded as failed (by default only lost runs are redone)",
    )
    parser.add_argument("--no-figures", action="store_true", help="skip the figures")
    return parser


def _campaign_from_args(args: argparse.Namespace) -> Campaign:
    campaign = load_campaign(args.campaign) if args.campaign else Campaign()
    names = (
        "scenarios",
        "seeds",
        "seed",
        "scale_noise",
        "kp",
        "kd",
        "duration",
        "compensation",
        "robot",
        "laws",
    )
    for name in names:
        value = getattr(args, name)
        if value is not None:
            setattr(campaign, name, value)
    if args.config is not None:
        campaign.config = str(Path(args.config).expanduser().absolute())
    if args.vary is not None:  # replaces the file's vary, as the other options do
        campaign.vary = parse_vary(args.vary)
    return campaign


@cli.stoppable
def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as e:  # --help, or a usage error already printed as one line
        return int(e.code or 0)
    try:  # the files first: bad input is refused before the simulation's modules load
        cli.check_jobs(args.jobs)
        cli.check_max_wall_time(args.max_wall_time)
        if not 0 < args.dask_timeout < math.inf:
            raise cli.UsageError(
                f"--dask-timeout must be a number > 0 and finite, got {args.dask_timeout}"
            )
        campaign = _campaign_from_args(args)
        runs = plan(campaign)
    except (ConfigError, cli.UsageError) as e:
        return cli.error_line(PROG, e)
    from ffsat_drake.plant import ModelError
    from ffsat_drake.simulation import check_scenario
    from ffsat_drake.trajectory import UnreachableTrajectoryError

    try:
        checked = set()
        for run in runs:  # once per scenario and vary point (a varied path may move the model)
            if (run.scenario.id, run.varied) not in checked:
                check_scenario(run.scenario)
                checked.add((run.scenario.id, run.varied))
        cli.check_out(args.out)
        read_campaign(args.out / CAMPAIGN_FILE, campaign_columns(runs))  # before work
    except (ConfigError, cli.UsageError, ModelError, UnreachableTrajectoryError) as e:
        return cli.error_line(PROG, e)

    with contextlib.ExitStack() as stack:
        try:  # the folder first: a second command on it is refused before a cluster starts
            stack.enter_context(folder_lock(args.out))
        except FolderInUse as e:
            return cli.error_line(PROG, e)
        except OSError as e:
            return cli.error_line(PROG, f"--out {str(args.out)!r}: {describe_os_error(e)}")
        try:
            if args.dask:
                try:
                    client = stack.enter_context(
                        dask_client(
                            args.dask,
                            jobs=args.jobs,
                            timeout=args.dask_timeout,
                            progress=lambda line: print(line, file=sys.stderr),
                        )
                    )
                except ConfigError as e:
                    return cli.error_line(PROG, e)
                workers = len(client.scheduler_info()["workers"])
                where = f"the Dask cluster at {client.scheduler.address} ({workers} worker(s))"
                executor = client.get_executor(pure=False, retries=0)
                stack.callback(executor.shutdown, wait=False)
            else:
                where = f"{args.jobs} local process(es)"
                executor = stack.enter_context(local_pool(min(args.jobs, len(runs))))
            print(f"campaign into {args.out}/ on {where}", flush=True)
            display = cli.Progress()
            live = display.live and not args.dask  # Dask workers cannot reach our mapping

            status = cli.runs_status(
                display, lambda r: f"scenario {r.scenario.id} seed {r.scenario.seed}"
            )
            if live:
                stack.callback(display.close)
            result = run_campaign(
                runs=runs,
                out=args.out,
                executor=executor,
                retry_failed=args.retry_failed,
                save_runs=args.save_runs,
                figures=not args.no_figures,
                campaign=campaign,
                progress=display.line,
                status=status if live else None,
                max_wall_time=args.max_wall_time,
            )
        except OutputError as e:
            return cli.error_line(PROG, e, code=cli.EXIT_FAILED)
        except KeyboardInterrupt as e:
            print(
                f"interrupted: finished runs are kept in {args.out / CAMPAIGN_FILE}; run the "
                "same command again to resume",
                file=sys.stderr,
            )
            return cli.exit_code(e)
    rate = result["ran"] / result["wall_time"] * 3600 if result["ran"] else math.nan
    print()
    print(statistics_table(result["statistics"], paths=varied_paths(runs)))
    print()
    print(f"{result['ran']} run(s) in {result['wall_time']:.1f} s ({rate:.0f} runs/hour)")
    print()
    print("Conclusion (also in " + str(args.out / CONCLUSION_FILE) + "):")
    print(result["conclusion"])
    return cli.EXIT_OK if result["ok"] else cli.EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main(command=True))
