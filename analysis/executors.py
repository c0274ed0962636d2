"""Where runs execute: in this process, a local process pool, or a Dask cluster.

An :class:`Executor` maps a picklable function over picklable items and yields
``(index, result)`` pairs as they complete (any order). A task that could not be executed
(a crashed worker, an unpicklable result) yields its exception as the result instead of
raising, so that one bad run never stops a long experiment.

* :class:`InProcessExecutor` (``local``) — a plain loop, for debugging and small runs;
* :class:`ProcessExecutor` (``process``) — ``workers`` processes (``spawn`` start method:
  safe with threads and CasADi), each fed one task at a time over its own pipe. An
  interrupt terminates the workers (:meth:`Executor.terminate`); a worker that crashes
  fails its own task only; a worker whose parent was killed (``kill -9``) exits within
  0.5 s, so no worker is left;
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
from multiprocessing.connection import Connection
from typing import Any

from gmpc.errors import ValidationError, check_positive, require_extra, unknown_name

__all__ = ["Executor", "InProcessExecutor", "ProcessExecutor", "DaskExecutor", "EXECUTORS",
           "make_executor", "default_workers", "WorkerDiedError"]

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
    """In a worker: exit when the parent process is gone (killed with -9).

    A worker busy with a long task would otherwise outlive a killed parent; this daemon
    thread checks every ``period_s``.
    """
    import threading
    import time

    def watch() -> None:
        while True:
            if os.getppid() != parent:
                os._exit(1)
            time.sleep(period_s)

    threading.Thread(target=watch, name="gmpc-parent-watch", daemon=True).start()


class WorkerDiedError(RuntimeError):
    """A pool worker process ended (a crash, a signal, ``os._exit``) during a task."""


def _worker_main(conn: Connection, parent: int) -> None:
    """A pool worker: run ``(i, fn, item)`` messages until ``None`` or the parent is gone.

    Each reply is ``(i, True, result)`` or ``(i, False, exception)``; a result or exception
    that does not pickle is replaced by a :class:`RuntimeError` that says so.
    """
    import pickle
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    _watch_parent(parent)
    while True:
        try:
            msg = conn.recv()
        except (EOFError, OSError):  # the parent closed the pipe or is gone
            return
        if msg is None:
            return
        i, fn, item = msg
        try:
            reply = (i, True, fn(item))
        except Exception as exc:  # reported as the task's result
            reply = (i, False, exc)
        try:
            payload = pickle.dumps(reply, protocol=pickle.HIGHEST_PROTOCOL)
        except Exception as exc:  # an unpicklable result or exception
            payload = pickle.dumps((i, False, RuntimeError(
                f"the task's {'result' if reply[1] else 'exception'} could not be sent "
                f"back from the worker: {type(exc).__name__}: {exc}")))
        try:
            conn.send_bytes(payload)
        except (EOFError, OSError):
            return


class _Worker:
    """One worker process and the parent's end of its pipe."""

    def __init__(self, ctx: Any) -> None:
        self.conn, child = ctx.Pipe(duplex=True)
        self.proc = ctx.Process(target=_worker_main, args=(child, os.getpid()),
                                name="gmpc-worker", daemon=True)
        self.proc.start()
        child.close()  # the worker's end lives in the worker only: its death gives EOF here
        self.task: int | None = None

    def stop(self, *, now: bool) -> None:
        """End the worker: ask it to (``now=False``) or terminate it; always reap it."""
        if self.proc.is_alive() and not now:
            try:
                self.conn.send(None)
            except (OSError, ValueError):
                pass
            self.proc.join(timeout=10)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(timeout=5)
        if self.proc.is_alive():  # pragma: no cover - a worker that ignores SIGTERM
            self.proc.kill()
            self.proc.join(timeout=5)
        self.conn.close()


class ProcessExecutor(Executor):
    """A local pool of ``workers`` processes, each fed one task at a time over its own pipe.

    The pool has no background threads or shared queues, so nothing in the parent can
    block on a worker that died mid-message: an interrupt (Ctrl-C, SIGTERM handled as
    an exception) terminates and reaps the workers at once (:meth:`terminate`); a worker
    that dies during a task (a segfault in a solver, a signal) yields
    :class:`WorkerDiedError` for that task only and is replaced; a worker whose parent was
    killed (``kill -9``) exits within 0.5 s. Workers ignore SIGINT: a Ctrl-C in a terminal
    reaches the whole process group, and it is the parent that decides to stop.

    Args:
        workers: Processes (default: the usable cores).
        start_method: ``spawn`` (default: safe with threads and CasADi), ``forkserver``
            or ``fork``.

    """

    name = "process"

    def __init__(self, workers: int | None = None, start_method: str = "spawn") -> None:
        self.workers = check_positive("workers", workers if workers is not None
                                      else default_workers(), integer=True)
        if start_method not in multiprocessing.get_all_start_methods():
            raise unknown_name("start_method", start_method,
                               multiprocessing.get_all_start_methods())
        self._ctx = multiprocessing.get_context(start_method)
        self._pool: list[_Worker] = []

    def _assign(self, w: _Worker, fn: Callable[[Any], Any], items: Sequence[Any],
                todo: list[int]) -> tuple[int, BaseException] | None:
        """Send the next task to ``w``; a task that cannot be sent is returned as failed."""
        i = todo.pop()
        try:
            w.conn.send((i, fn, items[i]))
        except (OSError, EOFError) as exc:  # the worker is gone: replaced, the task failed
            self._replace(w)
            return i, WorkerDiedError(f"the worker for task {i} had exited: {exc}")
        except Exception as exc:  # pickling the task
            return i, exc
        w.task = i
        return None

    def map(self, fn: Callable[[Any], Any], items: Sequence[Any]) -> Iterator[tuple[int, Any]]:
        """See :meth:`Executor.map`."""
        from multiprocessing.connection import wait as wait_ready

        todo = list(range(len(items)))[::-1]  # pop() takes them in order
        while len(self._pool) < min(self.workers, len(items)):
            self._pool.append(_Worker(self._ctx))
        running = 0
        while todo or running:
            for w in self._pool:
                if w.task is None and todo:
                    failed = self._assign(w, fn, items, todo)
                    if failed is not None:
                        yield failed
                    else:
                        running += 1
            if not running:
                continue
            busy = {w.conn: w for w in self._pool if w.task is not None}
            sentinels = {w.proc.sentinel: w for w in busy.values()}
            for ready in wait_ready([*busy, *sentinels]):
                w = busy[ready] if ready in busy else sentinels[ready]  # type: ignore[index]
                if w.task is None:  # already handled through its other handle
                    continue
                i, w.task = w.task, None
                running -= 1
                try:
                    j, _ok, value = w.conn.recv()
                except (EOFError, OSError):  # died during the task
                    w.proc.join(timeout=5)
                    code = w.proc.exitcode
                    self._replace(w)
                    yield i, WorkerDiedError(
                        f"the worker running task {i} exited (exit code {code}) before "
                        "sending its result")
                    continue
                except Exception as exc:  # the reply does not unpickle here
                    yield i, exc
                    continue
                yield j, value

    def _replace(self, w: _Worker) -> None:
        """Reap a dead worker and start a fresh one in its place."""
        w.stop(now=True)
        self._pool[self._pool.index(w)] = _Worker(self._ctx)

    def close(self) -> None:
        """Ask the workers to exit and reap them (idempotent)."""
        for w in self._pool:
            w.stop(now=False)
        self._pool = []

    def terminate(self) -> None:
        """Stop now: terminate the workers and reap them (idempotent)."""
        for w in self._pool:
            w.stop(now=True)
        self._pool = []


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
