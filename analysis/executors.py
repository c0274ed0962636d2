"""Where runs execute: in this process, a local process pool, or a Dask cluster.

An :class:`Executor` maps a picklable function over picklable items and yields
``(index, result)`` pairs as they complete (any order). A task that could not be executed
(a crashed worker, an unpicklable result) yields its exception as the result instead of
raising, so that one bad run never stops a long experiment.

* :class:`InProcessExecutor` (``local``) — a plain loop, for debugging and small runs;
* :class:`ProcessExecutor` (``process``) — :class:`concurrent.futures.ProcessPoolExecutor`
  with ``workers`` processes (``spawn`` start method: safe with threads and CasADi). An
  interrupt terminates the workers (:meth:`Executor.terminate`); a worker whose parent
  was killed (``kill -9``) exits within 0.5 s, so no worker or resource tracker is left;
* :class:`DaskExecutor` (``dask``) — ``dask.distributed``: a :class:`LocalCluster` of
  ``workers`` single-threaded workers by default, or the scheduler at ``scheduler``
  (``tcp://host:8786``) for sweeps that outgrow one machine.

Results are the same whichever executor runs them, as long as the function's result
depends only on its item (see :func:`analysis.experiment.execute`).
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import uuid
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from typing import Any

from gmpc.errors import ValidationError, check_positive, require_extra, unknown_name

__all__ = ["Executor", "InProcessExecutor", "ProcessExecutor", "DaskExecutor", "EXECUTORS",
           "make_executor", "default_workers"]

#: Executor names accepted by :func:`make_executor`.
EXECUTORS = ("local", "process", "dask")


def default_workers() -> int:
    """Usable CPU cores (at least 1)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


class Executor(ABC):
    """Maps a function over items; a context manager that frees its workers on exit.

    Attributes:
        name: Executor name (one of :data:`EXECUTORS`).
        workers: Number of parallel workers (1 in process).

    """

    name: str = ""
    workers: int = 1

    @abstractmethod
    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """Yield ``(i, fn(items[i]))`` as tasks complete, in any order.

        An exception that escapes the task (or the transport) is yielded as the result.
        """

    def close(self) -> None:  # noqa: B027 - optional hook, a no-op by default
        """Release workers (idempotent)."""

    def terminate(self) -> None:
        """Release workers at once, abandoning running tasks (on an interrupt)."""
        self.close()

    def __enter__(self) -> Executor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def describe(self) -> str:
        """One line for reports."""
        return f"{self.name} ({self.workers} worker{'s' if self.workers != 1 else ''})"


class InProcessExecutor(Executor):
    """Runs every task in this process, in order."""

    name = "local"

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """See :meth:`Executor.map`."""
        for i, item in enumerate(items):
            try:
                yield i, fn(item)
            except Exception as exc:  # reported as the task's result
                yield i, exc


def _watch_parent(parent: int, period_s: float = 0.5) -> None:
    """Pool-worker initializer: exit when the parent process is gone (killed with -9).

    A worker blocked on its task queue would otherwise outlive a killed parent (and keep
    the resource tracker alive with it); this daemon thread checks every ``period_s``.
    """
    import threading
    import time

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(period_s)

    threading.Thread(target=watch, name="gmpc-parent-watch", daemon=True).start()


class ProcessExecutor(Executor):
    """A local pool of ``workers`` processes.

    Args:
        workers: Processes (default: the usable cores).
        start_method: ``spawn`` (default), ``forkserver`` or ``fork``.

    """

    name = "process"

    def __init__(self, workers: int | None = None, start_method: str = "spawn") -> None:
        self.workers = check_positive("workers", workers if workers is not None
                                      else default_workers(), integer=True)
        if start_method not in multiprocessing.get_all_start_methods():
            raise unknown_name("start_method", start_method,
                               multiprocessing.get_all_start_methods())
        self._pool = ProcessPoolExecutor(self.workers,
                                         mp_context=multiprocessing.get_context(start_method),
                                         initializer=_watch_parent, initargs=(os.getpid(),))

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """See :meth:`Executor.map`."""
        futures = {self._pool.submit(fn, item): i for i, item in enumerate(items)}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in done:
                try:
                    yield futures[fut], fut.result()
                except Exception as exc:  # broken pool, pickling
                    yield futures[fut], exc

    def close(self) -> None:
        """Shut the pool down (waits for running tasks, cancels queued ones)."""
        self._pool.shutdown(wait=True, cancel_futures=True)

    def terminate(self) -> None:
        """Stop now: cancel queued tasks, terminate the workers, reap them (idempotent)."""
        procs = list(getattr(self._pool, "_processes", {}).values())
        self._pool.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5)
            if p.is_alive():  # pragma: no cover - a worker that ignores SIGTERM
                p.kill()
                p.join(timeout=5)


class DaskExecutor(Executor):
    """``dask.distributed``: a local cluster, or an existing scheduler.

    Args:
        workers: Workers of the local cluster (default: the usable cores); ignored with
            ``scheduler``.
        scheduler: Address of a running scheduler (``tcp://host:8786``); ``None`` starts a
            :class:`distributed.LocalCluster`.
        processes: Local cluster workers are processes (default) or threads of this
            process (faster to start; the task function must then be thread-safe).
        threads_per_worker: Threads per local worker.
        connect_timeout_s: How long to try to reach ``scheduler`` (s) before the one-line
            :class:`~gmpc.errors.ValidationError` naming it.

    """

    name = "dask"

    def __init__(self, workers: int | None = None, scheduler: str | None = None,
                 processes: bool = True, threads_per_worker: int = 1,
                 connect_timeout_s: float = 10.0) -> None:
        require_extra("dask", "executor 'dask'")
        from distributed import Client, LocalCluster

        self.scheduler = scheduler
        self._cluster = None
        if scheduler:
            try:
                self._client = Client(scheduler, timeout=connect_timeout_s)
            except (OSError, TimeoutError, ValueError, TypeError) as exc:
                raise ValidationError("scheduler", f"cannot reach the Dask scheduler "
                                      f"{scheduler!r} within {connect_timeout_s:g} s "
                                      f"({type(exc).__name__}: {exc})") from None
            self.workers = max(1, len(self._client.scheduler_info().get("workers", {})))
        else:
            self.workers = check_positive("workers", workers if workers is not None
                                          else default_workers(), integer=True)
            self._cluster = LocalCluster(
                n_workers=self.workers, threads_per_worker=threads_per_worker,
                processes=processes, dashboard_address=None, silence_logs=logging.ERROR)
            self._client = Client(self._cluster)

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """See :meth:`Executor.map`."""
        from distributed import as_completed

        token = uuid.uuid4().hex[:8]
        keys = [f"{getattr(fn, '__name__', 'task')}-{token}-{i}" for i in range(len(items))]
        futures = self._client.map(fn, list(items), key=keys, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        for fut in as_completed(futures):
            try:
                yield index[fut.key], fut.result()
            except Exception as exc:  # a lost worker, a transport error
                yield index[fut.key], exc
            fut.release()

    def describe(self) -> str:
        """One line for reports."""
        where = self.scheduler or "LocalCluster"
        return f"dask ({where}, {self.workers} worker{'s' if self.workers != 1 else ''})"

    def close(self) -> None:
        """Close the client (and the local cluster, if this executor started it)."""
        self._client.close()
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None


def make_executor(name: str = "local", workers: int | None = None,
                  scheduler: str | None = None, **kwargs: Any) -> Executor:
    """An executor by name (:data:`EXECUTORS`).

    Args:
        name: ``local`` (in process), ``process`` or ``dask``.
        workers: Parallel workers (``process`` / local ``dask``).
        scheduler: Dask scheduler address (``dask`` only).
        **kwargs: Passed to the executor class.

    Raises:
        UnknownNameError: Unknown ``name``.
        ValidationError: ``scheduler`` without ``dask``.

    """
    if name not in EXECUTORS:
        raise unknown_name("executor", name, EXECUTORS)
    if scheduler and name != "dask":
        raise ValidationError("scheduler", f"a scheduler address needs executor 'dask', "
                                           f"not {name!r}")
    if name == "local":
        return InProcessExecutor()
    if name == "process":
        return ProcessExecutor(workers, **kwargs)
    return DaskExecutor(workers, scheduler, **kwargs)
