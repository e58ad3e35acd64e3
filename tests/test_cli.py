"""The executors shared by the run and sweep CLIs (``campaigns.executors``): results as they
finish, in this process or in local worker processes, and a dead worker reported as data instead
of an exception; and the atomic file writes (``util``)."""

import math
import os
from concurrent.futures.process import BrokenProcessPool

import pytest

from ffsat_drake.campaigns.executors import local_pool, map_unordered
from ffsat_drake.util import write_atomically


@pytest.mark.parametrize("jobs", [1, 2])
def test_every_call_yields_its_result_once(jobs):
    calls = [(float(k),) for k in range(5)]
    with local_pool(jobs) as executor:
        assert (executor is None) == (jobs == 1)  # one job: in this process
        got = {
            i: (result, error)
            for i, result, error in map_unordered(math.sqrt, calls, executor=executor)
        }
    assert got == {k: (math.sqrt(k), None) for k in range(5)}


def test_a_dead_worker_is_reported_not_raised():
    # os._exit kills the worker process outright (as a segfault or a Drake abort would).
    with local_pool(2) as executor:
        (outcome,) = list(map_unordered(os._exit, [(3,)], executor=executor))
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
