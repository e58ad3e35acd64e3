"""Nothing outlives a command: the worker processes, their forkserver, the progress mapping's
manager and the resource tracker end within seconds of the main process, however it ends —
SIGKILL included; Ctrl-C exits 130 and SIGTERM 143, keeping what finished, and a second one
exits at once (``campaigns.executors``, ``cli.stop_signals``). The processes are found through
``/proc`` (``process_tree``): every descendant seen while the main process lives must be gone
after it."""

from __future__ import annotations

import os
import pty
import random
import signal
import subprocess
import sys
import time

import pytest
from process_tree import alive, descendants

from ffsat_drake import cli
from ffsat_drake.campaigns.executors import interrupt_deferred

#: How long [s] a child may outlive its main process (the brief's "a few seconds"; it polls
#: nothing: a pipe's end wakes it, then it needs the GIL of a busy simulation).
GRACE = 5.0
#: A generous bound [s] for "does not hang": an interrupted command on a loaded 2-core machine.
NO_HANG = 60.0

pytestmark = pytest.mark.skipif(not os.path.isdir("/proc/self"), reason="needs Linux /proc")


def _start(module: str, args: list[str], out, *, terminal: bool = False) -> subprocess.Popen:
    """``python -m ffsat_drake.<module> args --out out`` in its own session (a Ctrl-C from a
    terminal reaches the whole foreground group: :func:`_interrupt` sends it so); with
    ``terminal``, stdout is a pseudo-terminal, so the live display and its manager process
    run."""
    stdout = subprocess.PIPE
    if terminal:
        leader, stdout = pty.openpty()
    process = subprocess.Popen(
        [sys.executable, "-m", f"ffsat_drake.{module}", *args, "--out", str(out)],
        stdout=stdout,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )
    if terminal:
        os.close(stdout)
        process.terminal = leader  # read by _drain, closed by _finish
    return process


def _watch(process: subprocess.Popen, condition, *, what: str, timeout: float = 600.0) -> set:
    """The descendants seen while waiting for ``condition(seen)``, ``process`` still running."""
    seen, deadline = set(), time.monotonic() + timeout
    while not condition(seen := seen | descendants(process.pid)):
        _drain(process)
        if process.poll() is not None:
            pytest.fail(f"the process ended ({process.returncode}) before {what}")
        if time.monotonic() > deadline:
            process.kill()
            pytest.fail(f"no {what} within {timeout:g} s")
        time.sleep(0.05)
    return seen


def _drain(process: subprocess.Popen) -> None:
    """Reads what the command wrote to its terminal, so that it never blocks on a full one."""
    leader = getattr(process, "terminal", None)
    if leader is not None:
        import select

        while select.select([leader], [], [], 0)[0]:
            try:
                if not os.read(leader, 65536):
                    break
            except OSError:
                break


def _workers(count: int):
    """A condition: at least ``count`` forkserver children (workers, the manager) running."""

    def enough(seen: set) -> bool:
        return len(seen) >= count + 2  # the resource tracker and the forkserver besides

    return enough


def _interrupt(process: subprocess.Popen, signum: int = signal.SIGINT) -> None:
    os.killpg(process.pid, signum) if signum == signal.SIGINT else os.kill(process.pid, signum)


def _finish(process: subprocess.Popen, seen: set) -> tuple[int, str, float]:
    """(exit code, stderr, seconds until exit); fails if it hangs or a child outlives it."""
    start = time.monotonic()
    try:
        _, stderr = process.communicate(timeout=NO_HANG)
    except subprocess.TimeoutExpired:
        process.kill()
        _, stderr = process.communicate()
        pytest.fail(f"no exit within {NO_HANG:g} s of the signal: {stderr[-2000:]}")
    took = time.monotonic() - start
    if getattr(process, "terminal", None) is not None:
        os.close(process.terminal)
    deadline = time.monotonic() + GRACE
    while alive(seen) and time.monotonic() < deadline:
        time.sleep(0.1)
    left = alive(seen)
    for pid, _ in left:  # leave nothing behind, even when failing
        os.kill(pid, signal.SIGKILL)
    assert not left, f"still alive {GRACE:g} s after the main process: {sorted(left)}"
    return process.returncode, stderr, took


RUN = ["--scenarios", "0", "1", "--duration", "2", "--jobs", "2"]


def test_ctrl_c_exits_130_and_leaves_no_process(tmp_path, interruptible):
    process = _start("run", RUN, tmp_path / "out")
    seen = _watch(process, _workers(2), what="two workers")
    _interrupt(process)
    code, stderr, _ = _finish(process, seen)
    assert code == cli.EXIT_INTERRUPTED, stderr
    assert "Traceback" not in stderr


def test_a_second_ctrl_c_exits_130_at_once(tmp_path, interruptible):
    process = _start("run", RUN, tmp_path / "out")
    seen = _watch(process, _workers(2), what="two workers")
    _interrupt(process)
    time.sleep(0.2)  # the first is being handled: finished runs written, workers stopped
    _interrupt(process)
    code, stderr, _ = _finish(process, seen)
    assert code == cli.EXIT_INTERRUPTED, stderr
    assert "Traceback" not in stderr


@pytest.mark.slow
def test_sigterm_stops_like_ctrl_c_with_143(tmp_path):
    """SIGTERM to the main process alone (as a job scheduler sends it): what finished is kept,
    the rest marked interrupted, exit 143."""
    out = tmp_path / "out"
    process = _start("run", [*RUN[:-2], "--jobs", "1"] + ["--scenarios", "0", "1", "2"], out)
    seen = _watch(process, lambda _: (out / "scenario_0.npz").exists(), what="scenario_0.npz")
    _interrupt(process, signal.SIGTERM)
    code, stderr, _ = _finish(process, seen)
    assert code == cli.EXIT_TERMINATED, stderr
    assert "interrupted" in stderr and "Traceback" not in stderr
    summary = (out / "summary.md").read_text()
    assert "| 0 | ok |" in summary and "| 2 | interrupted |" in summary


@pytest.mark.slow
def test_ctrl_c_at_random_moments_never_hangs(tmp_path, interruptible):
    """12 interrupts at seeded random moments between the first worker and the end of the run:
    each exits 130 within NO_HANG s and leaves no process (the audit saw 1 hang in 14)."""
    rng = random.Random(27)
    for attempt in range(12):
        process = _start("run", RUN, tmp_path / f"out_{attempt}")
        seen = _watch(process, _workers(1), what="a worker")
        wait_until = time.monotonic() + rng.uniform(0.0, 8.0)
        while time.monotonic() < wait_until and process.poll() is None:
            seen |= descendants(process.pid)
            time.sleep(0.05)
        if process.poll() is None:
            _interrupt(process)
        code, stderr, _ = _finish(process, seen)
        assert "Traceback" not in stderr, (attempt, stderr)
        if code == cli.EXIT_OK:  # it was done (and written) before the interrupt came
            summary = (tmp_path / f"out_{attempt}" / "summary.md").read_text()
            assert "| 1 | ok |" in summary and "interrupted" not in summary, (attempt, code)
        else:
            assert code == cli.EXIT_INTERRUPTED, (attempt, code, stderr)


@pytest.mark.slow
@pytest.mark.parametrize("row", ["| 0 |", "| 1 |"])
def test_ctrl_c_as_the_command_ends_is_no_traceback(row, tmp_path, interruptible):
    """A Ctrl-C while the finished command prints its table (row 0) or exits (row 1): 130 or
    0, never a traceback nor a death by SIGINT (-2) in the interpreter's exit."""
    process = _start("run", RUN, tmp_path / "out")
    seen = set()
    for line in process.stdout:
        seen |= descendants(process.pid)
        if line.startswith(row):
            _interrupt(process)
            break
    code, stderr, _ = _finish(process, seen)
    assert code in (cli.EXIT_INTERRUPTED, cli.EXIT_OK), (code, stderr)
    assert "Traceback" not in stderr


@pytest.mark.slow
def test_nothing_outlives_a_killed_sweep(tmp_path):
    """SIGKILL to ``sweep --jobs 2`` (on a terminal, so its progress manager runs too) while
    both workers simulate: the workers, the manager, the forkserver and the resource tracker
    are all gone within GRACE s."""
    args = ["--scenarios", "0", "--seeds", "4", "--duration", "20", "--jobs", "2"]
    process = _start("sweep", args, tmp_path / "out", terminal=True)
    seen = _watch(process, _workers(3), what="two workers and the manager")
    time.sleep(1.0)  # the workers are simulating, not waiting for work
    process.kill()
    _finish(process, seen | descendants(process.pid))


def test_sigterm_is_held_while_files_are_written():
    """``interrupt_deferred`` holds SIGTERM back under ``cli.stop_signals`` as it holds Ctrl-C:
    nothing is raised inside the block, Terminated right after it."""
    reached_end = False
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with pytest.raises(cli.Terminated), cli.stop_signals():
        with interrupt_deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(0.05)  # the handler runs between bytecodes: it had its chance
            reached_end = True
    assert reached_end
    for s, handler in saved.items():  # a signal came: they now exit at once; put them back
        signal.signal(s, handler)


def test_an_interrupt_python_swallowed_still_stops_the_loop(capsys):
    """A Ctrl-C that lands in a weakref callback or a ``__del__`` is printed as "Exception
    ignored" and lost (CI saw it once in 12 random interrupts): ``stop_signals`` keeps it and
    the run loop raises it at its next call, with no traceback printed."""
    from ffsat_drake.campaigns import executors

    class RaisesOnDelete:
        def __del__(self):
            raise KeyboardInterrupt  # where the first signal's handler would have raised

    calls, handlers = [], {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        with pytest.raises(KeyboardInterrupt), cli.stop_signals() as came:
            came.append(signal.SIGINT)  # the first Ctrl-C came, its raise went to __del__
            RaisesOnDelete()  # collected at once: the KeyboardInterrupt is "unraisable"
            list(executors.map_unordered(calls.append, [(1,), (2,)], executor=None))
    finally:  # after a stop the command's handlers stay (a second one exits): not pytest's
        for s, handler in handlers.items():
            signal.signal(s, handler)
    assert calls == [] and executors.swallowed_interrupts == []
    assert "Traceback" not in capsys.readouterr().err
