"""The executors shared by the run and sweep CLIs (``campaigns.executors``): results as they
finish, in this process or in local worker processes, and a dead worker reported as data instead
of an exception; the atomic file writes (``util``); and the one-line error report every command
uses (``cli.error_line``)."""

import math
import os
import signal
from concurrent.futures.process import BrokenProcessPool

import pytest

from ffsat_drake import cli
from ffsat_drake.campaigns.executors import interrupt_deferred, local_pool, map_unordered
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


def test_an_error_is_one_line_with_the_exit_code(capsys):
    """A message with line breaks and indentation (a ConfigError over several lines, a
    traceback-like text) becomes one line on stderr; bad input exits 2, a failed run 1."""
    message = ValueError("scenario 4:\n    noise.delta_q = -1.0\n\texpected >= 0")
    assert cli.error_line("prog", message) == cli.EXIT_USAGE == 2
    assert cli.error_line("prog", "failed:  twice", code=cli.EXIT_FAILED) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    assert captured.err.splitlines() == [
        "prog: error: scenario 4: noise.delta_q = -1.0 expected >= 0",
        "prog: error: failed: twice",
    ]


def test_ctrl_c_is_held_back_to_the_end_of_a_write(interruptible):
    written = []
    with pytest.raises(KeyboardInterrupt):
        with interrupt_deferred():
            os.kill(os.getpid(), signal.SIGINT)
            written.append("row")  # still runs: the interrupt waits for the block's end
    assert written == ["row"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored


def test_ignored_ctrl_c_stays_ignored_during_a_write(interruptible):
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # a background job's (the fixture restores)
    try:
        with interrupt_deferred():
            os.kill(os.getpid(), signal.SIGINT)
    except KeyboardInterrupt:
        pytest.fail("an ignored Ctrl-C interrupted")
    assert signal.getsignal(signal.SIGINT) == signal.SIG_IGN
