"""Where simulations run: one :func:`map_unordered` over any ``concurrent.futures`` executor — a
pool of local worker processes (:func:`local_executor`) or a Dask cluster
(``Client.get_executor()``, :func:`dask_client`) — and the task every executor runs
(:func:`evaluate`). Also Ctrl-C held back while a finished run's files are written.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import multiprocessing
import os
import platform
import signal
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Executor, ProcessPoolExecutor, wait
from multiprocessing import forkserver
from multiprocessing.managers import SyncManager

from ffsat_drake.analysis.metrics import summarize
from ffsat_drake.config import ConfigError, Scenario
from ffsat_drake.util import package_version


@contextlib.contextmanager
def interrupt_deferred():
    """Holds back Ctrl-C (and SIGTERM, when a Python handler takes it: ``cli.stop_signals``)
    while a finished simulation's files and its summary row are written, so the two always
    agree; the signal's handler runs right after (KeyboardInterrupt, by default). A signal
    ignored (a shell starts a background job with Ctrl-C ignored) or left to the system's
    default action stays so, here as everywhere else."""
    held = [s for s in (signal.SIGINT, signal.SIGTERM) if callable(signal.getsignal(s))]
    if threading.current_thread() is not threading.main_thread() or not held:
        yield
        return
    received = []
    previous = {s: signal.signal(s, lambda signum, _: received.append(signum)) for s in held}
    try:
        yield
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)
    if received:
        previous[received[0]](received[0], None)


def _context() -> multiprocessing.context.BaseContext:
    """Where worker processes come from: a clean single-threaded forkserver that has imported
    ``ffsat_drake.simulation`` (pydrake) once (fork itself is unsafe from a process with
    threads, e.g. a Jupyter kernel). The pools and the progress mapping's manager share it."""
    context = multiprocessing.get_context("forkserver")
    context.set_forkserver_preload(["ffsat_drake.simulation"])
    if threading.current_thread() is threading.main_thread():
        # Started with Ctrl-C ignored (kept across its exec), so that a Ctrl-C from the
        # terminal, which reaches the whole process group, cannot kill it in its seconds of
        # preloading with a traceback; it ignores Ctrl-C afterwards anyway, and so do its
        # children. This process's own Ctrl-C is ignored only for the spawn itself.
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        try:
            forkserver.ensure_running()
        finally:
            signal.signal(signal.SIGINT, previous)
    return context


def _lifeline(context) -> tuple:
    """(reader, writer): a one-way pipe whose write end only this process holds (a forkserver
    child gets only the descriptors passed to it). Nothing is ever written: the reader sees the
    end of the pipe when the writer is closed, or when this process dies by any signal,
    SIGKILL included (the kernel closes its descriptors)."""
    return context.Pipe(duplex=False)


#: A child's exit code when its lifeline ends (its owner died or closed it).
ORPHANED = 70


def _start_child(lifeline) -> None:
    """The first thing a worker (or the progress mapping's manager) does: leave Ctrl-C to the
    parent, which shuts the pool down and keeps what finished, and exit at once when the
    ``lifeline`` ends. The forkserver is the worker's parent and outlives a killed main process
    (each child holds it open), so the pipe, not the parent pid, says the owner is gone."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        try:
            lifeline.recv_bytes()  # blocks without the GIL; nothing is ever sent
        except (EOFError, OSError):
            pass
        os._exit(ORPHANED)

    threading.Thread(target=watch, name="ffsat-lifeline", daemon=True).start()


class _LocalPool(ProcessPoolExecutor):
    """A ProcessPoolExecutor whose workers exit when this process dies or the pool shuts down
    (:func:`_start_child`); a worker still busy at ``shutdown`` is not waited for."""

    def __init__(self, jobs: int):
        context = _context()
        reader, self._lifeline = _lifeline(context)
        super().__init__(
            max_workers=jobs, mp_context=context, initializer=_start_child, initargs=(reader,)
        )

    def shutdown(self, wait: bool = True, *, cancel_futures: bool = False) -> None:
        super().shutdown(wait=wait, cancel_futures=cancel_futures)
        self._lifeline.close()  # every worker still alive exits now


def local_executor(jobs: int) -> ProcessPoolExecutor:
    """A pool of ``jobs`` worker processes (forked from :func:`_context`'s forkserver). They
    ignore Ctrl-C (the caller stops them), and exit when this process dies, by any signal, or
    the pool shuts down: none outlives its owner by more than an instant."""
    return _LocalPool(jobs)


#: Interrupts that Python could not raise where they came: a signal handler's
#: KeyboardInterrupt raised inside a weakref callback or a ``__del__`` is printed as "Exception
#: ignored" and lost. ``cli.stop_signals`` keeps them here; :func:`map_unordered` raises them at
#: its next wait, so the command still stops (and prints no traceback).
swallowed_interrupts: list[KeyboardInterrupt] = []


def _raise_swallowed_interrupt() -> None:
    if swallowed_interrupts:
        raise swallowed_interrupts.pop()


def map_unordered(
    fn: Callable,
    calls: Sequence[tuple],
    *,
    executor: Executor | None,
    on_wait: Callable[[], None] | None = None,
    poll: float = 0.5,
) -> Iterator[tuple[int, object, BaseException | None]]:
    """Yields ``(i, fn(*calls[i]), None)`` for every call as it finishes: in this process for
    ``executor = None``, else on the executor (``fn`` and the arguments must pickle). A call
    whose worker died, or whose result could not be sent back, yields ``(i, None, error)``
    instead of raising (a dead local worker breaks the whole pool: the calls still pending then
    yield their errors too). ``on_wait()``, if given, is called every ``poll`` seconds while
    the executor works (a progress display). An interrupt Python swallowed
    (:data:`swallowed_interrupts`) is raised at the next call or wait. The caller's
    KeyboardInterrupt, or closing this
    generator, cancels what has not finished and stops local workers (:func:`local_executor`'s
    shut down at once); the executor itself stays the caller's."""
    if executor is None:
        for i, args in enumerate(calls):
            _raise_swallowed_interrupt()
            yield i, fn(*args), None
        return
    # A local pool forks its workers in submit: a Ctrl-C mid-fork would leave one to start
    # after this process has ended and removed the pool's semaphores (a traceback).
    with interrupt_deferred():
        pending = {executor.submit(fn, *args): i for i, args in enumerate(calls)}
    try:
        while pending:
            _raise_swallowed_interrupt()
            done, _ = wait(pending, timeout=poll, return_when=FIRST_COMPLETED)
            if not done and on_wait is not None:
                on_wait()
            for future in done:
                i = pending.pop(future)
                try:
                    result = future.result()
                except Exception as e:  # noqa: BLE001 - a dead worker loses its call, not ours
                    yield i, None, e
                else:
                    yield i, result, None
    finally:
        for future in pending:
            future.cancel()
        if pending and isinstance(executor, ProcessPoolExecutor):
            processes = list((executor._processes or {}).values())
            executor.shutdown(wait=False, cancel_futures=True)
            for process in processes:
                if process.is_alive():
                    process.terminate()


@contextlib.contextmanager
def local_pool(jobs: int):
    """:func:`local_executor` as a context (None for ``jobs = 1``: run in this process)."""
    if jobs <= 1:
        yield None
        return
    executor = local_executor(jobs)
    try:
        yield executor
    finally:
        executor.shutdown(wait=False, cancel_futures=True)


class SimulatedTimes:
    """The simulated time of each running simulation, for a progress display: ``times``, the
    mapping the simulations write (``simulation.run_one``'s ``times``), shared with local worker
    processes through a ``multiprocessing`` manager process when there are any (it exits when
    this process dies or :meth:`close` is called), else a dict that calls ``redraw()`` at each
    write (in this process nothing else runs while a simulation does)."""

    def __init__(self, redraw, *, shared: bool):
        self._redraw = redraw
        self._manager = None
        if shared:
            context = _context()
            reader, self._lifeline = _lifeline(context)
            self._manager = SyncManager(ctx=context)
            self._manager.start(_start_child, (reader,))
            self.times = self._manager.dict()
        else:
            self.times = _Notifying(redraw)

    def close(self) -> None:
        if self._manager is not None:
            self._manager.shutdown()
            self._lifeline.close()


class _Notifying(dict):
    def __init__(self, callback):
        super().__init__()
        self._callback = callback

    def __setitem__(self, key, value):
        super().__setitem__(key, value)
        self._callback()


# ---------------------------------------------------------------------------------------------
# The task.


def evaluate(
    scenario: Scenario,
    seed: int,
    keep_results: bool = False,
    times=None,
    key=None,
    *,
    max_wall_time: float = 0.0,
) -> dict:
    """Simulates ``scenario`` with noise seed ``seed`` and returns plain data: ``status``
    ("ok", "failed", "stopped" by ``max_wall_time`` [s] > 0, or ``capture.MISSED``),
    ``metrics`` (metrics.METRICS; empty unless ok or missed), ``error``, ``wall_time`` and
    ``cpu_time`` [s] (their ratio shows how much of a core the run had), ``worker``
    (host:pid) and, with ``keep_results``, the results arrays. Never raises for a failed
    simulation. Builds its own diagram: a worker needs only this function and the values.
    ``times[key]`` follows the simulated time if ``times`` is given (``simulation.run_one``).
    """
    from ffsat_drake.simulation import run_one  # here: a command refuses bad input first

    scenario = dataclasses.replace(scenario, seed=seed)
    cpu_start = time.process_time()
    outcome = run_one(scenario, times, key, max_wall_time=max_wall_time)
    report = {
        "status": outcome["status"],
        "metrics": {},
        "error": outcome.get("error", ""),
        "wall_time": outcome["wall_time"],
        "cpu_time": time.process_time() - cpu_start,
        "worker": f"{platform.node()}:{os.getpid()}",
    }
    if "results" in outcome:  # ok, or a missed grasp: measured
        try:
            report["metrics"] = summarize(
                outcome["results"], steady_fraction=scenario.steady_fraction
            )
        except Exception as e:  # noqa: BLE001 - recorded like a failed simulation
            report.update(status="failed", error=f"{type(e).__name__}: {e}")
        if keep_results:
            report["results"] = outcome["results"]
    return report


LOST = "lost"
"""The status of a run the executor lost (a worker died): redone on resume."""


def lost(error: BaseException) -> dict:
    """The :func:`evaluate` report of a run the executor lost."""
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
# Dask.


def _worker_versions() -> dict:
    """Runs on every Dask worker before the campaign: can it import the project?"""
    import ffsat_drake.simulation  # noqa: F401 - the import is the check (and warms pydrake)

    return {"ffsat_drake": package_version("ffsat_drake"), "drake": package_version("drake")}


@contextlib.contextmanager
def dask_client(address: str, *, jobs: int, timeout: float, progress=print):
    """A connected ``dask.distributed.Client``: to the scheduler at ``address``, or to a new
    ``LocalCluster`` of ``jobs`` single-threaded worker processes for ``address = "local"``.
    Waits (up to ``timeout`` s) for a worker and checks that the workers can import
    ffsat_drake. ConfigError if Dask is missing, the scheduler unreachable or no worker usable.
    Its ``get_executor(pure=False, retries=0)`` is what :func:`map_unordered` takes."""
    try:
        import dask
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError(
            "--dask needs Dask: pip install 'ffsat_drake[cluster]' (or 'dask[distributed]')"
        ) from None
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
                raise ConfigError(
                    f"--dask {address}: no Dask scheduler reachable there within {timeout:g} s "
                    f"({type(e).__name__}: {detail})"
                ) from None
        stack.callback(client.close)
        try:
            client.wait_for_workers(1, timeout=timeout)
        except (TimeoutError, OSError):
            raise ConfigError(
                f"--dask {address}: the scheduler has no worker after {timeout:g} s; start "
                f"some with `dask worker {client.scheduler.address}`"
            ) from None
        try:
            versions = client.run(_worker_versions)
        except Exception as e:  # noqa: BLE001 - ModuleNotFoundError on the workers, mostly
            raise ConfigError(
                f"--dask {address}: the workers cannot run ffsat_drake ({type(e).__name__}: "
                f"{' '.join(str(e).split())}); install it on every worker"
            ) from None
        mine = _worker_versions()
        for worker, theirs in versions.items():
            if theirs != mine:
                progress(f"warning: worker {worker} has {theirs}, this process {mine}")
        yield client
