"""What ``python -m ffsat_drake.run`` and ``python -m ffsat_drake.sweep`` share: exit codes,
one-line usage errors, atomic file writes, Ctrl-C held back while files are written, and the
pool of worker processes that runs simulations in parallel.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import multiprocessing
import os
import signal
import tempfile
import threading
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from pathlib import Path

#: Exit codes: success, a simulation failed, bad input, interrupted (128 + SIGINT).
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_INTERRUPTED = 0, 1, 2, 130


class UsageError(ValueError):
    """A command-line mistake: reported as one line on stderr with exit code 2."""


class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line on stderr and exit code 2 (no usage dump)."""

    def error(self, message):
        self.exit(EXIT_USAGE, f"{self.prog}: error: {message}\n")


def check_out(out: Path) -> None:
    """Creates ``out`` if needed; UsageError unless it is a writable folder."""
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as e:
        raise UsageError(f"--out {str(out)!r} is not a writable folder: {e.strerror}") from None


def write_atomically(path: Path, write: Callable[[io.IOBase], None], mode: str = "wb") -> None:
    """Calls ``write(f)`` on a temporary file next to ``path``, then renames it to ``path``: a
    reader sees the old file or the whole new one, never a partial one."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode) as f:
            write(f)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


@contextlib.contextmanager
def interrupt_deferred():
    """Holds back Ctrl-C while a finished simulation's files and its summary row are written,
    so the two always agree; the interrupt is raised right after."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    received = []
    previous = signal.signal(signal.SIGINT, lambda *_: received.append(True))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
    if received:
        raise KeyboardInterrupt


def _ignore_sigint() -> None:
    # Workers leave Ctrl-C to the parent, which shuts the pool down and keeps what finished.
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def map_unordered(
    fn: Callable, calls: Sequence[tuple], *, jobs: int
) -> Iterator[tuple[int, object, BaseException | None]]:
    """Yields ``(i, fn(*calls[i]), None)`` for every call as it finishes: in this process for
    ``jobs = 1``, else in a pool of ``jobs`` worker processes (``fn`` and the arguments must
    pickle). A call whose worker died, or whose result could not be sent back, yields
    ``(i, None, error)`` instead of raising; a dead worker breaks the whole pool, so the calls
    still pending then yield their errors too, and the finished ones stay yielded.

    The workers fork from a clean single-threaded forkserver that has imported
    ffsat_drake.simulation (pydrake) once: fork itself is unsafe from a process with threads,
    e.g. a Jupyter kernel. They ignore Ctrl-C; the caller's KeyboardInterrupt (or closing this
    generator) shuts the pool down and stops them.
    """
    if jobs == 1:
        for i, args in enumerate(calls):
            yield i, fn(*args), None
        return
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["ffsat_drake.simulation"])
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=context, initializer=_ignore_sigint)
    processes = []
    try:
        pending = {pool.submit(fn, *args): i for i, args in enumerate(calls)}
        processes = list((pool._processes or {}).values())  # to stop them on Ctrl-C
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                i = pending.pop(future)
                try:
                    result = future.result()
                except Exception as e:  # noqa: BLE001 - a dead worker loses its call, not ours
                    yield i, None, e
                else:
                    yield i, result, None
    finally:
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            if process.is_alive():
                process.terminate()
