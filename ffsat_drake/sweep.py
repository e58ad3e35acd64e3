"""``python -m ffsat_drake.sweep``: Monte Carlo campaigns — each chosen scenario for N noise seeds,
optionally over a grid of noise scales and gains — with statistics, figures and the paper's
conclusion as a statistical statement, on local processes or a Dask cluster.

Seeds: the k-th seed (k = 0 … N-1) of a scenario is ``base + SEED_STRIDE·k`` with ``base`` the
``--seed`` if given (then every scenario sees the same noise streams: common random numbers),
else the scenario's own seed (the paper's 1000 + id, so k = 0 is exactly the run of
``python -m ffsat_drake.run``, and scenarios 0-999 never share a seed).

Files in ``--out DIR``:

- ``campaign.csv``: one row per finished run, appended and flushed as each run finishes. A run is
  identified by ``run_key``, a hash of its full configuration (every Scenario field but the
  description: noise, seed, gains, duration, integrator, …), so running the same command again
  resumes an interrupted campaign and a changed configuration is a new run. Rows whose status is
  ``ok`` or ``failed`` (the simulation itself failed: deterministic) count as done; ``lost`` (the
  executor lost the run: a worker died) is redone, and so is ``failed`` with ``--retry-failed``.
- ``statistics.csv``: per scenario, grid point and metric: count, mean, sample std (ddof = 1),
  standard error and the Student-t 95 % confidence interval of the mean (successful runs of this
  campaign only).
- ``conclusion.md``: the paper's conclusions (sections 7-8) as ratios of geometric means of the
  steady-window RMS error, with Welch confidence intervals, for the scenarios that were run.
- ``campaign.yaml``: the effective campaign (reusable with ``--campaign``).
- ``fig_rms_e_steady_distribution.png``, and ``fig_error_vs_noise.png`` when a noise grid is run.
- ``runs/scenario_<id>_seed_<seed>_<run_key>.npz`` (the results contract arrays) with
  ``--save-runs``.
"""

from __future__ import annotations

import argparse
import contextlib
import csv
import dataclasses
import hashlib
import io
import json
import logging
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Sequence
from pathlib import Path

import numpy as np
import yaml

from ffsat_drake import cli, statistics
from ffsat_drake.metrics import METRICS, summarize
from ffsat_drake.run import run_one, save_results
from ffsat_drake.scenarios import (
    ConfigError,
    Scenario,
    load_scenarios,
    read_yaml,
    scenario_to_dict,
    select,
    validate,
)

PROG = "python -m ffsat_drake.sweep"

SEED_STRIDE = 1000
"""Seed k of a scenario is base + SEED_STRIDE·k (see the module docstring)."""

CAMPAIGN_FILE, STATISTICS_FILE, CONCLUSION_FILE = "campaign.csv", "statistics.csv", "conclusion.md"
DISTRIBUTION_FIGURE, NOISE_FIGURE = "fig_rms_e_steady_distribution.png", "fig_error_vs_noise.png"

#: The columns of campaign.csv, in order.
RUN_COLUMNS = [
    "run_key",
    "scenario",
    "seed_index",
    "seed",
    "scale",
    "kp",
    "kd",
    "delta_q",
    "delta_v",
    "delta_u",
    "duration",
    *METRICS,
    "wall_time",
    "cpu_time",
    "status",
    "error",
    "worker",
]
#: The columns of statistics.csv (one row per scenario, grid point and metric).
STATISTICS_COLUMNS = [
    "scenario",
    "scale",
    "kp",
    "kd",
    "delta_q",
    "delta_v",
    "delta_u",
    "duration",
    "runs",
    "ok",
    "failed",
    "metric",
    "unit",
    "count",
    "mean",
    "std",
    "sem",
    "ci_low",
    "ci_high",
]
#: Run statuses: done (not redone on resume) and redone.
DONE_STATUSES, LOST = ("ok", "failed"), "lost"

#: The key of campaign YAML files, and what each holds.
CAMPAIGN_KEYS = {
    "scenarios": "a list of scenario ids",
    "seeds": "the number of seeds per scenario (an integer >= 1)",
    "seed": "the base seed (an integer >= 0)",
    "scale_noise": "a number or a list of numbers >= 0 (multiplies delta_q, delta_v, delta_u)",
    "kp": "a number or a list of numbers > 0 (the Kp grid)",
    "kd": "a number or a list of numbers > 0 (the Kd grid)",
    "duration": "the simulated time of every run [s] (a number > 0)",
    "compensation": "the noise compensation of every run (none, lowpass or kalman)",
    "config": "a scenarios YAML file, relative to the campaign file (as --config)",
}

#: The paper's conclusions as comparisons of rms_e_steady between pooled scenarios A and B:
#: (name, A ids, B ids, A label, B label, what the paper expects of the ratio A / B, where).
COMPARISONS = [
    (
        "state_vs_torque",
        (4, 5, 6),
        (7, 8),
        "large state noise",
        "torque noise alone",
        "greater",
        "section 8: the noise in the state variables, not in the control signals, has the most "
        "essential influence on the control quality",
    ),
    (
        "torque_large_vs_small",
        (8,),
        (7,),
        "the larger torque noise",
        "the smaller",
        "greater",
        "section 7.3: the greater the noise amplitude, the greater the errors",
    ),
    (
        "torque_on_state",
        (5, 6),
        (4,),
        "torque noise added to large state noise",
        "large state noise alone",
        "similar",
        "section 7.2: the control input noise does not have a significant effect",
    ),
]
#: A steady window that starts before this time [s] still holds part of the convergence
#: transient (slowest closed-loop pole -0.2/s with the paper's gains: e^(-0.2 t)).
TRANSIENT_TIME = 60.0


# ---------------------------------------------------------------------------------------------
# The campaign: what to run.


@dataclasses.dataclass
class Campaign:
    """What a campaign runs (the fields of a ``--campaign`` YAML file, all optional there).

    Fields:
        scenarios: scenario ids (None: every scenario, the paper's 0-8 and any from ``config``).
        seeds: the number of seeds per scenario and grid point (>= 1).
        seed: the base seed (None: each scenario's own seed).
        scale_noise: the noise scales: each multiplies delta_q, delta_v and delta_u.
        kp, kd: the gain grids (None: each scenario's own gains).
        duration: simulated time of every run [s] (None: each scenario's own).
        compensation: the noise compensation of every run (``Scenario.compensation``; None:
            each scenario's own).
        config: a scenarios YAML file (``run.py``'s ``--config``).
    """

    scenarios: list[int] | None = None
    seeds: int | None = None
    seed: int | None = None
    scale_noise: list[float] = dataclasses.field(default_factory=lambda: [1.0])
    kp: list[float] | None = None
    kd: list[float] | None = None
    duration: float | None = None
    compensation: str | None = None
    config: str | None = None


@dataclasses.dataclass(frozen=True)
class Run:
    """One planned run: its scenario (seed, gains, noise and duration applied) and its labels."""

    key: str
    scenario: Scenario
    seed_index: int
    scale: float
    kp: str
    kd: str

    @property
    def group(self) -> tuple:
        """The statistics group: (scenario id, scale, kp, kd)."""
        return (self.scenario.id, self.scale, self.kp, self.kd)


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _is_number(value) -> bool:
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)


def load_campaign(path: Path) -> Campaign:
    """A :class:`Campaign` from a YAML file; ConfigError (naming the file, key and value) on a
    mistake."""
    path = Path(path).expanduser().absolute()
    document = read_yaml(path, kind="campaign", keys=f"the keys {', '.join(CAMPAIGN_KEYS)}")
    campaign = Campaign()
    for key, value in document.items():
        if key not in CAMPAIGN_KEYS:
            raise ConfigError(
                f"unknown key {key!r} (value {value!r}); allowed keys: {', '.join(CAMPAIGN_KEYS)}",
                file=path,
                key=key,
                value=value,
            )

        def bad(what, key=key, value=value):
            return ConfigError(
                f"{key} = {value!r}: must be {what}", file=path, key=key, value=value
            )

        if key == "scenarios":
            items = value if isinstance(value, list) else [value]
            if not items or not all(_is_int(i) for i in items):
                raise bad(CAMPAIGN_KEYS[key])
            campaign.scenarios = [int(i) for i in items]
        elif key in ("seeds", "seed"):
            if not _is_int(value):
                raise bad(CAMPAIGN_KEYS[key])
            setattr(campaign, key, int(value))
        elif key in ("scale_noise", "kp", "kd"):
            items = value if isinstance(value, list) else [value]
            if not items or not all(_is_number(x) for x in items):
                raise bad(CAMPAIGN_KEYS[key])
            setattr(campaign, key, [float(x) for x in items])
        elif key == "duration":
            if not _is_number(value):
                raise bad(CAMPAIGN_KEYS[key])
            campaign.duration = float(value)
        elif key == "compensation":
            if not isinstance(value, str):
                raise bad(CAMPAIGN_KEYS[key])
            campaign.compensation = value
        elif key == "config":
            if not isinstance(value, str) or not value:
                raise bad("the path of a scenarios YAML file")
            campaign.config = str((path.parent / Path(value).expanduser()).resolve())
    return campaign


def seed_of(scenario: Scenario, k: int, base: int | None = None) -> int:
    """The k-th seed of ``scenario``: (``base`` or the scenario's own seed) + SEED_STRIDE·k."""
    return (scenario.seed if base is None else base) + SEED_STRIDE * k


def run_key(scenario: Scenario) -> str:
    """The identity of a run: a hash of its full configuration (every field but the
    description, which is only a label)."""
    data = scenario_to_dict(scenario)
    data.pop("description", None)
    text = json.dumps(data, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _gain_label(gain: np.ndarray) -> str:
    gain = np.asarray(gain, dtype=float)
    return repr(float(gain)) if gain.ndim == 0 else json.dumps(gain.tolist())


def _check_grid(name: str, values: Sequence[float], *, positive: bool) -> None:
    if not values:
        raise cli.UsageError(f"{name} needs at least one value")
    for value in values:
        if not math.isfinite(value) or value < 0 or (positive and value == 0):
            allowed = "finite numbers > 0" if positive else "finite numbers >= 0"
            raise cli.UsageError(f"{name} {value!r}: the values must be {allowed}")
    repeated = sorted({v for v in values if list(values).count(v) > 1})
    if repeated:
        raise cli.UsageError(f"{name} lists {repeated[0]!r} more than once")


def plan(campaign: Campaign) -> list[Run]:
    """Every run of ``campaign``, validated, seed-major (k = 0 for every scenario and grid point,
    then k = 1, …: an interrupted campaign has every group partly done). Raises ConfigError or
    UsageError."""
    if campaign.seeds is None:
        raise cli.UsageError("--seeds is required: the number of seeds per scenario (>= 1)")
    if not _is_int(campaign.seeds) or campaign.seeds < 1:
        raise cli.UsageError(f"--seeds must be a positive integer, got {campaign.seeds!r}")
    if campaign.seed is not None and campaign.seed < 0:
        raise cli.UsageError(f"--seed must be an integer >= 0, got {campaign.seed!r}")
    _check_grid("--scale-noise", campaign.scale_noise, positive=False)
    for name, values in (("--kp", campaign.kp), ("--kd", campaign.kd)):
        if values is not None:
            _check_grid(name, values, positive=True)
    scenarios = load_scenarios(campaign.config)
    chosen = select(scenarios, campaign.scenarios) if campaign.scenarios else select(scenarios)
    runs = []
    for k in range(campaign.seeds):
        for base in chosen:
            if campaign.duration is not None:
                base = dataclasses.replace(base, duration=campaign.duration)
            if campaign.compensation is not None:
                base = dataclasses.replace(base, compensation=campaign.compensation)
            for scale in campaign.scale_noise:
                for kp in campaign.kp or [None]:
                    for kd in campaign.kd or [None]:
                        changes = {
                            "seed": seed_of(base, k, campaign.seed),
                            "delta_q": base.delta_q * scale,
                            "delta_v": base.delta_v * scale,
                            "delta_u": base.delta_u * scale,
                        }
                        if kp is not None:
                            changes["kp"] = np.array(kp)
                        if kd is not None:
                            changes["kd"] = np.array(kd)
                        scenario = validate(dataclasses.replace(base, **changes))
                        runs.append(
                            Run(
                                key=run_key(scenario),
                                scenario=scenario,
                                seed_index=k,
                                scale=float(scale),
                                kp=_gain_label(scenario.kp),
                                kd=_gain_label(scenario.kd),
                            )
                        )
    return runs


# ---------------------------------------------------------------------------------------------
# One run: the task every executor runs.


def evaluate(scenario: Scenario, seed: int, keep_results: bool = False) -> dict:
    """Simulates ``scenario`` with noise seed ``seed`` and returns plain data: ``status``
    ("ok" or "failed"), ``metrics`` (metrics.METRICS; empty if failed), ``error``, ``wall_time``
    and ``cpu_time`` [s] (their ratio shows how much of a core the run had), ``worker``
    (host:pid) and, with ``keep_results``, the results arrays. Never raises for a
    failed simulation. Builds its own diagram: a worker needs only this function and the values.
    """
    scenario = dataclasses.replace(scenario, seed=seed)
    cpu_start = time.process_time()
    outcome = run_one(scenario)
    report = {
        "status": outcome["status"],
        "metrics": {},
        "error": outcome.get("error", ""),
        "wall_time": outcome["wall_time"],
        "cpu_time": time.process_time() - cpu_start,
        "worker": f"{platform.node()}:{os.getpid()}",
    }
    if outcome["status"] == "ok":
        try:
            report["metrics"] = summarize(
                outcome["results"], steady_fraction=scenario.steady_fraction
            )
        except Exception as e:  # noqa: BLE001 - recorded like a failed simulation
            report.update(status="failed", error=f"{type(e).__name__}: {e}")
        if keep_results:
            report["results"] = outcome["results"]
    return report


def _lost(error: BaseException) -> dict:
    text = " ".join(f"{type(error).__name__}: {error}".split())
    return {
        "status": LOST,
        "metrics": {},
        "error": text,
        "wall_time": math.nan,
        "cpu_time": math.nan,
        "worker": "",
    }


# ---------------------------------------------------------------------------------------------
# Executors: each yields (run, report) as runs finish.


def local_outcomes(runs: Sequence[Run], *, jobs: int, keep_results: bool) -> Iterator:
    """Runs in this process (jobs = 1) or in a pool of ``jobs`` worker processes, as
    ``python -m ffsat_drake.run`` does (:func:`ffsat_drake.cli.map_unordered`)."""
    calls = [(run.scenario, run.scenario.seed, keep_results) for run in runs]
    for i, report, lost in cli.map_unordered(evaluate, calls, jobs=jobs):
        yield runs[i], (report if lost is None else _lost(lost))


def _worker_versions() -> dict:
    """Runs on every Dask worker before the campaign: can it import the project?"""
    import ffsat_drake.simulation  # noqa: F401 - the import is the check (and warms pydrake)
    from ffsat_drake.simulation import package_version

    return {"ffsat_drake": package_version("ffsat_drake"), "drake": package_version("drake")}


@contextlib.contextmanager
def dask_client(address: str, *, jobs: int, timeout: float, progress=print):
    """A connected ``dask.distributed.Client``: to the scheduler at ``address``, or to a new
    ``LocalCluster`` of ``jobs`` single-threaded worker processes for ``address = "local"``.
    Waits (up to ``timeout`` s) for a worker and checks that the workers can import
    ffsat_drake. UsageError if Dask is missing, the scheduler unreachable or no worker usable."""
    try:
        import dask
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise cli.UsageError(
            "--dask needs Dask: pip install 'ffsat_drake[cluster]' (or 'dask[distributed]')"
        ) from None
    cluster = None
    with contextlib.ExitStack() as stack:
        if address == "local":
            # Dask's statistical profiler samples every worker thread each 10 ms: with a Python
            # controller holding the GIL it costs ~15 % of each run. Workers of a remote
            # cluster: DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED=False (README).
            stack.enter_context(dask.config.set({"distributed.worker.profile.enabled": False}))
            cluster = LocalCluster(
                n_workers=jobs,
                threads_per_worker=1,
                processes=True,
                dashboard_address=":0",  # any free port: 8787 may be taken
                silence_logs=logging.ERROR,
            )
            stack.callback(cluster.close)
            client = Client(cluster, timeout=timeout)
        else:
            try:
                client = Client(address, timeout=timeout)
            except Exception as e:  # noqa: BLE001 - OSError, TimeoutError, ValueError, ...
                detail = " ".join(str(e).split())
                raise cli.UsageError(
                    f"--dask {address}: no Dask scheduler reachable there within {timeout:g} s "
                    f"({type(e).__name__}: {detail})"
                ) from None
        stack.callback(client.close)
        try:
            client.wait_for_workers(1, timeout=timeout)
        except (TimeoutError, OSError):
            raise cli.UsageError(
                f"--dask {address}: the scheduler has no worker after {timeout:g} s; start "
                f"some with `dask worker {client.scheduler.address}`"
            ) from None
        try:
            versions = client.run(_worker_versions)
        except Exception as e:  # noqa: BLE001 - ModuleNotFoundError on the workers, mostly
            raise cli.UsageError(
                f"--dask {address}: the workers cannot run ffsat_drake ({type(e).__name__}: "
                f"{' '.join(str(e).split())}); install it on every worker"
            ) from None
        mine = _worker_versions()
        for worker, theirs in versions.items():
            if theirs != mine:
                progress(f"warning: worker {worker} has {theirs}, this process {mine}")
        yield client


def dask_outcomes(runs: Sequence[Run], *, client, keep_results: bool) -> Iterator:
    """Runs on the Dask cluster of ``client``: one task per run, keyed by its run key."""
    from dask.distributed import as_completed

    futures = {}
    for run in runs:
        future = client.submit(
            evaluate,
            run.scenario,
            run.scenario.seed,
            keep_results,
            key=f"ffsat_drake-run-{run.key}",
            retries=0,
        )
        futures[future] = run
    try:
        for future in as_completed(futures):
            run = futures[future]
            try:
                report = future.result()
            except Exception as e:  # noqa: BLE001 - a lost worker, a cancelled task
                report = _lost(e)
            future.release()
            yield run, report
    finally:
        client.cancel(list(futures))


# ---------------------------------------------------------------------------------------------
# campaign.csv


def _format(value) -> str:
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(value)
    return str(value)


def _row(run: Run, report: dict) -> dict:
    s = run.scenario
    row = {
        "run_key": run.key,
        "scenario": s.id,
        "seed_index": run.seed_index,
        "seed": s.seed,
        "scale": run.scale,
        "kp": run.kp,
        "kd": run.kd,
        "delta_q": s.delta_q,
        "delta_v": s.delta_v,
        "delta_u": s.delta_u,
        "duration": s.duration,
    }
    row.update({m: float(report["metrics"].get(m, math.nan)) for m in METRICS})
    row.update(
        wall_time=float(report["wall_time"]),
        cpu_time=float(report["cpu_time"]),
        status=report["status"],
        error=report["error"],
        worker=report["worker"],
    )
    row["error"] = " ".join(str(row["error"]).split())  # one line: rows are lines of the file
    return row


def _parse_row(raw: dict) -> dict | None:
    """A campaign.csv row as values; None if it is not a complete row."""
    if None in raw or any(v is None for v in raw.values()):
        return None  # a short or long (damaged) line
    row = dict(raw)
    try:
        for key in ("scenario", "seed_index", "seed"):
            row[key] = int(row[key])
        numbers = ("scale", "delta_q", "delta_v", "delta_u", "duration", *METRICS)
        for key in (*numbers, "wall_time", "cpu_time"):
            row[key] = float(row[key]) if row[key] != "" else math.nan
    except ValueError:
        return None
    return row


def read_campaign(path: Path) -> list[dict]:
    """The rows of a campaign.csv (complete rows only), in file order. UsageError if its columns
    are not this version's."""
    if not path.exists():
        return []
    text = path.read_text(encoding="utf-8")
    text = text[: text.rfind("\n") + 1]  # a last line without its newline is incomplete
    with io.StringIO(text, newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None:
            return []
        if list(reader.fieldnames) != RUN_COLUMNS:
            raise cli.UsageError(
                f"{path} has other columns than this version writes ({', '.join(RUN_COLUMNS)}); "
                "choose another --out or move the file away"
            )
        return [row for row in map(_parse_row, reader) if row is not None]


class _CampaignWriter:
    """Appends rows to campaign.csv, each flushed to disk at once. A partial last line (a run
    killed mid-write) is cut off first."""

    def __init__(self, path: Path):
        self._path = path
        if path.exists() and path.stat().st_size:
            with open(path, "rb+") as f:
                data = f.read()
                if not data.endswith(b"\n"):
                    f.truncate(data.rfind(b"\n") + 1)
        new = not path.exists() or path.stat().st_size == 0
        self._file = open(path, "a", newline="", encoding="utf-8")  # noqa: SIM115
        self._writer = csv.DictWriter(self._file, fieldnames=RUN_COLUMNS)
        if new:
            self._writer.writeheader()
            self._flush()

    def _flush(self):
        self._file.flush()
        os.fsync(self._file.fileno())

    def write(self, row: dict) -> None:
        self._writer.writerow({key: _format(value) for key, value in row.items()})
        self._flush()

    def close(self):
        self._file.close()


# ---------------------------------------------------------------------------------------------
# Statistics, conclusion, figures.


def _latest_rows(runs: Sequence[Run], rows: Iterable[dict]) -> dict[str, dict]:
    """The last row of each planned run (a retried run appears more than once)."""
    planned = {run.key for run in runs}
    latest = {}
    for row in rows:
        if row["run_key"] in planned:
            latest[row["run_key"]] = row
    return latest


def _groups(runs: Sequence[Run]) -> dict[tuple, list[Run]]:
    groups: dict[tuple, list[Run]] = {}
    for run in runs:
        groups.setdefault(run.group, []).append(run)
    return groups


def _ok_values(group_runs: Sequence[Run], latest: dict[str, dict], metric: str) -> list[float]:
    return [
        latest[r.key][metric]
        for r in group_runs
        if r.key in latest and latest[r.key]["status"] == "ok"
    ]


def campaign_statistics(runs: Sequence[Run], rows: Iterable[dict]) -> list[dict]:
    """The statistics.csv rows: per group (scenario, scale, kp, kd) and metric, the
    :func:`statistics.describe` of the successful runs of this campaign."""
    latest = _latest_rows(runs, rows)
    table = []
    for group_runs in _groups(runs).values():
        first = group_runs[0]
        statuses = [latest[r.key]["status"] for r in group_runs if r.key in latest]
        head = {
            "scenario": first.scenario.id,
            "scale": first.scale,
            "kp": first.kp,
            "kd": first.kd,
            "delta_q": first.scenario.delta_q,
            "delta_v": first.scenario.delta_v,
            "delta_u": first.scenario.delta_u,
            "duration": first.scenario.duration,
            "runs": len(group_runs),
            "ok": statuses.count("ok"),
            "failed": len(statuses) - statuses.count("ok"),
        }
        for metric, (_, unit) in METRICS.items():
            stats = statistics.describe(_ok_values(group_runs, latest, metric))
            table.append({**head, "metric": metric, "unit": unit, **stats})
    return table


def _write_csv(path: Path, columns: Sequence[str], rows: Sequence[dict]) -> None:
    def write(f):
        writer = csv.DictWriter(f, fieldnames=list(columns))
        writer.writeheader()
        for row in rows:
            writer.writerow({key: _format(row[key]) for key in columns})

    cli.write_atomically(path, write, mode="w")


def _ids(ids: Sequence[int]) -> str:
    ids = sorted(ids)
    if len(ids) > 2 and ids == list(range(ids[0], ids[-1] + 1)):
        return f"{ids[0]}-{ids[-1]}"
    return ", ".join(str(i) for i in ids)


def _scenarios_label(ids: Sequence[int]) -> str:
    return ("scenario " if len(ids) == 1 else "scenarios ") + _ids(ids)


def conclusions(runs: Sequence[Run], rows: Iterable[dict], *, metric: str = "rms_e_steady"):
    """The paper's comparisons (COMPARISONS) that this campaign can make, per grid point
    (scale, kp, kd): ratio of the geometric means of ``metric`` over the pooled successful runs
    of scenarios A and B, with the 95 % CI from Welch's t on the log values. A comparison needs
    at least one scenario of each side with, in all, 2 successful runs per side."""
    latest = _latest_rows(runs, rows)
    by_point: dict[tuple, dict[int, list[Run]]] = {}
    for run in runs:
        point = run.group[1:]
        by_point.setdefault(point, {}).setdefault(run.scenario.id, []).append(run)
    found = []
    for point, by_id in by_point.items():
        for name, side_a, side_b, label_a, label_b, expected, source in COMPARISONS:
            a_ids = [i for i in side_a if i in by_id]
            b_ids = [i for i in side_b if i in by_id]
            if not a_ids or not b_ids:
                continue
            a = [v for i in a_ids for v in _ok_values(by_id[i], latest, metric)]
            b = [v for i in b_ids for v in _ok_values(by_id[i], latest, metric)]
            a = [v for v in a if math.isfinite(v) and v > 0]
            b = [v for v in b if math.isfinite(v) and v > 0]
            if len(a) < 2 or len(b) < 2:
                continue
            result = statistics.ratio_of_geometric_means(a, b)
            found.append(
                {
                    "name": name,
                    "scale": point[0],
                    "kp": point[1],
                    "kd": point[2],
                    "a": a_ids,
                    "b": b_ids,
                    "label_a": f"{label_a} ({_scenarios_label(a_ids)})",
                    "label_b": f"{label_b} ({_scenarios_label(b_ids)})",
                    "expected": expected,
                    "source": source,
                    "gmean_a": statistics.geometric_mean(a),
                    "gmean_b": statistics.geometric_mean(b),
                    **result,
                }
            )
    return found


def _verdict(c: dict) -> tuple[bool, str]:
    """(whether the interval supports the paper's finding, the verdict in words)."""
    above, below = c["ci_low"] > 1.0, c["ci_high"] < 1.0
    section = c["source"].split(":")[0]
    if c["expected"] == "greater":
        if above:
            return True, f"as the paper finds ({section})"
        if below:
            return False, f"the opposite of the paper's finding ({section})"
        return False, f"not resolved: the interval contains 1 (the paper, {section}: greater)"
    if above or below:
        return False, f"a significant effect, where the paper reports none ({section})"
    return True, f"no significant effect, as the paper finds ({section})"


def _sig(x: float, digits: int) -> str:
    """``x`` to ``digits`` significant digits, trailing zeros kept (1.00, 106, 0.0500)."""
    return f"{x:#.{digits}g}".rstrip(".")


def _conclusion_line(c: dict, grid: bool) -> str:
    where = f" [scale {c['scale']:g}, Kp {c['kp']}, Kd {c['kd']}]" if grid else ""
    digits = next(  # enough significant digits to tell the interval's ends apart
        (d for d in range(3, 7) if _sig(c["ci_low"], d) != _sig(c["ci_high"], d)), 7
    )
    ratio = f"{_sig(c['ratio'], digits)}x"
    interval = (
        f"95 % CI {_sig(c['ci_low'], digits)}-{_sig(c['ci_high'], digits)}; Welch t on log "
        f"rms_e_steady, df = {c['df']:.1f}, p = {c['p_value']:.2g}; n = {c['n_a']} and "
        f"{c['n_b']} runs"
    )
    supported, verdict = _verdict(c)
    if supported and c["expected"] == "greater":
        return (
            f"{c['label_a']} raises the steady error over {c['label_b']} by {ratio} "
            f"({interval}): {verdict}{where}"
        )
    return (
        f"{c['label_a']} against {c['label_b']}: steady error ratio {ratio} ({interval}): "
        f"{verdict}{where}"
    )


def write_conclusion(out: Path, runs: Sequence[Run], rows: Iterable[dict]) -> str:
    """Writes conclusion.md; returns the statements (one per line)."""
    found = conclusions(runs, rows)
    grid = len({run.group[1:] for run in runs}) > 1
    durations = sorted({run.scenario.duration for run in runs})
    fractions = sorted({run.scenario.steady_fraction for run in runs})
    window = durations[0] * fractions[0]
    note = (
        f"Note: the steady window starts at {window:g} s, before ~{TRANSIENT_TIME:g} s: it "
        "still holds part of the convergence transient (slowest closed-loop pole -0.2/s), which "
        "every scenario shares and which pulls the ratios towards 1 (a small difference of the "
        "transient can then dominate). The paper's comparisons need the default 100 s runs."
    )
    if found:
        lines = [_conclusion_line(c, grid) for c in found]
    else:
        lines = [
            "No conclusion: the paper's comparisons need scenarios 4-6 against 7-8 (or 8 against "
            "7, or 5-6 against 4) with at least 2 successful runs per side."
        ]
    text = [
        "# Conclusion",
        "",
        *[f"- {line}" for line in lines],
        "",
        "## Method",
        "",
        f"Metric: `rms_e_steady`, the RMS of |e| in the steady window t >= "
        f"{', '.join(f'{f:g}' for f in fractions)} x duration, duration "
        f"{', '.join(f'{d:g}' for d in durations)} s. For each comparison the successful runs of "
        "the scenarios on each side are pooled; the ratio is that of their geometric means, "
        "exp(mean log a - mean log b), and its 95 % confidence interval is exp of Welch's "
        "unequal-variance t interval of the difference of the mean logs (Welch-Satterthwaite "
        "degrees of freedom). Pooling different scenarios mixes their spreads: the interval is "
        "then wider than a per-scenario comparison's.",
        "",
        "What the paper says:",
        "",
        *[f"- {c[-1]}" for c in COMPARISONS],
        "",
    ]
    if window < TRANSIENT_TIME:
        text += [note, ""]
        lines.append(note)
    if found:
        text += [
            "| comparison | scale | Kp | Kd | A | B | gmean A [m] | gmean B [m] | ratio | "
            "95 % CI | p |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        text += [
            f"| {c['name']} | {c['scale']:g} | {c['kp']} | {c['kd']} | {_ids(c['a'])} | "
            f"{_ids(c['b'])} | {c['gmean_a']:.4g} | {c['gmean_b']:.4g} | {c['ratio']:.4g} | "
            f"{c['ci_low']:.4g}-{c['ci_high']:.4g} | {c['p_value']:.2g} |"
            for c in found
        ]
        text.append("")
    cli.write_atomically(out / CONCLUSION_FILE, lambda f: f.write("\n".join(text)), mode="w")
    return "\n".join(lines)


def _group_label(run: Run, varying: Sequence[str]) -> str:
    parts = [f"{run.scenario.id}"]
    if "scale" in varying:
        parts.append(f"×{run.scale:g}")
    if "kp" in varying:
        parts.append(f"Kp {run.kp}")
    if "kd" in varying:
        parts.append(f"Kd {run.kd}")
    return "\n".join(parts)


def _varying(runs: Sequence[Run]) -> list[str]:
    return [name for name in ("scale", "kp", "kd") if len({getattr(r, name) for r in runs}) > 1]


def plot_distribution(runs: Sequence[Run], rows: Iterable[dict], path: Path) -> Path | None:
    """Box plot (with the runs as points) of rms_e_steady per scenario and grid point, log
    scale. None if no run succeeded."""
    from matplotlib.figure import Figure  # no pyplot: no global backend or figure state

    latest = _latest_rows(runs, rows)
    groups = _groups(runs)
    varying = _varying(runs)
    data, labels = [], []
    for group_runs in groups.values():
        values = [v for v in _ok_values(group_runs, latest, "rms_e_steady") if v > 0]
        if values:
            data.append(values)
            labels.append(_group_label(group_runs[0], varying))
    if not data:
        return None
    fig = Figure(figsize=(max(6.4, 0.55 * len(data) + 2), 4.8))
    ax = fig.subplots()
    ax.boxplot(data, whis=(0, 100), widths=0.6)  # whiskers at min and max: no "outliers"
    rng = np.random.default_rng(0)  # jitter only
    for i, values in enumerate(data, start=1):
        ax.plot(i + rng.uniform(-0.15, 0.15, len(values)), values, ".", color="C1", alpha=0.7)
    ax.set_xticks(range(1, len(data) + 1), labels)
    ax.set_yscale("log")
    durations = sorted({r.scenario.duration for r in runs})
    ax.set(
        xlabel="scenario" + (" / grid point" if varying else ""),
        ylabel="steady-window RMS |e| [m]",
        title=f"Steady-window error over {max(len(v) for v in data)} seed(s) per point "
        f"({', '.join(f'{d:g}' for d in durations)} s runs)",
    )
    ax.grid(True, which="both", axis="y", alpha=0.3)
    return _save_figure(fig, path)


def plot_error_vs_noise(runs: Sequence[Run], rows: Iterable[dict], path: Path) -> Path | None:
    """Geometric mean of rms_e_steady (95 % CI from the log values) against the noise scale,
    one line per scenario (and gain point), log-log. None without a noise grid."""
    scales = sorted({r.scale for r in runs})
    if len(scales) < 2:
        return None
    from matplotlib.figure import Figure

    latest = _latest_rows(runs, rows)
    gains_vary = len({(r.kp, r.kd) for r in runs}) > 1
    lines: dict[tuple, dict[float, list[float]]] = {}
    for (scenario_id, scale, kp, kd), group_runs in _groups(runs).items():
        values = [v for v in _ok_values(group_runs, latest, "rms_e_steady") if v > 0]
        if values:
            lines.setdefault((scenario_id, kp, kd), {})[scale] = values
    if not lines:
        return None
    fig = Figure(figsize=(6.4, 4.8))
    ax = fig.subplots()
    for (scenario_id, kp, kd), points in lines.items():
        xs = sorted(x for x in points if x > 0)
        centre, low, high = [], [], []
        for x in xs:
            d = statistics.describe(np.log(points[x]))
            centre.append(math.exp(d["mean"]))
            low.append(math.exp(d["ci_low"]) if d["count"] > 1 else centre[-1])
            high.append(math.exp(d["ci_high"]) if d["count"] > 1 else centre[-1])
        centre, low, high = map(np.array, (centre, low, high))
        label = f"scenario {scenario_id}" + (f", Kp {kp}, Kd {kd}" if gains_vary else "")
        ax.errorbar(
            xs, centre, yerr=[centre - low, high - centre], marker="o", capsize=3, label=label
        )
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set(
        xlabel="noise scale (x Table 1 amplitudes δ0, δ1, δu)",
        ylabel="steady-window RMS |e| [m] (geometric mean, 95 % CI)",
        title="Steady-window error against noise amplitude",
    )
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize="small")
    return _save_figure(fig, path)


def _save_figure(fig, path: Path) -> Path:
    fig.tight_layout()
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=120)
    cli.write_atomically(path, lambda f: f.write(buffer.getvalue()))
    return path


def _statistics_table(table: Sequence[dict], metric: str = "rms_e_steady") -> str:
    rows = [r for r in table if r["metric"] == metric]
    lines = [
        f"| scenario | scale | kp | kd | ok/runs | mean {metric} [m] | std | 95 % CI of the mean |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        ci = f"{r['ci_low']:.3e} - {r['ci_high']:.3e}" if r["count"] > 1 else "-"
        lines.append(
            f"| {r['scenario']} | {r['scale']:g} | {r['kp']} | {r['kd']} | {r['ok']}/{r['runs']} "
            f"| {r['mean']:.3e} | {r['std']:.2e} | {ci} |"
        )
    return "\n".join(lines)


def write_outputs(out: Path, runs: Sequence[Run], rows: Sequence[dict], *, figures: bool) -> dict:
    """statistics.csv, conclusion.md and the figures from the rows so far."""
    table = campaign_statistics(runs, rows)
    _write_csv(out / STATISTICS_FILE, STATISTICS_COLUMNS, table)
    conclusion = write_conclusion(out, runs, rows)
    if figures:
        plot_distribution(runs, rows, out / DISTRIBUTION_FIGURE)
        plot_error_vs_noise(runs, rows, out / NOISE_FIGURE)
    return {"statistics": table, "conclusion": conclusion}


# ---------------------------------------------------------------------------------------------
# The campaign loop.


def sweep(
    *,
    runs: Sequence[Run],
    out: Path,
    outcomes: Callable[[Sequence[Run]], Iterable],
    retry_failed: bool = False,
    save_runs: bool = False,
    figures: bool = True,
    campaign: Campaign | None = None,
    progress: Callable[[str], None] = print,
) -> dict:
    """Runs the ``runs`` not yet in ``out/campaign.csv`` through ``outcomes`` (an executor:
    ``local_outcomes`` / ``dask_outcomes`` with their options bound), appending each row as it
    finishes, then writes the statistics, conclusion and figures. Returns {"rows", "todo",
    "ran", "ok", "statistics", "conclusion", "wall_time"}. A KeyboardInterrupt is re-raised
    after the finished rows and the statistics so far are written. ``campaign``, if given, is
    saved as campaign.yaml."""
    start = time.perf_counter()
    out.mkdir(parents=True, exist_ok=True)
    path = out / CAMPAIGN_FILE
    rows = read_campaign(path)
    done_statuses = ("ok",) if retry_failed else DONE_STATUSES
    latest = _latest_rows(runs, rows)
    todo = [r for r in runs if r.key not in latest or latest[r.key]["status"] not in done_statuses]
    others = len({row["run_key"] for row in rows} - {r.key for r in runs})
    progress(
        f"{len(runs)} run(s) planned: {len(runs) - len(todo)} already in {path}, "
        f"{len(todo)} to run"
        + (f" ({others} other run(s) in the file are not part of this campaign)" if others else "")
    )
    varying = _varying(runs)
    ran = 0
    writer = _CampaignWriter(path)
    try:
        for run, report in outcomes(todo):
            row = _row(run, report)
            with cli.interrupt_deferred():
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
            grid = "".join(f" {name} {getattr(run, name)}" for name in varying)
            detail = (
                f"rms_e_steady = {row['rms_e_steady']:.3e} m"
                if report["status"] == "ok"
                else report["error"]
            )
            progress(
                f"[{ran}/{len(todo)}] scenario {run.scenario.id} seed {run.scenario.seed}{grid}: "
                f"{report['status']} ({report['wall_time']:.1f} s) {detail}"
            )
    finally:
        writer.close()
        written = write_outputs(out, runs, rows, figures=figures)
        if campaign is not None:
            cli.write_atomically(
                out / "campaign.yaml", lambda f: f.write(_campaign_yaml(campaign)), mode="w"
            )
    latest = _latest_rows(runs, rows)
    ok = len(latest) == len(runs) and all(r["status"] == "ok" for r in latest.values())
    return {
        "rows": rows,
        "todo": len(todo),
        "ran": ran,
        "ok": ok,
        "wall_time": time.perf_counter() - start,
        **written,
    }


def _campaign_yaml(campaign: Campaign) -> str:
    data = {k: v for k, v in dataclasses.asdict(campaign).items() if v is not None}
    return "# the effective campaign: python -m ffsat_drake.sweep --campaign this_file\n" + (
        yaml.safe_dump(data, sort_keys=False, default_flow_style=None)
    )


# ---------------------------------------------------------------------------------------------
# Command line.


def _parser() -> argparse.ArgumentParser:
    parser = cli.Parser(
        prog=PROG,
        description=(
            "Monte Carlo campaign: each scenario for N noise seeds, optionally over a grid of "
            "noise scales and gains, with statistics (mean, std, 95 % CI), figures and the "
            "paper's conclusion as a statistical statement. Runs already in DIR/campaign.csv "
            "are not redone."
        ),
    )
    parser.add_argument(
        "--scenarios",
        type=int,
        nargs="+",
        metavar="ID",
        help="scenario ids (default: every scenario, 0-8 for the paper's)",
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
        "--duration",
        type=float,
        metavar="S",
        help="simulated time per run [s] (default: the scenario's, 100)",
    )
    parser.add_argument(
        "--compensation",
        metavar="NAME",
        help="noise compensation of every run: none, lowpass or kalman (default: the "
        "scenario's, none)",
    )
    parser.add_argument(
        "--campaign",
        type=Path,
        metavar="FILE.yaml",
        help="YAML file with the fields above (scenarios, seeds, seed, "
        "scale_noise, kp, kd, duration, compensation, config); the command line overrides it",
    )
    parser.add_argument(
        "--config",
        type=Path,
        metavar="FILE.yaml",
        help="YAML file whose scenarios extend or override the paper's",
    )
    parser.add_argument(
        "--out", type=Path, default=Path("campaign"), metavar="DIR", help="output folder (campaign)"
    )
    parser.add_argument(
        "--jobs",
        type=int,
        metavar="N",
        default=os.cpu_count() or 1,
        help="local worker processes, or --dask local workers (CPU cores)",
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
    names = ("scenarios", "seeds", "seed", "scale_noise", "kp", "kd", "duration", "compensation")
    for name in names:
        value = getattr(args, name)
        if value is not None:
            setattr(campaign, name, value)
    if args.config is not None:
        campaign.config = str(Path(args.config).expanduser().absolute())
    return campaign


def main(argv: Sequence[str] | None = None) -> int:
    try:
        args = _parser().parse_args(argv)
    except SystemExit as e:  # --help, or a usage error already printed as one line
        return int(e.code or 0)
    from ffsat_drake.plant import ModelError
    from ffsat_drake.simulation import check_scenario
    from ffsat_drake.trajectory import UnreachableTrajectoryError

    def fail(e) -> int:
        print(f"{PROG}: error: {' '.join(str(e).split())}", file=sys.stderr)
        return cli.EXIT_USAGE

    try:
        if args.jobs < 1:
            raise cli.UsageError(f"--jobs must be a positive integer, got {args.jobs}")
        if not args.dask_timeout > 0:
            raise cli.UsageError(f"--dask-timeout must be a number > 0, got {args.dask_timeout}")
        campaign = _campaign_from_args(args)
        runs = plan(campaign)
        checked = set()
        for run in runs:
            if run.scenario.id not in checked:
                check_scenario(run.scenario)
                checked.add(run.scenario.id)
        cli.check_out(args.out)
        read_campaign(args.out / CAMPAIGN_FILE)  # its columns, before any work
    except (ConfigError, cli.UsageError, ModelError, UnreachableTrajectoryError) as e:
        return fail(e)

    with contextlib.ExitStack() as stack:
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
                except cli.UsageError as e:
                    return fail(e)
                workers = len(client.scheduler_info()["workers"])
                where = f"the Dask cluster at {client.scheduler.address} ({workers} worker(s))"

                def outcomes(todo):
                    return dask_outcomes(todo, client=client, keep_results=args.save_runs)

            else:
                where = f"{args.jobs} local process(es)"

                def outcomes(todo):
                    jobs = min(args.jobs, max(len(todo), 1))
                    return local_outcomes(todo, jobs=jobs, keep_results=args.save_runs)

            print(f"campaign into {args.out}/ on {where}", flush=True)
            result = sweep(
                runs=runs,
                out=args.out,
                outcomes=outcomes,
                retry_failed=args.retry_failed,
                save_runs=args.save_runs,
                figures=not args.no_figures,
                campaign=campaign,
                progress=lambda line: print(line, flush=True),
            )
        except KeyboardInterrupt:
            print(
                f"interrupted: finished runs are kept in {args.out / CAMPAIGN_FILE}; run the "
                "same command again to resume",
                file=sys.stderr,
            )
            return cli.EXIT_INTERRUPTED
    rate = result["ran"] / result["wall_time"] * 3600 if result["ran"] else math.nan
    print()
    print(_statistics_table(result["statistics"]))
    print()
    print(f"{result['ran']} run(s) in {result['wall_time']:.1f} s ({rate:.0f} runs/hour)")
    print()
    print("Conclusion (also in " + str(args.out / CONCLUSION_FILE) + "):")
    print(result["conclusion"])
    return cli.EXIT_OK if result["ok"] else cli.EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
