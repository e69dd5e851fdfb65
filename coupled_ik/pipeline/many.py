"""Many recordings at once: inputs as files, folders and globs, outputs mirrored into a folder,
each with a manifest so that a rerun skips what is done (:func:`solve_many`).

The inputs and their outputs are found by :mod:`coupled_ik.pipeline.inputs`. A task is one
recording, or a chunk of a long one (:mod:`coupled_ik.pipeline.parts`): read it, solve it,
write its output atomically, then its manifest (:mod:`coupled_ik.pipeline.manifest`). Tasks
run on a pool of long-lived forked local workers
(:func:`coupled_ik.pipeline.parallel.map_tasks`: a killed worker's task is run once more, then
reported) or on a Dask cluster
(:mod:`coupled_ik.pipeline.dask_backend`). A recording that fails is reported with its path
and reason and does not stop the others.
"""

from __future__ import annotations

import argparse
import ctypes
import functools
import math
import os
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from typing import Any

import pyarrow as pa
from tqdm import tqdm

from coupled_ik.errors import CoupledIKError
from coupled_ik.ik import batched_warm
from coupled_ik.ik.adaptive_use import used
from coupled_ik.io.recordings import read_table
from coupled_ik.pipeline import dask_backend, manifest, parallel, parts
from coupled_ik.pipeline import options as from_options
from coupled_ik.pipeline.batch import Pipeline, resolve_jobs
from coupled_ik.pipeline.blocks import solve_file_in_blocks
from coupled_ik.pipeline.inputs import OUTPUT_SUFFIX as OUTPUT_SUFFIX  # the API of a batch
from coupled_ik.pipeline.inputs import Task, plan
from coupled_ik.pipeline.inputs import estimate_frames as estimate_frames
from coupled_ik.pipeline.inputs import find_inputs as find_inputs

NOT_SETTINGS = frozenset(
    {"recordings", "output", "format", "no_progress", "jobs", "force", "scheduler"}
    | {"dask_local", "command", "_module"}
)
"""Options that do not change what an output holds (left out of the manifest's settings)."""

COLUMNS = ("input", "output", "status", "frames", "valid_fraction", "run_time_s", "reason")
"""The columns of the table :func:`solve_many` returns; ``status`` is solved, skipped or
failed."""


def settings_of(args: argparse.Namespace) -> dict[str, Any]:
    """The options that decide an output, with the SHA-256 of every file they name."""
    out: dict[str, Any] = {}
    for key, value in sorted(vars(args).items()):
        if key in NOT_SETTINGS:
            continue
        out[key] = str(value) if isinstance(value, Path) else value
        if isinstance(value, Path) and value.is_file():
            out[key + "_sha256"] = manifest.file_digest(value)
    return out


def solve_args(options: Sequence[str] = ()) -> argparse.Namespace:
    """The options of ``coupled-ik solve`` (``options`` as on its command line: "--solver",
    "dls", ...), for building the pipeline in :func:`solve_many`."""
    from coupled_ik.cli import solve  # lazy: coupled_ik.cli.solve imports this module

    parser = argparse.ArgumentParser(prog="solve_many")
    solve.add_arguments(parser)
    return parser.parse_args(["-", *options])


_LOCAL = threading.local()  # per thread: settings -> Pipeline (a solver is not thread-safe)


def pipeline_for(args: argparse.Namespace):
    """The :class:`~coupled_ik.pipeline.batch.Pipeline` of the solve options ``args``, built
    once per thread (a forked worker inherits the parent's)."""
    key = repr(sorted((k, repr(v)) for k, v in vars(args).items() if k not in NOT_SETTINGS))
    pipelines = _LOCAL.__dict__.setdefault("pipelines", {})
    if key not in pipelines:
        hand = from_options.load_hand(args)
        glove = from_options.load_glove(args, hand.side)
        solver = from_options.make_solver(args, hand)
        alignment = from_options.load_alignment(args, hand.side)
        sensors = from_options.load_sensors(args.sensors)
        backend = getattr(args, "backend", "auto")
        pipelines[key] = Pipeline(hand, glove, solver, alignment, sensors, backend=backend)
    return pipelines[key]


def run_task(
    task: Task,
    args: argparse.Namespace,
    settings: dict[str, Any],
    *,
    force: bool = False,
    jobs: int = 1,
    report: Callable[[int], object] = lambda k: None,
) -> dict[str, Any]:
    """Solve one recording of a batch (skipped if its manifest matches, unless ``force``).

    Returns:
        A row of the batch's table (:data:`COLUMNS`); a failure is a row with its reason.
    """
    row = _row(task)
    t0 = time.perf_counter()
    counted = [0]

    def count(k: int) -> None:
        counted[0] += k
        report(k)

    try:
        ident = manifest.identity(task.input, settings)
        done = None if force else manifest.is_done(task.output, ident)
        if done is not None:
            return _skipped_row(task, done)  # not counted as frames solved: the bar's drops
        frames, valid = _solve_to_file(task, args, jobs, count)
        row = _solved_row(task, ident, frames, valid, time.perf_counter() - t0)
    except Exception as exc:  # a failing recording is reported, the batch goes on
        row.update(status="failed", reason=_reason(exc), run_time_s=time.perf_counter() - t0)
    report(max(0, task.frames - counted[0]))
    return row


def _solve_to_file(task: Task, args: argparse.Namespace, jobs: int, report) -> tuple[int, int]:
    pipeline = pipeline_for(args)
    if args.track_alignment or args.track_rate is not None:
        rate = read_table(task.input).frame_rate  # tracking reads the file whole anyway
        pipeline.alignment_tracker = from_options.make_tracker(
            args, pipeline.T_palm_glove, rate or 100.0
        )
    task.output.parent.mkdir(parents=True, exist_ok=True)
    manifest.manifest_path(task.output).unlink(missing_ok=True)  # stale until rewritten
    return solve_file_in_blocks(
        pipeline, task.input, task.output, on_invalid=args.on_invalid, jobs=jobs, report=report
    )


def solve_many(
    paths: Iterable[str | os.PathLike[str]],
    out_dir: str | os.PathLike[str],
    *,
    jobs: int | None = None,
    scheduler: str | None = None,
    dask_local: int | None = None,
    format: str | None = None,
    force: bool = False,
    backend: str | None = None,
    options: Sequence[str] | argparse.Namespace = (),
    progress: bool | None = None,
) -> dict[str, list]:
    """Solve many recordings into ``out_dir``, skipping those whose manifest matches.

    Args:
        paths: recordings, folders (searched recursively) and globs.
        out_dir: the output folder; each output sits at its input's relative path.
        jobs: local worker processes (None: one per core).
        scheduler: a Dask scheduler's address (``tcp://host:port``) to send the tasks to.
        dask_local: start a Dask LocalCluster of this many workers on 127.0.0.1 instead.
        format: ``"csv"`` or ``"parquet"`` for every output (default: the input's).
        force: solve everything again, manifests or not.
        backend: ``"auto"``, ``"placo"`` or ``"batched"`` (``Pipeline``'s backend; None: the
            one in ``options``, default auto); the manifest records it and the one that ran
            (its ``estimator`` record's ``backend``).
        options: solver and model options as on ``coupled-ik solve``'s command line, or
            their parsed namespace.
        progress: one bar over all recordings (None: only on a terminal).

    A task is a recording, or a chunk of a long one (:mod:`coupled_ik.pipeline.parts`:
    ``parts.CHUNK_FRAMES`` frames each, fewer where a lone recording needs one chunk per
    worker; with one worker nothing is split), the same tasks on both backends. The local
    workers are forked once (the pipeline built here first) and take task after task.

    It calls :func:`limit_heap_growth`, which changes the process for good (pyarrow's memory
    pool, glibc's mmap threshold): a notebook that runs it keeps those settings.

    Returns:
        The table of what was done: :data:`COLUMNS` -> one value per recording, in input
        order.
    """
    limit_heap_growth()
    args = options if isinstance(options, argparse.Namespace) else solve_args(options)
    if backend is not None:
        args = argparse.Namespace(**{**vars(args), "backend": backend})
    tasks = plan(paths, out_dir, format)
    settings = settings_of(args)
    tracking = args.track_alignment or args.track_rate is not None
    pipeline = pipeline_for(args)  # built once here, inherited by forked workers
    settings["estimator"] = used(pipeline, tracking=tracking)  # what solves
    if scheduler is None and pipeline.backend_for(_sequential(args)) == "batched":
        # numba's kernel loaded once, before the fork: the local workers and those of a
        # --dask-local cluster (forked too) inherit it
        batched_warm.ensure_ready()
    bar = _Bar(tasks, progress)
    with bar:
        if scheduler is not None or dask_local:
            with dask_backend.client_for(scheduler, dask_local) as client:
                work = Work(tasks, args, settings, force, dask_backend.workers(client), bar)
                dask_backend.run(client, work)
        else:
            work = Work(tasks, args, settings, force, resolve_jobs(jobs), bar)
            _run_local(work)
    rows = [
        _died_row(t, r) if isinstance(r, BaseException) else r for t, r in zip(tasks, work.rows)
    ]
    return {c: [r[c] for r in rows] for c in COLUMNS}


def _run_local(work: Work) -> None:
    labels = [work.label(item) for item in work.items]
    parallel.map_tasks(
        work.call, work.items, work.workers, work.bar.frames, work.finished, labels=labels
    )


class Work:
    """The tasks of a batch: whole recordings, and chunks of the long ones, which are checked
    against their manifest here (the whole ones in their task), the longest first.

    Attributes:
        items: ``(recording index, chunk or None)``, to run (``call``) anywhere.
        rows: the table's row of each recording once it is done (or its exception).
    """

    def __init__(self, tasks, args, settings, force: bool, workers: int, bar: _Bar):
        self.tasks, self.args, self.settings, self.force = tasks, args, settings, force
        self.workers, self.bar = workers, bar
        self.rows: list[Any] = [None] * len(tasks)
        self.splits: dict[int, tuple[dict, list[parts.Chunk]]] = {}
        self.results: dict[int, dict[int, Any]] = {}
        items = []
        for i, task in enumerate(tasks):
            split = workers > 1 and not _sequential(args)  # one worker: the stream whole
            chunks = self._chunks(task, len(tasks)) if split else []
            if not chunks:
                items.append((i, None))
                continue
            ident = manifest.identity(task.input, settings)
            done = None if force else manifest.is_done(task.output, ident)
            if done is not None:
                self._done(i, _skipped_row(task, done))
                continue
            task.output.parent.mkdir(parents=True, exist_ok=True)
            manifest.manifest_path(task.output).unlink(missing_ok=True)  # stale until rewritten
            self.splits[i] = (ident, chunks)
            items.extend((i, k) for k in range(len(chunks)))
        self.items = sorted(items, key=lambda item: -self.frames_of(item))

    def _chunks(self, task: Task, n_tasks: int) -> list[parts.Chunk]:
        at_least = self.workers if n_tasks == 1 else 1
        return parts.chunks_of(task.input, task.output, task.frames, at_least)

    def frames_of(self, item) -> int:
        i, k = item
        return self.tasks[i].frames if k is None else self.splits[i][1][k].frames

    def label(self, item) -> str:
        """The recording (and the chunk's frames) of ``item``, for messages."""
        i, k = item
        return str(self.tasks[i] if k is None else self.splits[i][1][k])

    def job(self, item) -> functools.partial:
        """Item ``item`` as a picklable call ``job(report=...)`` (:func:`run_item`)."""
        i, k = item
        what = self.tasks[i] if k is None else self.splits[i][1][k]
        return functools.partial(run_item, what, self.args, self.settings, self.force)

    def call(self, item, report=lambda k: None):
        """Run one item here (:func:`run_item`)."""
        return self.job(item)(report=report)

    def finished(self, n: int, result) -> None:
        """Item ``items[n]`` gave ``result``: a recording whose items are all done is joined
        (its chunks into its output, then its manifest) and reported."""
        i, k = self.items[n]
        if k is None:
            self._done(i, result)
            return
        got = self.results.setdefault(i, {})
        got[k] = result
        ident, chunks = self.splits[i]
        if len(got) == len(chunks):
            self._done(i, join_chunks(self.tasks[i], ident, chunks, [got[j] for j in sorted(got)]))

    def _done(self, i: int, row) -> None:
        self.rows[i] = row
        self.bar.done(i, row)


def _sequential(args: argparse.Namespace) -> bool:
    """Whether the options solve frame by frame through the whole recording (tracking the
    alignment, a solver on glove readings): then it is never split."""
    tracking = args.track_alignment or args.track_rate is not None
    return bool(tracking or args.solver == "regression")


def run_item(
    what: Task | parts.Chunk,
    args: argparse.Namespace,
    settings: dict[str, Any],
    force: bool,
    report: Callable[[int], object] = lambda k: None,
):
    """One task of a batch, where it runs (a forked worker, a Dask worker): a whole
    recording's row (:func:`run_task`), or a chunk's (frames, valid, run time) or its
    failure's reason (:func:`run_chunk`)."""
    limit_heap_growth()
    if isinstance(what, Task):
        return run_task(what, args, settings, force=force, report=report)
    return run_chunk(what, args, report)


def limit_heap_growth() -> None:
    """Make freed memory go back to the system, so that a long batch's peak RSS does not
    grow with its length: pyarrow's system allocator (its default mimalloc pool keeps what it
    freed) and, on glibc, a fixed mmap threshold of 256 KiB (arrays above it are mapped and
    unmapped instead of leaving holes in the heap). See benchmarks/results/batch_memory.md."""
    global _HEAP_LIMITED
    if _HEAP_LIMITED:
        return
    _HEAP_LIMITED = True
    pa.set_memory_pool(pa.system_memory_pool())
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL("libc.so.6")
            libc.mallopt(_M_MMAP_THRESHOLD, 256 << 10)
            libc.mallopt(_M_TRIM_THRESHOLD, 1 << 20)
        except (OSError, AttributeError):  # not glibc: its own behaviour
            pass


_HEAP_LIMITED = False
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's mallopt parameters


def run_chunk(chunk: parts.Chunk, args: argparse.Namespace, report=lambda k: None):
    """Solve one chunk of a recording: (frames, valid, run time) or the failure's reason."""
    counted = [0]

    def count(k: int) -> None:
        counted[0] += k
        report(k)

    try:
        out = parts.solve_chunk(pipeline_for(args), chunk, args.on_invalid, count)
    except Exception as exc:  # the recording fails, the batch goes on
        out = _reason(exc)
    report(max(0, chunk.frames - counted[0]))
    return out


def join_chunks(task: Task, ident, chunks: Sequence[parts.Chunk], results) -> dict[str, Any]:
    """The row of a recording solved in chunks: the parts joined into its output and its
    manifest written, or failed (the first chunk's reason) with the parts removed."""
    row = _row(task)
    bad = [r for r in results if not isinstance(r, tuple)]
    try:
        if bad:
            raise CoupledIKError(str(bad[0]))
        parts.join(task.output, [c.part for c in chunks])
        frames, valid, run_time = (sum(r[j] for r in results) for j in range(3))
        return _solved_row(task, ident, frames, valid, run_time)
    except Exception as exc:
        parts.remove([c.part for c in chunks])
        row.update(status="failed", reason=_reason(exc))
        return row


def _solved_row(task: Task, ident, frames: int, valid: int, run_time: float) -> dict[str, Any]:
    """Write the manifest of a solved output; its row."""
    fraction = valid / frames if frames else math.nan
    manifest.write_manifest(
        task.output,
        ident,
        input_path=task.input,
        frames=frames,
        valid_fraction=fraction,
        run_time=run_time,
    )
    row = _row(task)
    row.update(status="solved", frames=frames, valid_fraction=fraction, run_time_s=run_time)
    return row


def _reason(exc: BaseException) -> str:
    return str(exc) if isinstance(exc, CoupledIKError) else f"{type(exc).__name__}: {exc}"


def _row(task: Task) -> dict[str, Any]:
    row = dict.fromkeys(COLUMNS)
    row.update(input=str(task.input), output=str(task.output), frames=0)
    return row


def _skipped_row(task: Task, done: dict[str, Any]) -> dict[str, Any]:
    row = _row(task)
    row.update(status="skipped", frames=done["frames"], reason="manifest matches")
    row.update(valid_fraction=done["valid_fraction"], run_time_s=done["run_time_s"])
    return row


def _died_row(task: Task, exc: BaseException) -> dict[str, Any]:
    row = _row(task)
    row.update(status="failed", reason=str(exc))
    return row


class _Bar:
    """One progress bar over a batch's frames, with recordings done; failures as lines."""

    def __init__(self, tasks: Sequence[Task], progress: bool | None):
        self.tasks, self.n_done, self.failed = tasks, 0, 0
        self.bar = tqdm(
            total=sum(t.frames for t in tasks),
            unit="frame",
            unit_scale=True,
            desc=f"recordings 0/{len(tasks)}",
            disable=None if progress is None else not progress,
            mininterval=0.5,
            file=sys.stderr,
        )

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.bar.close()

    def frames(self, k: int) -> None:
        self.bar.update(k)

    def done(self, i: int, row) -> None:
        self.n_done += 1
        if isinstance(row, BaseException):
            row = _died_row(self.tasks[i], row)
        if row["status"] == "skipped":
            self.bar.total -= self.tasks[i].frames
        if row["status"] == "failed":
            self.failed += 1
            tqdm.write(f"FAILED {row['input']}: {row['reason']} (skipped)", file=sys.stderr)
        failed = f", {self.failed} failed" if self.failed else ""
        self.bar.set_description(f"recordings {self.n_done}/{len(self.tasks)}{failed}")
