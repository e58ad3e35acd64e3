"""What ``python -m ffsat_drake.run`` and ``python -m ffsat_drake.sweep`` share (the CLI layer,
``docs/architecture.md``): exit codes, one-line usage errors, the parent parser of their common
options, the output folder check and the progress display.
"""

from __future__ import annotations

import argparse
import contextlib
import functools
import math
import os
import signal
import sys
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from ffsat_drake.campaigns.executors import swallowed_interrupts
from ffsat_drake.config import COMPENSATIONS, ROBOTS
from ffsat_drake.util import brief, format_duration

#: Exit codes: success, a simulation failed, bad input, interrupted (128 + SIGINT), terminated
#: (128 + SIGTERM).
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED, EXIT_TERMINATED = 0, 1, 2, 130, 143


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where Ctrl-C's KeyboardInterrupt would be (:func:`stop_signals`): the
    command stops the same way, keeping what finished, and exits with EXIT_TERMINATED."""


def exit_code(interrupt: KeyboardInterrupt) -> int:
    """EXIT_TERMINATED for a SIGTERM (:class:`Terminated`), EXIT_INTERRUPTED for Ctrl-C."""
    return EXIT_TERMINATED if isinstance(interrupt, Terminated) else EXIT_INTERRUPTED


@contextlib.contextmanager
def stop_signals(*, hold_after: bool = False):
    """While a command works: the first Ctrl-C (SIGINT) raises KeyboardInterrupt and the first
    SIGTERM :class:`Terminated`, so that the command writes what finished and exits 130 or 143;
    after either, another one exits at once with that code, whatever the command is doing (its
    worker processes follow: ``campaigns.executors.local_executor``). A signal ignored when
    the command started (a shell starts a background job with Ctrl-C ignored) stays ignored.
    Yields the list of the signals that came (empty, or one). On leaving with none: the
    previous handlers come back, or with ``hold_after`` (the process's own command, which
    only exits after this) the two signals are ignored to the end: the work is done and
    written, and a Ctrl-C in the interpreter's exit would be a traceback or a death by SIGINT
    (-2). After a signal the handlers stay: a second one must still end the command at once."""
    names = [s for s in (signal.SIGINT, signal.SIGTERM) if signal.getsignal(s) != signal.SIG_IGN]
    if threading.current_thread() is not threading.main_thread():
        names = []
    previous = {s: signal.getsignal(s) for s in names}
    came = []

    def now(signum, frame) -> None:
        code = EXIT_TERMINATED if signum == signal.SIGTERM else EXIT_INTERRUPTED
        with contextlib.suppress(Exception):
            print(f"\nstopped again: exiting now ({code})", file=sys.stderr)
        _exit_now(code)

    def first(signum, frame) -> None:
        came.append(signum)
        for s in names:
            signal.signal(s, now)
        raise Terminated() if signum == signal.SIGTERM else KeyboardInterrupt()

    hook = sys.unraisablehook

    def keep_swallowed(unraisable) -> None:
        """A stop raised in a weakref callback or ``__del__`` is lost there ("Exception
        ignored"): keep it for the run loop to raise (``executors.swallowed_interrupts``)."""
        if came and isinstance(unraisable.exc_value, KeyboardInterrupt):
            swallowed_interrupts.append(unraisable.exc_value)
        else:
            hook(unraisable)

    for s in names:
        signal.signal(s, first)
    sys.unraisablehook = keep_swallowed
    try:
        yield came
    finally:
        sys.unraisablehook = hook
        if not came:
            for s, handler in previous.items():
                signal.signal(s, signal.SIG_IGN if hold_after else handler)


def stoppable(main: Callable[..., int]) -> Callable[..., int]:
    """A command's ``main(argv)`` run under :func:`stop_signals`; a stop that reaches it
    (before any work began, or after the command kept what finished) is its exit code, not a
    traceback. After a stop the process ends there (``os._exit``, the output flushed): what
    finished is written and the workers are told to go, and the interpreter's own exit would
    join a stopped pool's threads (a wait without end if one is stuck) with Python's signal
    handlers gone, where a second Ctrl-C would kill it with -2 instead of 130. ``command =
    True`` (``python -m``: the process ends after it) holds the signals after a finished
    command (``stop_signals``' ``hold_after``)."""

    @functools.wraps(main)
    def wrapped(argv: Sequence[str] | None = None, *, command: bool = False) -> int:
        stopped = [True]  # a stop before stop_signals yields is one too
        try:
            with stop_signals(hold_after=command) as stopped:
                try:
                    code = main(argv)
                except KeyboardInterrupt as e:
                    code = exit_code(e)
        except KeyboardInterrupt as e:  # it came as the command ended: its work is written
            code = exit_code(e)
        if stopped:
            _exit_now(code)
        return code

    return wrapped


#: How long [s] an ending command waits for its worker processes to go (they exit as soon as
#: they see it end: ``campaigns.executors.local_executor``).
CHILDREN_GRACE = 5.0


def _exit_now(code: int) -> None:
    """Ends the process with ``code``, the output flushed and the pool's named semaphores
    removed (``multiprocessing``'s own first exit step; skipped, its resource tracker would
    warn of "leaked semaphore objects") once the workers are gone (up to CHILDREN_GRACE s): a
    worker still starting reads them by name. (``map_unordered`` defers Ctrl-C while it forks
    them, so every worker started is one of ``active_children``.)"""
    import multiprocessing
    from multiprocessing import util

    deadline = time.monotonic() + CHILDREN_GRACE
    with contextlib.suppress(Exception):
        while multiprocessing.active_children() and time.monotonic() < deadline:
            time.sleep(0.05)
        util._run_finalizers(0)
    with contextlib.suppress(Exception):
        sys.stdout.flush()
        sys.stderr.flush()
    os._exit(code)


class UsageError(ValueError):
    """A command-line mistake: reported as one line on stderr with exit code 2."""


def error_line(prog: str, what: object, *, code: int = EXIT_USAGE) -> int:
    """Prints ``prog: error: what`` on stderr as one line (a message's line breaks and runs of
    spaces become single spaces) and returns ``code``: how every command reports bad input
    (exit 2) or a failed run."""
    print(f"{prog}: error: {' '.join(str(what).split())}", file=sys.stderr)
    return code


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit code 2 (no usage dump)."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def make_parser(*, prog: str, description: str, out: str) -> Parser:
    """A command's parser with the options ``run`` and ``sweep`` share (``out``: the default
    output folder) already in it, from one parent parser."""
    return Parser(prog=prog, description=description, parents=[_common_options(out=out)])


def _common_options(*, out: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(add_help=False)
    parser.add_argument(
        "--scenarios",
        type=int,
        nargs="+",
        metavar="ID",
        help="scenario ids (default: every scenario, 0-8 for the paper's)",
    )
    parser.add_argument(
        "--duration",
        type=float,
        metavar="S",
        help="simulated time of every run [s] (default: each scenario's, 100)",
    )
    parser.add_argument(
        "--compensation",
        choices=list(COMPENSATIONS),
        help="noise compensation between the sensors and the controller (default: each "
        "scenario's, none as in the paper)",
    )
    parser.add_argument(
        "--robot",
        choices=list(ROBOTS),
        help="a shipped robot to run the scenarios on (default: paper, the paper's 3R "
        "satellite); a --config file applies over it",
    )
    parser.add_argument(
        "--config",
        type=Path,
        metavar="FILE.yaml",
        help="YAML file whose scenarios extend or override the paper's (see README); give "
        "your own robot here",
    )
    parser.add_argument(
        "--out", type=out_folder, default=Path(out), metavar="DIR", help=f"output folder ({out})"
    )
    parser.add_argument(
        "--jobs",
        type=int,
        metavar="N",
        default=os.cpu_count() or 1,
        help="worker processes (default: the number of CPU cores)",
    )
    parser.add_argument(
        "--max-wall-time",
        type=float,
        default=0.0,
        metavar="S",
        help="wall-clock budget of each run [s]: a run still going after it is recorded as "
        "stopped, with how far it got, and the others go on (default 0: none); a run whose "
        "integrator steps collapse (a diverging loop, e.g. a coarse differentiated encoder) "
        "can otherwise take hours",
    )
    return parser


def check_jobs(jobs: int) -> None:
    """UsageError unless ``jobs`` is a positive integer."""
    if jobs < 1:
        raise UsageError(f"--jobs must be a positive integer, got {jobs}")


def out_folder(text: str) -> Path:
    """The type of every command's ``--out``: a folder's path. An empty one is refused (as a
    Path it is "." and the results would land in the working directory unasked)."""
    if not text.strip():
        raise argparse.ArgumentTypeError(
            f"{brief(text)} names no folder (write --out . for the working directory)"
        )
    return Path(text)


def check_max_wall_time(seconds: float) -> None:
    """UsageError unless ``seconds`` is a finite number >= 0 (0: no budget)."""
    if not (math.isfinite(seconds) and seconds >= 0):
        raise UsageError(f"--max-wall-time must be a finite number >= 0 [s], got {seconds}")


def check_out(out: Path) -> None:
    """Creates ``out`` if needed; UsageError unless it is a writable folder."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as e:
        raise UsageError(
            f"--out {brief(str(out))} is not a writable folder: {e.strerror}"
        ) from None


class Progress:
    """What a long command shows while it works: plain lines (``line``), and on a terminal one
    status line updated in place (``status``): the runs done of those planned, the time left
    estimated from the rate so far, and any extra text (e.g. the simulated time of the running
    runs). Not on a terminal (a log, a pipe, CI) only the plain lines appear."""

    def __init__(self, *, stream=None, live: bool | None = None):
        self._stream = stream or sys.stdout
        self.live = self._stream.isatty() if live is None else live
        self._shown = 0
        self._start = time.monotonic()

    def line(self, text: str) -> None:
        self._clear()
        print(text, file=self._stream, flush=True)

    def status(self, done: int, total: int, extra: str = "", *, fraction: float | None = None):
        """Shows ``done`` of ``total`` and the time left, from ``fraction`` (the share of the
        work done, e.g. of the simulated time) if given, else from done / total."""
        if not self.live:
            return
        elapsed = time.monotonic() - self._start
        fraction = done / total if fraction is None and total else fraction
        left = ""
        if fraction and 0 < fraction < 1 and elapsed > 1:
            left = f", ~{format_duration(elapsed * (1 - fraction) / fraction)} left"
        text = f"[{done}/{total} done, {format_duration(elapsed)}{left}] {extra}".rstrip()
        width = max(20, _terminal_width() - 1)
        text = text[:width]
        self._stream.write("\r" + text + " " * max(0, self._shown - len(text)))
        self._stream.flush()
        self._shown = len(text)

    def _clear(self) -> None:
        if self._shown:
            self._stream.write("\r" + " " * self._shown + "\r")
            self._shown = 0

    def close(self) -> None:
        self._clear()


def runs_status(display: Progress, label: Callable) -> Callable[[int, int, list], None]:
    """A ``campaigns.runner.run_campaign`` status callback that shows on ``display`` the runs
    done of those to run, each running run (``label(run)``) with its simulated time, and the
    time left from the share of the simulated time done."""

    def status(done: int, todo: int, running: list) -> None:
        extra = "  ".join(f"{label(r)} {t:.0f}/{r.scenario.duration:g} s" for r, t in running)
        simulated = done + sum(t / r.scenario.duration for r, t in running)
        display.status(done, todo, extra, fraction=simulated / max(todo, 1))

    return status


def _terminal_width() -> int:
    try:
        columns = os.get_terminal_size().columns
    except OSError:
        columns = 0
    return columns if columns >= 40 else 100
