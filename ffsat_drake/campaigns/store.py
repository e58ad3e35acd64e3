"""The campaign's store: ``campaign.csv``, one row per finished run, appended and flushed as each
run finishes (so an interrupted campaign loses nothing). Rows whose status is ``ok`` or
``failed`` (the simulation itself failed: deterministic) count as done; ``lost`` (the executor
lost the run: a worker died) is redone, and so is ``failed`` with ``--retry-failed``.

A campaign with a ``vary`` grid has one more column per varied path, named by the path, after
the grid columns (:func:`run_columns`); one without has exactly :data:`RUN_COLUMNS`.
"""

from __future__ import annotations

import csv
import io
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path

from ffsat_drake.analysis.metrics import METRICS, metrics_of
from ffsat_drake.campaigns.plan import Run, varied_paths
from ffsat_drake.capture import MISSED
from ffsat_drake.config import ConfigError

CAMPAIGN_FILE = "campaign.csv"
#: Run statuses that count as done (not redone on resume).
DONE_STATUSES = ("ok", "failed", MISSED)
#: Run statuses whose metrics were measured (the statistics read them): a run with a target
#: that missed its grasp (``capture.MISSED``) is one, with ``captured`` 0.
MEASURED_STATUSES = ("ok", MISSED)

#: A run's grid point and noise, columns of campaign.csv and statistics.csv alike.
GRID_COLUMNS = ["law", "scale", "kp", "kd", "delta_q", "delta_v", "delta_u", "duration"]
#: The columns of campaign.csv, in order.
RUN_COLUMNS = [
    "run_key",
    "scenario",
    "seed_index",
    "seed",
    *GRID_COLUMNS,
    *METRICS,
    "wall_time",
    "cpu_time",
    "status",
    "error",
    "worker",
]


def with_path_columns(columns: Sequence[str], paths: Sequence[str]) -> list[str]:
    """``columns`` with a column per varied path after the grid columns (a path that is already
    a column, such as ``duration``, is not repeated)."""
    columns = list(columns)
    at = columns.index(GRID_COLUMNS[-1]) + 1
    return columns[:at] + [p for p in paths if p not in columns] + columns[at:]


def run_columns(
    paths: Sequence[str] = (), *, wheels: bool = False, target: bool = False
) -> list[str]:
    """The columns of campaign.csv for a campaign varying ``paths`` (:data:`RUN_COLUMNS` if
    none), with the ``WHEEL_METRICS`` after the others if a run has reaction ``wheels`` and the
    ``CAPTURE_METRICS`` after those if a run has a ``target`` (``analysis.metrics.metrics_of``)."""
    columns = RUN_COLUMNS
    extra = [m for m in metrics_of(wheels=wheels, target=target) if m not in METRICS]
    if extra:
        at = columns.index(list(METRICS)[-1]) + 1
        columns = [*columns[:at], *extra, *columns[at:]]
    return with_path_columns(columns, paths)


def has_wheels(run: Run) -> bool:
    """Whether the run's robot has reaction wheels (then its row has the ``WHEEL_METRICS``)."""
    return bool(run.scenario.reaction_wheels.axes)


def has_target(run: Run) -> bool:
    """Whether the run has a target to catch (then its row has the ``CAPTURE_METRICS``)."""
    return run.scenario.target.present


def campaign_columns(runs: Sequence[Run]) -> list[str]:
    """:func:`run_columns` of a plan: its varied paths, the wheels' metrics if a run has wheels
    and the capture's if a run has a target (a campaign without them keeps the columns it had
    before they existed)."""
    return run_columns(
        varied_paths(runs),
        wheels=any(has_wheels(run) for run in runs),
        target=any(has_target(run) for run in runs),
    )


def format_value(value) -> str:
    """A value as campaign.csv writes it (floats exactly, a numpy float as the same Python
    float, NaN as an empty cell)."""
    if isinstance(value, float):
        return "" if math.isnan(value) else repr(float(value))
    return str(value)


def row_of(run: Run, report: dict) -> dict:
    """The campaign.csv row of a finished run (``report``: ``executors.evaluate``'s)."""
    s = run.scenario
    row = {
        "run_key": run.key,
        "scenario": s.id,
        "seed_index": run.seed_index,
        "seed": s.seed,
        "law": run.law,
        "scale": run.scale,
        "kp": run.kp,
        "kd": run.kd,
        "delta_q": s.noise.delta_q,
        "delta_v": s.noise.delta_v,
        "delta_u": s.noise.delta_u,
        "duration": s.duration,
    }
    row.update({path: value for path, value in run.varied if path not in row})
    metrics = metrics_of(wheels=has_wheels(run), target=has_target(run))
    row.update({m: float(report["metrics"].get(m, math.nan)) for m in metrics})
    row.update(
        wall_time=float(report["wall_time"]),
        cpu_time=float(report["cpu_time"]),
        status=report["status"],
        error=report["error"],
        worker=report["worker"],
    )
    row["error"] = " ".join(str(row["error"]).split())  # one line: rows are lines of the file
    return row


#: Every metric a row may have (the paper's, the wheels', the capture's), for reading rows.
_EVERY_METRIC = tuple(metrics_of(wheels=True, target=True))


def _parse_row(raw: dict) -> dict | None:
    """A campaign.csv row as values; None if it is not a complete row."""
    if None in raw or any(v is None for v in raw.values()):
        return None  # a short or long (damaged) line
    row = dict(raw)
    try:
        for key in ("scenario", "seed_index", "seed"):
            row[key] = int(row[key])
        metrics = [m for m in _EVERY_METRIC if m in row]
        numbers = ("scale", "delta_q", "delta_v", "delta_u", "duration", *metrics)
        for key in (*numbers, "wall_time", "cpu_time"):
            row[key] = float(row[key]) if row[key] != "" else math.nan
    except ValueError:
        return None
    return row


def read_campaign(path: Path, columns: Sequence[str] | None = RUN_COLUMNS) -> list[dict]:
    """The rows of a campaign.csv (complete rows only), in file order. ConfigError if its columns
    are not ``columns`` (:func:`run_columns` of the campaign's varied paths); ``None`` takes the
    file's own (a reader that knows no plan, such as an analysis script). A varied path's cells
    stay text."""
    return read_store(path, columns)[0]


def read_store(
    path: Path, columns: Sequence[str] | None = RUN_COLUMNS
) -> tuple[list[dict], list[int]]:
    """:func:`read_campaign`'s rows and the numbers of the damaged lines it left out: a line that
    is not UTF-8 or not a complete row of ``columns`` (a disk error, a hand edit). A last line
    without its newline (a run killed mid-write) is incomplete, not damaged: it is not counted."""
    if not path.exists():
        return [], []
    data = path.read_bytes()
    text = data[: data.rfind(b"\n") + 1].decode("utf-8", errors="surrogateescape")
    with io.StringIO(text, newline="") as f:
        reader = csv.DictReader(f)
        if reader.fieldnames is None:
            return [], []
        if columns is not None and list(reader.fieldnames) != list(columns):
            raise ConfigError(
                f"{path} has other columns than this version writes for this campaign "
                f"({', '.join(columns)}); choose another --out or move the file away"
            )
        rows, damaged = [], []
        for raw in reader:
            row = None if _has_bad_bytes(raw) else _parse_row(raw)
            if row is None:
                damaged.append(reader.line_num)
            else:
                rows.append(row)
        return rows, damaged


def _has_bad_bytes(raw: dict) -> bool:
    """Does a row hold bytes that were not UTF-8 (decoded as lone surrogates)?"""
    cells = [*raw.values(), *(raw.get(None) or [])]
    return any(isinstance(c, str) and any("\udc80" <= ch <= "\udcff" for ch in c) for c in cells)


def damaged_note(path: Path, lines: Sequence[int]) -> str:
    """The one line that reports :func:`read_store`'s damaged lines."""
    shown = ", ".join(map(str, lines[:5])) + (", ..." if len(lines) > 5 else "")
    return (
        f"note: {path}: {len(lines)} damaged line(s) left out (line {shown}: not UTF-8 or not "
        "a complete row); their runs are simulated again"
    )


class CampaignWriter:
    """Appends rows to campaign.csv (``columns``: :func:`run_columns`), each flushed to disk at
    once. A partial last line (a run killed mid-write) is cut off first."""

    def __init__(self, path: Path, columns: Sequence[str] = RUN_COLUMNS):
        self._path = path
        if path.exists() and path.stat().st_size:
            with open(path, "rb+") as f:
                data = f.read()
                if not data.endswith(b"\n"):
                    f.truncate(data.rfind(b"\n") + 1)
        new = not path.exists() or path.stat().st_size == 0
        self._file = open(path, "a", newline="", encoding="utf-8")  # noqa: SIM115
        self._writer = csv.DictWriter(self._file, fieldnames=list(columns))
        if new:
            self._writer.writeheader()
            self._flush()

    def _flush(self):
        self._file.flush()
        os.fsync(self._file.fileno())

    def write(self, row: dict) -> None:
        self._writer.writerow({key: format_value(value) for key, value in row.items()})
        self._flush()

    def close(self):
        self._file.close()


def latest_rows(runs: Sequence[Run], rows: Iterable[dict]) -> dict[str, dict]:
    """The last row of each planned run (a retried run appears more than once)."""
    planned = {run.key for run in runs}
    latest = {}
    for row in rows:
        if row["run_key"] in planned:
            latest[row["run_key"]] = row
    return latest


# The public names: docs/reference/api.md renders them (tests/test_docs.py).
__all__ = [
    "read_campaign",
    "latest_rows",
    "CampaignWriter",
]
