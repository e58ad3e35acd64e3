"""``python -m ffsat_drake.workspace``: the dynamic singularities and workspace shells of a
scenario's robot about the system centre of mass (Papadopoulos and Dubowsky;
``analysis.workspace``), and where the scenario's desired circle lies among them.

Files in ``--out DIR``: ``fig_workspace.png`` (the shells cut by the circle's plane, the circle,
the singular radii) and ``workspace.csv`` (rows: shell, r_min, r_max [m], note; one row per
band, and one for the desired path with where it lies). A summary table is printed.
"""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence
from pathlib import Path

from ffsat_drake import cli
from ffsat_drake.config import ROBOTS, ConfigError, load_scenarios, select

PROG = "python -m ffsat_drake.workspace"
#: The --samples bounds: per joint on a 3-joint robot's grid, or random configurations.
GRID_BOUNDS, RANDOM_BOUNDS = (4, 200), (100, 10_000_000)


def _parser() -> argparse.ArgumentParser:
    parser = cli.Parser(
        prog=PROG,
        description=(
            "Dynamic singularities of a free-floating robot and its workspace shells about the "
            "system centre of mass (reachable, path-dependent PDW, path-independent PIW), and "
            "where the scenario's desired circle lies: writes DIR/fig_workspace.png and "
            "DIR/workspace.csv."
        ),
    )
    parser.add_argument(
        "--robot",
        choices=list(ROBOTS),
        default="paper",
        help="a shipped robot (default: paper); a --config file applies over it",
    )
    parser.add_argument(
        "--config", type=Path, metavar="FILE.yaml", help="YAML scenarios file (see README)"
    )
    parser.add_argument(
        "--scenario",
        type=int,
        default=0,
        metavar="ID",
        help="the scenario whose robot and desired circle are analysed (default: 0)",
    )
    parser.add_argument(
        "--samples",
        type=int,
        metavar="N",
        help="grid samples per joint for a 3-joint robot (default 24, "
        f"{GRID_BOUNDS[0]}-{GRID_BOUNDS[1]}), random configurations otherwise (default 20000, "
        f"{RANDOM_BOUNDS[0]}-{RANDOM_BOUNDS[1]})",
    )
    parser.add_argument(
        "--seed", type=int, default=0, metavar="S", help="random sampling seed (default: 0)"
    )
    parser.add_argument(
        "--out",
        type=cli.out_folder,
        default=Path("workspace"),
        metavar="DIR",
        help="output folder",
    )
    return parser


def _check_samples(samples: int | None, num_joints: int) -> None:
    if samples is None:
        return
    low, high = GRID_BOUNDS if num_joints == 3 else RANDOM_BOUNDS
    kind = "grid samples per joint" if num_joints == 3 else "random configurations"
    if not low <= samples <= high:
        raise cli.UsageError(
            f"--samples {samples}: a {num_joints}-joint robot takes {kind}, an integer in "
            f"[{low}, {high}]"
        )


def summary_table(shells) -> str:
    """The shells and the path as a Markdown table [m]."""
    from ffsat_drake.analysis.workspace import shell_rows

    lines = ["| shell | r_min [m] | r_max [m] | note |", "|---|---|---|---|"]
    for row in shell_rows(shells):
        lines.append(
            f"| {row['shell']} | {row['r_min']:.4f} | {row['r_max']:.4f} | {row['note']} |"
        )
    if not shells.piw:
        lines.append("| PIW | - | - | empty: every reachable radius has a singular configuration |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as e:  # --help, or a usage error already printed as one line
        return int(e.code or 0)
    try:  # the file first: bad input is refused before the simulation's modules load
        scenarios = load_scenarios(args.config, robot=args.robot)
        (scenario,) = select(scenarios, [args.scenario])
    except ConfigError as e:
        return cli.error_line(PROG, e)
    from ffsat_drake.builders import make_robot_plant
    from ffsat_drake.plant import ModelError

    try:
        _check_samples(args.samples, make_robot_plant(scenario).num_actuators())
        cli.check_out(args.out)
    except (ConfigError, cli.UsageError, ModelError) as e:
        return cli.error_line(PROG, e)
    from ffsat_drake.analysis.workspace import plot_shells, workspace_shells, write_shells_csv

    start = time.perf_counter()
    shells = workspace_shells(scenario, samples=args.samples, seed=args.seed)
    title = f"Workspace shells, robot {args.robot}, scenario {scenario.id} ({shells.frame})"
    plot_shells(shells, args.out / "fig_workspace.png", title=title)
    write_shells_csv(shells, args.out / "workspace.csv")
    how = f"{shells.samples}³ grid" if shells.method == "grid" else f"{shells.samples} random"
    print(
        f"robot {args.robot}, scenario {scenario.id}, {shells.frame} about the system COM "
        f"{shells.p_WScm.round(4).tolist()} m: {how} configurations, "
        f"{len(shells.singular_r)} singular, {time.perf_counter() - start:.1f} s"
    )
    print(summary_table(shells))
    print(
        f"the desired path lies at R in [{shells.path[0]:.4f}, {shells.path[1]:.4f}] m: "
        f"{shells.path_region}"
    )
    print(f"wrote {args.out / 'fig_workspace.png'} and {args.out / 'workspace.csv'}")
    return cli.EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
