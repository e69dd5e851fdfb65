"""Writing tables of columns as CSV or Parquet, atomically (:func:`write_table`)."""

from __future__ import annotations

import os
from collections import deque
from collections.abc import Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import IO, Any

import numpy as np

from coupled_ik.errors import RecordingError
from coupled_ik.io.atomic import atomic_open, check_target
from coupled_ik.io.table_read import _format_of

_CSV_CHUNK_ROWS = 32768
"""Rows per block of a CSV output (the memory of the blocks in flight: two at a time)."""

_CSV_THREADS = 2
"""Blocks of a CSV output formatted at once, in threads."""


def _same_file(a: Path, b: Path) -> bool:
    try:
        return os.path.samefile(a, b)
    except OSError:
        return a.resolve() == b.resolve()


def _prepare_columns(path: Path, columns: Mapping[str, Any]) -> dict[str, np.ndarray]:
    if not columns:
        raise RecordingError("nothing to write: no columns", path)
    out: dict[str, np.ndarray] = {}
    n: int | None = None
    first = ""
    for name, values in columns.items():
        if not isinstance(name, str) or not name or name != name.strip():
            raise RecordingError(
                f"bad column name {name!r}: expected a non-empty string without surrounding spaces",
                path,
            )
        if any(c in name for c in ',"\r\n'):
            raise RecordingError(
                "column name contains a comma, quote or newline", path, column=name
            )
        try:
            arr = np.asarray(values)
            if arr.dtype == bool:
                arr = arr.astype(np.int64)
            elif arr.dtype.kind not in "iu":
                arr = arr.astype(float)
        except (TypeError, ValueError) as exc:
            raise RecordingError(f"cannot convert to numbers: {exc}", path, column=name) from None
        if arr.ndim != 1:
            raise RecordingError(f"expected a 1-D column, got shape {arr.shape}", path, column=name)
        if n is None:
            n, first = len(arr), name
        elif len(arr) != n:
            raise RecordingError(
                f"{len(arr)} values, but column {first!r} has {n}", path, column=name
            )
        out[name] = arr
    return out


def check_output(
    path: str | os.PathLike[str],
    *,
    inputs: Iterable[str | os.PathLike[str]] = (),
    format: str | None = None,
) -> Path:
    """Check, before any work is done, that :func:`write_table` can write ``path``.

    The checks are the ones a long solve must not discover at its end: a known format, an
    output that is not one of ``inputs`` nor a device, FIFO or folder, and an existing,
    writable folder.

    Returns:
        The path, as a Path.

    Raises:
        RecordingError: naming the output and what is wrong with it.
    """
    path = Path(path)
    _format_of(path, format)
    for source in inputs:
        if _same_file(path, Path(source)):
            raise RecordingError(
                f"refusing to overwrite the input recording {str(source)!r}; choose another "
                "output file",
                path,
            )
    folder = path.parent if str(path.parent) else Path(".")
    if not folder.is_dir():
        raise RecordingError(f"output directory {str(folder)!r} does not exist", path)
    if not os.access(folder, os.W_OK | os.X_OK):
        raise RecordingError(f"output directory {str(folder)!r} is not writable", path)
    try:
        check_target(path)
    except OSError as exc:
        raise RecordingError(f"cannot write: {exc.strerror}", path) from None
    return path


def write_table(
    path: str | os.PathLike[str],
    columns: Mapping[str, Any],
    *,
    precision: int | None = None,
    inputs: Iterable[str | os.PathLike[str]] = (),
    format: str | None = None,
    metadata: Mapping[str, str] | None = None,
) -> Path:
    """Write columns as a CSV or Parquet table, atomically.

    Integer and boolean columns are written as integers, everything else as float64. CSV
    floats are written by default in the shortest form that reads back to the identical
    double (so a round trip is exact); NaN is written as ``nan``.

    Args:
        path: the output file; the extension (``.csv``, ``.parquet``) selects the format.
        columns: name -> 1-D array, all of the same length, written in this order.
        precision: CSV only: significant digits of floats (``%.{precision}g``) instead of
            the exact shortest form; 17 is always exact.
        inputs: files that must not be overwritten (the recordings read to produce this).
        format: ``"csv"`` or ``"parquet"`` to override the extension.
        metadata: Parquet only: key-value metadata of the file (text keys and values; e.g.
            ``coupled_ik.estimator``, what solved it, ``docs/formats.md``). A CSV has no place
            for it: given with one, a RecordingError.

    Returns:
        The path written.

    Raises:
        RecordingError: an empty mapping, a bad column name, columns that cannot be
            converted to numbers or have different lengths, an output that is one of
            ``inputs``, or a failed write (the message says why). Nothing is left behind.
    """
    path = Path(path)
    fmt = _format_of(path, format)
    check_output(path, inputs=inputs, format=format)
    if precision is not None and not (isinstance(precision, int) and 1 <= precision <= 17):
        raise RecordingError(f"precision must be an integer in 1..17, got {precision!r}", path)
    if metadata and fmt == "csv":
        raise RecordingError("a CSV output has no place for key-value metadata", path)
    arrays = _prepare_columns(path, columns)
    try:
        if fmt == "csv":
            with atomic_open(path, "wb") as f:
                _write_csv(f, arrays, precision)
        else:
            with atomic_open(path, "wb") as f:
                _write_parquet(f, arrays, metadata)
    except OSError as exc:
        raise RecordingError(f"cannot write: {exc.strerror or exc}", path) from None
    return path


def _arrow_table(arrays: Mapping[str, np.ndarray]):
    import pyarrow as pa  # pyarrow (~30 ms) only when a table is read or written

    return pa.table({name: _arrow_array(pa, arr) for name, arr in arrays.items()})


def _arrow_array(pa, arr: np.ndarray):
    """A numeric numpy column as a pyarrow array on its buffer, NaN kept as a float (what
    ``pa.array(arr)`` gives, without the pandas import, 0.6-0.9 s, that it does first)."""
    arr = np.ascontiguousarray(arr)
    return pa.Array.from_buffers(
        pa.from_numpy_dtype(arr.dtype), len(arr), [None, pa.py_buffer(arr)]
    )


def _csv_rows(arrays: Mapping[str, np.ndarray]):
    """CSV rows (no header) of equal-length column slices, in the shortest form that reads
    back to the same doubles (pyarrow's writer), as a pyarrow buffer."""
    import pyarrow as pa  # pyarrow (~30 ms) only when a table is read or written
    import pyarrow.csv as pacsv  # pyarrow: only when a table is written

    out = pa.BufferOutputStream()
    options = pacsv.WriteOptions(include_header=False, quoting_style="none")
    pacsv.write_csv(_arrow_table(arrays), out, write_options=options)
    return out.getvalue()


def _write_csv_chunk(
    f: IO[bytes], arrays: Mapping[str, np.ndarray], precision: int | None, rows=None
) -> None:
    """Write rows (no header) of equal-length column slices to a binary file: ``rows`` if
    given (:func:`_csv_rows` of them, formatted beforehand), else formatted here."""
    if precision is None:
        f.write(_csv_rows(arrays) if rows is None else rows)
        return
    # integers go through float64 (exact below 2**53) so that one numeric matrix suffices
    fmts = ["%.0f" if arr.dtype.kind in "iu" else f"%.{precision}g" for arr in arrays.values()]
    matrix = np.column_stack([arr.astype(float, copy=False) for arr in arrays.values()])
    np.savetxt(f, matrix, fmt=fmts, delimiter=",")


def _write_csv(f: IO[bytes], arrays: Mapping[str, np.ndarray], precision: int | None) -> None:
    """The header, then the rows in blocks of :data:`_CSV_CHUNK_ROWS`; in the exact form two
    blocks are formatted at a time in threads (pyarrow's writer runs without the GIL), and
    written in order."""
    f.write((",".join(arrays) + "\n").encode("utf-8"))
    n = len(next(iter(arrays.values())))
    chunks = (
        {name: arr[start : start + _CSV_CHUNK_ROWS] for name, arr in arrays.items()}
        for start in range(0, n, _CSV_CHUNK_ROWS)
    )
    if precision is not None:
        for chunk in chunks:
            _write_csv_chunk(f, chunk, precision)
        return
    with ThreadPoolExecutor(_CSV_THREADS) as pool:
        pending: deque = deque()
        for chunk in chunks:
            pending.append((chunk, pool.submit(_csv_rows, chunk)))
            if len(pending) >= _CSV_THREADS:
                done, rows = pending.popleft()
                _write_csv_chunk(f, done, None, rows.result())
        while pending:
            done, rows = pending.popleft()
            _write_csv_chunk(f, done, None, rows.result())


def _write_parquet(
    f: IO[bytes], arrays: Mapping[str, np.ndarray], metadata: Mapping[str, str] | None = None
) -> None:
    import pyarrow.parquet as pq  # pyarrow (~30 ms) only when a table is read or written

    table = _arrow_table(arrays)
    if metadata:
        table = table.replace_schema_metadata(dict(metadata))
    pq.write_table(table, f, write_page_checksum=True)  # verified on read
