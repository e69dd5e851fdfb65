"""The batched backend's compiled kernel made ready: compiled or loaded from numba's cache once
per process, under a file lock, and in a background thread while a recording is read.

numba compiles :mod:`~coupled_ik.ik.batched_kernel` on its first call and caches the machine
code in the package's ``__pycache__`` (``cache=True``): the first run of a fresh install
compiles it (seconds), every later process loads it (a fraction of a second, most of it numba's
own imports). :func:`ensure_ready` makes that first call with empty arrays of the types the
solver passes, so the solve itself finds the kernel ready; it holds an exclusive lock on a file
beside the cache while it does, so that processes started together (pytest-xdist workers, a
batch's workers) compile it once, one after the other loading it. :func:`start` runs it in a
daemon thread: numba's imports and the cache's load overlap the reading of the recording
(pyarrow's reader releases the GIL).
"""

from __future__ import annotations

import contextlib
import threading
import warnings
from pathlib import Path

import numpy as np

_LOCK = threading.Lock()
_READY = False


def ensure_ready() -> bool:
    """Compile or load the kernel now (once per process; other threads wait for it).

    Returns:
        False where numba is not installed (the numpy path solves), else True.
    """
    global _READY
    with _LOCK:
        if not _READY:
            # lazy: numba, loaded where the batched backend runs (not on coupled-ik's start-up)
            from coupled_ik.ik import batched_kernel

            if batched_kernel.AVAILABLE:
                with _cache_lock(Path(batched_kernel.__file__)), warnings.catch_warnings():
                    # a compile's note that the targets' slices are strided (they are views)
                    warnings.simplefilter("ignore", batched_kernel.numba.NumbaPerformanceWarning)
                    _first_calls(batched_kernel)
            _READY = True
    from coupled_ik.ik.batched_kernel import AVAILABLE  # lazy: as above (loaded by now)

    return AVAILABLE


def start() -> threading.Thread:
    """:func:`ensure_ready` in a daemon thread (an error there is raised again by the solve's
    own call, which then compiles in the foreground)."""
    thread = threading.Thread(target=_quiet_ready, name="batched-kernel", daemon=True)
    thread.start()
    return thread


def _quiet_ready() -> None:
    with contextlib.suppress(Exception):
        ensure_ready()


@contextlib.contextmanager
def _cache_lock(module: Path):
    """An exclusive lock on ``__pycache__/<module>.lock`` beside numba's cache (none where the
    folder cannot be written or the platform has no ``fcntl``: numba then caches elsewhere)."""
    try:
        import fcntl  # lazy: POSIX only

        folder = module.parent / "__pycache__"
        folder.mkdir(exist_ok=True)
        f = open(folder / f"{module.stem}.lock", "a")  # noqa: SIM115  (held across the yield)
    except (ImportError, OSError):
        yield
        return
    with f:
        fcntl.flock(f, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(f, fcntl.LOCK_UN)


def _first_calls(kernel) -> None:
    """Each entry point of the kernel called once on empty problems, with the dtypes, ranks
    and layouts (C-contiguous but for the targets' views) that
    :class:`~coupled_ik.ik.batched.BatchedSolver` and the glove chain pass
    (``tests/test_batched.py`` checks a solve adds no signature)."""
    f = np.zeros
    i = np.zeros(0, dtype=np.int64)
    index = f((5, 4), dtype=np.int64)
    wanted = f((1, 5, 4, 4))  # the targets are views of it (strided: numba's layout "A")
    kernel.run_chunks(
        f((5, 5, 4, 4)), f((5, 4, 3)), f((5, 4)), f((5, 4)), f((5, 3)), f((5, 4)), f(5), f(5),
        index, 0, 1.0, -1.0, 1.0, 1e-6, 1, -1, 0, 0.0,
        wanted[..., :3, 3], wanted[..., :3, :3], f(5, dtype=bool), f(1, dtype=bool), i, i, i,
        f(20), f(0, dtype=bool), f((0, 5, 4)), f((0, 4)), f(3), f((0, 20)),
        f(0, dtype=np.int32), f(0, dtype=bool),
    )  # fmt: skip
    kernel.tip_errors(
        f((5, 5, 4, 4)), f((5, 4, 3)), index, f((0, 20)), f((0, 5, 4, 4)), i, i, f((0, 0)),
        f((0, 0)),
    )  # fmt: skip
    kernel.chain_poses(f((1, 3, 3)), f((1, 3, 3)), f((1, 3)), f((4, 4)), f((0, 1)), f((0, 4, 4)))
