"""Planning cost: the time ``campaigns.plan.plan`` takes for the shipped laws campaign (720 runs,
``studies/laws/campaign.yaml``), and what it took while a run key hashed pydrake's typed YAML
round trip of each scenario (``scenario_to_dict`` and the neutral fields through
``yaml_dump_typed`` + ``yaml_load_data``, as before run keys hashed the model's bytes), measured
in one run of this script, alternating, so that both see the same machine load.

    python benchmarks/bench_plan.py [--repeat 5]

Prints the table and writes it, with the machine and versions, to
``benchmarks/RESULTS_plan.md``.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime
import statistics
import sys
import time
from pathlib import Path
from unittest import mock

from machine import load, machine_lines
from pydrake.common.yaml import yaml_dump_typed, yaml_load_data

from ffsat_drake.campaigns import plan as P
from ffsat_drake.config import types

CAMPAIGN = Path(__file__).parents[1] / "studies" / "laws" / "campaign.yaml"
RESULTS = Path(__file__).parent / "RESULTS_plan.md"


@contextlib.contextmanager
def _yaml_round_trips():
    """Plain data as it was computed before: pydrake's YAML round trip at every call, the
    neutral fields' defaults included (uncached)."""

    def round_trip(value, kind):
        return yaml_load_data(yaml_dump_typed(value))

    with (
        mock.patch.object(types, "plain_data", round_trip),
        mock.patch.object(types, "neutral_fields", types.neutral_fields.__wrapped__),
    ):
        yield


def _time_plan() -> tuple[float, int]:
    start = time.perf_counter()
    runs = P.plan(P.load_campaign(CAMPAIGN))
    return time.perf_counter() - start, len(runs)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    load_before = load()
    _time_plan()  # warm: imports, the model digest's first read
    now, before = [], []
    for _ in range(args.repeat):
        seconds, count = _time_plan()
        now.append(seconds)
        with _yaml_round_trips():
            seconds, _ = _time_plan()
        before.append(seconds)
    keys = {run.key for run in P.plan(P.load_campaign(CAMPAIGN))}
    lines = [
        "# Planning benchmark: the laws campaign's plan",
        "",
        f"Measured {datetime.datetime.now().isoformat(timespec='seconds')} by "
        f"`python benchmarks/bench_plan.py --repeat {args.repeat}`.",
        "",
        *machine_lines(load_before=load_before, load_after=load(), packages=[]),
        f"- campaign: `studies/laws/campaign.yaml`, {count} runs ({len(keys)} distinct keys)",
        "",
        "| plan | median [s] | min [s] | max [s] |",
        "|---|---|---|---|",
        f"| today (a walk over the types) | {statistics.median(now):.3f} | {min(now):.3f} | "
        f"{max(now):.3f} |",
        f"| before (YAML round trips) | {statistics.median(before):.3f} | {min(before):.3f} | "
        f"{max(before):.3f} |",
        "",
        f"Today's plan takes {statistics.median(now) / statistics.median(before):.3f} of the "
        "time it took (medians, same run of this script).",
    ]
    text = "\n".join(lines) + "\n"
    print(text)
    RESULTS.write_text(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
