"""The worker pool shared by the run and sweep CLIs: results as they finish, in this process or
in workers, and a dead worker reported as data instead of an exception."""

import math
import os
from concurrent.futures.process import BrokenProcessPool

import pytest

from ffsat_drake.cli import map_unordered, write_atomically


@pytest.mark.parametrize("jobs", [1, 2])
def test_every_call_yields_its_result_once(jobs):
    calls = [(float(k),) for k in range(5)]
    got = {i: (result, error) for i, result, error in map_unordered(math.sqrt, calls, jobs=jobs)}
    assert got == {k: (math.sqrt(k), None) for k in range(5)}


def test_a_dead_worker_is_reported_not_raised():
    # os._exit kills the worker process outright (as a segfault or a Drake abort would).
    (outcome,) = list(map_unordered(os._exit, [(3,)], jobs=2))
    i, result, error = outcome
    assert i == 0 and result is None and isinstance(error, BrokenProcessPool)


def test_write_atomically_keeps_the_old_file_on_error(tmp_path):
    path = tmp_path / "summary.csv"
    path.write_text("old")

    def fail(f):
        f.write("half")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        write_atomically(path, fail, mode="w")
    assert path.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["summary.csv"]  # no temporary left behind
    write_atomically(path, lambda f: f.write("new"), mode="w")
    assert path.read_text() == "new"
