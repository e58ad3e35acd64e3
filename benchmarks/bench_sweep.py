"""Monte Carlo campaign throughput: runs per hour with 1 and 2 workers, on local processes and
on a Dask LocalCluster, for one fixed small campaign (a script, not a test).

    python benchmarks/bench_sweep.py                 # scenarios 4, 7 x 6 seeds x 30 s = 12 runs
    python benchmarks/bench_sweep.py --seeds 3 --duration 2 --repeat 2

Each configuration runs the same campaign into a fresh folder through
``ffsat_drake.campaigns.runner.run_campaign`` on a local process pool or a Dask executor;
the wall time includes starting the executor (the local pool's forkserver, the Dask cluster and
its workers' imports), which is also reported on its own for Dask. The four configurations run
one after the other (``--repeat`` cycles through them again and keeps every measurement), so the
1 -> 2 worker ratio is measured within one run of this script, under the same machine load.
The per-run metrics of every configuration must be identical (checked). Prints the table and
writes it, with the machine and versions, to ``benchmarks/RESULTS_sweep.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import statistics
import sys
import tempfile
import time
from pathlib import Path

from machine import load, machine_lines

from ffsat_drake.analysis.metrics import METRICS
from ffsat_drake.campaigns.executors import dask_client, local_pool
from ffsat_drake.campaigns.plan import Campaign, plan
from ffsat_drake.campaigns.runner import run_campaign
from ffsat_drake.campaigns.store import CAMPAIGN_FILE, read_campaign

RESULTS = Path(__file__).with_name("RESULTS_sweep.md")


def measure(runs, executor: str, workers: int) -> dict:
    """One campaign of ``runs`` on ``executor`` ("local" or "dask") with ``workers`` workers."""
    with tempfile.TemporaryDirectory(prefix="bench_sweep_") as tmp:
        out = Path(tmp)
        start = time.perf_counter()
        startup = 0.0
        with contextlib.ExitStack() as stack:
            if executor == "local":
                pool = stack.enter_context(local_pool(workers))  # None for 1: in this process
            else:
                client = stack.enter_context(
                    dask_client("local", jobs=workers, timeout=120, progress=print)
                )
                startup = time.perf_counter() - start
                pool = client.get_executor(pure=False, retries=0)
                stack.callback(pool.shutdown, wait=False)
            result = run_campaign(
                runs=runs, out=out, executor=pool, figures=False, progress=lambda line: None
            )
        wall = time.perf_counter() - start
        rows = read_campaign(out / CAMPAIGN_FILE)
    if not result["ok"] or len(rows) != len(runs):
        raise RuntimeError(f"{executor} x {workers}: not every run succeeded")
    return {
        "executor": executor,
        "workers": workers,
        "runs": len(rows),
        "wall": wall,
        "startup": startup,
        "runs_per_hour": len(rows) / wall * 3600,
        "mean_run_wall": statistics.fmean(r["wall_time"] for r in rows),
        "mean_run_cpu": statistics.fmean(r["cpu_time"] for r in rows),
        "cores": sum(r["cpu_time"] for r in rows) / wall,
        "metrics": {r["run_key"]: tuple(r[m] for m in METRICS) for r in rows},
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--scenarios", type=int, nargs="+", default=[4, 7])
    parser.add_argument("--seeds", type=int, default=6)
    # 30 s a run (~2.5 s of compute): each configuration then lasts ~15-30 s, so the executor's
    # start-up and a few seconds of someone else's load do not decide the ratio (at 10 s a run,
    # ~0.9 s of compute, a configuration lasted 6-11 s and the ratio ranged 1.5x-1.95x).
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--repeat", type=int, default=1)
    parser.add_argument("--no-dask", action="store_true", help="local processes only")
    parser.add_argument("--no-write", action="store_true", help=f"do not write {RESULTS.name}")
    args = parser.parse_args(argv)

    runs = plan(Campaign(scenarios=args.scenarios, seeds=args.seeds, duration=args.duration))
    configs = [("local", 1), ("local", 2)] + ([] if args.no_dask else [("dask", 1), ("dask", 2)])
    load_before = load()
    print(
        f"campaign: scenarios {args.scenarios} x {args.seeds} seeds x {args.duration:g} s = "
        f"{len(runs)} runs; load average {load_before}",
        flush=True,
    )
    measurements = []
    for cycle in range(args.repeat):
        for executor, workers in configs:
            m = measure(runs, executor, workers)
            measurements.append({**m, "cycle": cycle})
            print(
                f"  {executor:5s} x {workers}: {m['wall']:6.1f} s "
                f"(startup {m['startup']:.1f} s), {m['runs_per_hour']:7.0f} runs/hour, "
                f"mean run {m['mean_run_wall']:.2f} s wall, {m['mean_run_cpu']:.2f} s CPU, "
                f"{m['cores']:.2f} cores used",
                flush=True,
            )
    reference = measurements[0]["metrics"]
    identical = all(m["metrics"] == reference for m in measurements)
    load_after = load()

    lines = [
        "# Sweep benchmark: Monte Carlo runs per hour",
        "",
        f"Measured {datetime.datetime.now().isoformat(timespec='seconds')} by "
        "`python benchmarks/bench_sweep.py"
        + (" " + " ".join(argv if argv is not None else sys.argv[1:])).rstrip()
        + "`.",
        "",
        *machine_lines(
            load_before=load_before, load_after=load_after, packages=["dask", "distributed"]
        ),
        f"- campaign: scenarios {args.scenarios} x {args.seeds} seeds x {args.duration:g} s "
        f"simulated = {len(runs)} runs (default integrator, sampled controller at 1 ms)",
        f"- per-run metrics identical across all configurations: {'yes' if identical else 'NO'}",
        "",
        "Wall time is the whole campaign, executor start included (Dask: the LocalCluster, its "
        "workers and their first import of pydrake, also shown alone as startup). `run wall` "
        "and `run CPU` are the mean wall and CPU time of one simulation inside its worker: "
        "wall above CPU means the worker waited for a core (other workers, other users). "
        "`cores used` = total simulation CPU time / campaign wall time: what the campaign "
        "actually got of the machine (2 at best here); the speed-up can only follow it.",
        "",
        "| cycle | executor | workers | wall [s] | startup [s] | runs/hour | run wall [s] | "
        "run CPU [s] | cores used | speed-up vs 1 worker |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for m in measurements:
        one = next(
            x
            for x in measurements
            if x["executor"] == m["executor"] and x["workers"] == 1 and x["cycle"] == m["cycle"]
        )
        speedup = m["runs_per_hour"] / one["runs_per_hour"]
        lines.append(
            f"| {m['cycle']} | {m['executor']} | {m['workers']} | {m['wall']:.1f} | "
            f"{m['startup']:.1f} | {m['runs_per_hour']:.0f} | {m['mean_run_wall']:.2f} | "
            f"{m['mean_run_cpu']:.2f} | {m['cores']:.2f} | {speedup:.2f}x |"
        )
    lines += [
        "",
        "Speed-up from 1 to 2 workers (target >= 1.7x), per cycle, with the cores the 2-worker "
        "campaign got:",
        "",
    ]
    for executor in dict.fromkeys(m["executor"] for m in measurements):
        ratios = []
        for cycle in range(args.repeat):
            one, two = (
                next(
                    x
                    for x in measurements
                    if (x["executor"], x["workers"], x["cycle"]) == (executor, n, cycle)
                )
                for n in (1, 2)
            )
            ratios.append(
                f"{two['runs_per_hour'] / one['runs_per_hour']:.2f}x ({two['cores']:.2f} cores)"
            )
        lines.append(f"- {executor}: {', '.join(ratios)}")
    text = "\n".join(lines) + "\n"
    print()
    print(text)
    if not args.no_write:
        RESULTS.write_text(text)
        print(f"written to {RESULTS}")
    return 0 if identical else 1


if __name__ == "__main__":
    sys.exit(main())
