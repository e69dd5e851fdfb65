"""Solve contiguous chunks of a batch in worker processes, with one shared progress count.

The workers are forked: they inherit the models and solvers (PlaCo and Pinocchio objects are
not picklable) and the data, so nothing but the results crosses a process boundary. Where
fork is not available (or inside a daemonic worker, which may not have children) the chunks
run one after the other in this process.

The workers are long-lived (:class:`_Pool`): each takes call after call by index over its pipe
and sends the results back, so a batch of many short recordings forks a process per worker,
not per recording. Each is watched through its sentinel: a worker that dies without a result
(``kill -9``, the OOM killer) has its call run once more in a new worker, and a second death
raises :class:`WorkerDied` naming the call and the signal (for :func:`map_tasks` it is that
call's result). On Linux every worker asks the kernel for SIGKILL when its parent dies
(``PR_SET_PDEATHSIG``), so a killed parent leaves no orphans behind; a worker whose parent is
gone exits quietly instead of printing a BrokenPipeError. Ctrl-C is the parent's: it stops
its workers with SIGTERM, which a worker turns into an interrupt, so that its atomic write in
progress removes its temporary file.
"""

from __future__ import annotations

import collections
import ctypes
import functools
import gc
import multiprocessing as mp
import os
import signal
import sys
from collections.abc import Callable, Sequence
from multiprocessing.connection import wait
from typing import Any

from coupled_ik.errors import CoupledIKError

RETRIES = 1
"""Times a chunk whose worker died is run again before :class:`WorkerDied` is raised."""

STOP_TIMEOUT_S = 5.0
"""Seconds a busy worker has to end after SIGTERM (Ctrl-C, an error) before SIGKILL."""

_PR_SET_PDEATHSIG = 1


class WorkerDied(CoupledIKError):
    """A worker process died (a signal, ``os._exit``) before returning its chunk's result."""


def can_fork() -> bool:
    """Whether :func:`map_chunks` can use worker processes here."""
    return "fork" in mp.get_all_start_methods() and not mp.current_process().daemon


def die_with_parent(parent_pid: int) -> None:
    """Make this process receive SIGKILL when ``parent_pid`` (its parent) dies (Linux only;
    elsewhere a no-op), and exit at once if the parent is already gone."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: orphans possible, results unaffected
            pass
    if os.getppid() != parent_pid:
        os._exit(1)


def describe_exit(code: int | None) -> str:
    """``"killed by SIGKILL"`` for a negative exit code, else ``"exit code N"``."""
    if code is not None and code < 0:
        try:
            return f"killed by {signal.Signals(-code).name}"
        except ValueError:
            return f"killed by signal {-code}"
    return f"exit code {code}"


def map_chunks(
    fn: Callable[[int, int, Callable[[int], object]], Any],
    chunks: Sequence[tuple[int, int]],
    progress: Callable[[int], object] | None = None,
    poll_s: float = 0.2,
    retries: int = RETRIES,
) -> list:
    """``[fn(start, stop, report) for start, stop in chunks]``, one worker process per chunk.

    Args:
        fn: solves one chunk; ``report(k)`` says that k more frames are done.
        chunks: ``(start, stop)`` pairs.
        progress: called in this process with the frames done since the last call (frames
            of a chunk that is rerun are not counted twice).
        poll_s: how often the progress is read (seconds).
        retries: runs of a chunk after its worker died, before giving up.

    Returns:
        The results of ``fn``, in the order of ``chunks``. An exception in a worker is raised
        here; a worker that died more than ``retries`` times raises :class:`WorkerDied`.
    """
    if len(chunks) <= 1 or not can_fork():
        return [fn(a, b, progress or _ignore) for a, b in chunks]
    calls = [functools.partial(fn, a, b) for a, b in chunks]
    labels = [f"frames {a}:{b}" for a, b in chunks]
    return _Pool(calls, labels, len(calls)).run(progress, poll_s, retries)


def map_tasks(
    fn: Callable[[Any, Callable[[int], object]], Any],
    items: Sequence[Any],
    jobs: int,
    progress: Callable[[int], object] | None = None,
    done: Callable[[int, Any], object] | None = None,
    poll_s: float = 0.2,
    retries: int = RETRIES,
    labels: Sequence[str] | None = None,
) -> list:
    """``[fn(item, report) for item in items]`` on a pool of at most ``jobs`` forked workers.

    The workers live for the whole map and take the items one after the other (each is sent
    its index; the items and ``fn`` are inherited by the fork, never pickled). Unlike
    :func:`map_chunks`, a task whose worker died more than ``retries`` times does not stop
    the others: its result is the :class:`WorkerDied` exception (the caller reports it).

    Args:
        fn: one task; ``report(k)`` says that k more frames are done.
        items: the tasks' arguments.
        jobs: worker processes (1, or no fork here: all in this process).
        progress: called in this process with the frames done since the last call.
        done: called in this process as ``done(index, result)`` when a task ends.
        poll_s: how often the progress is read (seconds).
        retries: runs of a task after its worker died.
        labels: what a worker-death message calls each item (default: ``str(item)``).

    Returns:
        The results, in the order of ``items``.
    """
    if jobs <= 1 or len(items) <= 1 or not can_fork():
        out = []
        for i, item in enumerate(items):
            out.append(fn(item, progress or _ignore))
            if done is not None:
                done(i, out[-1])
        return out
    calls = [functools.partial(fn, item) for item in items]
    labels = [str(item) for item in items] if labels is None else list(labels)
    pool = _Pool(calls, labels, jobs, done, dead_is_result=True)
    return pool.run(progress, poll_s, retries)


class _Worker:
    """One long-lived worker process: its pipe and the call it runs (None: idle)."""

    def __init__(self, ctx, calls, counts):
        self.conn, child = ctx.Pipe(duplex=True)
        args = (calls, counts, child, self.conn, os.getpid())
        self.proc = ctx.Process(target=_serve, args=args, daemon=True)
        self.proc.start()
        child.close()
        self.task: int | None = None

    def send(self, i: int | None) -> None:
        self.task = i
        self.conn.send(i)

    def result(self):
        """The worker's message (``(kind, index, value)``), or None: none complete yet, or
        the worker is gone."""
        if not self.conn.poll():
            return None
        try:
            return self.conn.recv()
        except (EOFError, OSError):
            return None

    def end(self, timeout: float) -> None:
        """Stop the worker: SIGTERM (its write in progress removes its temporary file), then
        SIGKILL after ``timeout`` seconds."""
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(timeout)
            if self.proc.is_alive():
                self.proc.kill()
        self.proc.join(5)
        self.conn.close()


class _Pool:
    """At most ``limit`` long-lived workers running calls ``call(report)`` by index; a call
    whose worker died is queued again (first) for a new worker."""

    def __init__(self, calls, labels, limit: int, done=None, dead_is_result: bool = False):
        self.ctx = mp.get_context("fork")
        self.calls, self.labels = calls, labels
        self.limit = max(1, min(limit, len(calls)))
        self.done, self.dead_is_result = done, dead_is_result
        # frames done per call (reset on a rerun); one writer at a time, so no lock (a worker
        # killed while holding one would stop the others)
        self.counts = self.ctx.Array("q", len(calls), lock=False)
        self.workers: list[_Worker] = []
        self.queue = collections.deque(range(len(calls)))
        self.results: dict[int, Any] = {}
        self.deaths = [0] * len(calls)
        self.best = [0] * len(calls)  # most frames seen done per call

    def _fill(self) -> None:
        for worker in self.workers:
            if worker.task is None and self.queue:
                self._send(worker, self.queue.popleft())
        while self.queue and len(self.workers) < self.limit:
            self.workers.append(_Worker(self.ctx, self.calls, self.counts))
            self._send(self.workers[-1], self.queue.popleft())

    def _send(self, worker: _Worker, i: int) -> None:
        self.counts[i] = 0
        worker.send(i)

    def run(self, progress, poll_s: float, retries: int) -> list:
        # Frozen, the parent's objects are left alone by the children's garbage collector,
        # which would otherwise touch (and so copy) every page of the inherited heap.
        gc.freeze()
        try:
            self._fill()
            while len(self.results) < len(self.calls):
                by_handle = {}
                for w in self.workers:
                    by_handle[w.conn] = by_handle[w.proc.sentinel] = w
                ready = wait(list(by_handle), timeout=poll_s)
                for worker in {id(by_handle[r]): by_handle[r] for r in ready}.values():
                    self._collect(worker, retries)
                self._report(progress)
                self._fill()
            self._report(progress)
            return [self.results[i] for i in range(len(self.calls))]
        finally:
            self.stop()
            gc.unfreeze()

    def _collect(self, worker: _Worker, retries: int) -> None:
        message = worker.result()
        if message is not None:
            kind, i, value = message
            worker.task = None
            if kind == "error":
                raise value
            self._finish(i, value)
            return
        if worker.proc.is_alive():
            return  # the result is not complete yet
        worker.end(0)
        self.workers.remove(worker)
        if worker.task is not None:
            self._died(worker.task, describe_exit(worker.proc.exitcode), retries)

    def _died(self, i: int, how: str, retries: int) -> None:
        self.deaths[i] += 1
        if self.deaths[i] > retries:
            exc = WorkerDied(
                f"the worker of {self.labels[i]} died ({how}) {self.deaths[i]} times; not "
                "retried again (out of memory? see dmesg)"
            )
            if not self.dead_is_result:
                raise exc
            self._finish(i, exc)
            return
        print(
            f"coupled-ik: the worker of {self.labels[i]} died ({how}); running it again",
            file=sys.stderr,
        )
        self.queue.appendleft(i)

    def _finish(self, i: int, value) -> None:
        self.results[i] = value
        if self.done is not None:
            self.done(i, value)

    def _report(self, progress) -> None:
        if progress is None:
            return
        gained = 0
        for i in range(len(self.calls)):
            now = self.counts[i]
            if now > self.best[i]:
                gained += now - self.best[i]
                self.best[i] = now
        if gained:
            progress(gained)

    def stop(self) -> None:
        """End every worker (idle ones at once; after an error, or Ctrl-C in this process,
        busy ones too)."""
        for worker in self.workers:
            worker.end(STOP_TIMEOUT_S)
        self.workers.clear()


def _ignore(_: int) -> None:
    pass


def _serve(calls, counts, conn, parent_end, parent_pid) -> None:
    """A worker: run the calls whose index it is sent, sending back ``("ok", i, result)`` or
    ``("error", i, exception)``, until it is sent None or its parent is gone."""
    parent_end.close()
    die_with_parent(parent_pid)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle
    signal.signal(signal.SIGTERM, _interrupt)  # the parent's stop: writes clean up
    current = [0]

    def report(k: int) -> None:
        counts[current[0]] += k

    try:
        while (i := conn.recv()) is not None:
            current[0] = i
            try:
                message = ("ok", i, calls[i](report))
            except Exception as exc:  # sent to the parent, raised there
                message = ("error", i, exc)
            _send(conn, message)
    except (KeyboardInterrupt, EOFError, OSError):  # stopped, or the parent is gone
        os._exit(1)
    conn.close()


def _interrupt(signum, frame):
    raise KeyboardInterrupt


def _send(conn, message) -> None:
    try:
        conn.send(message)
    except OSError:  # BrokenPipeError: the parent is gone, nobody to tell
        os._exit(1)
    except Exception as exc:  # an unpicklable result or exception
        kind, i, value = message
        conn.send(("error", i, CoupledIKError(f"worker of call {i}: {value!r} ({exc})")))
