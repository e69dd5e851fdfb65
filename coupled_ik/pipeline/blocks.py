"""A long recording read, solved and written in blocks, so that memory stays flat with length.

:func:`solve_file_in_blocks` reads :data:`BLOCK_FRAMES` frames at a time (Parquet record
batches, CSV blocks of lines each parsed by pyarrow on its own), solves each block
warm-started from the previous block's last solution
(``Pipeline.solve_recording(warm_start=...)``), and appends it to the output (Parquet row
groups, CSV rows) in one atomic write. The numbers are those of the whole-recording solve
while the frame rate (taken per block) is the same in every block, as it is for a regular
clock (invalid frames at a block's end are moved to the next block, so that the gap before
its first solved frame is the one the whole solve sees).

Only the batch path streams: alignment tracking, solvers on glove readings and recordings
with a problem the streaming reader cannot judge like the full reader (a bad number, a time
that is not increasing, a header it cannot read) fall back to the whole-file path, which
gives the usual error message.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from coupled_ik.ik.adaptive_use import output_metadata
from coupled_ik.io import table_write
from coupled_ik.io.atomic import atomic_open
from coupled_ik.io.recordings import Recording, read_recording, write_table
from coupled_ik.io.table_read import _column_array
from coupled_ik.io.table_write import check_output

BLOCK_FRAMES = 50_000
"""Frames per block: about 25 MB of solved columns, the unit of memory of a long solve (a
Parquet input is read a row group at a time, so its row groups bound the memory too)."""


class _CannotStream(Exception):
    """The streaming reader cannot judge this file like the full reader: read it whole."""


def iter_blocks(
    path: Path, block: int = BLOCK_FRAMES, first_row_group: int = 0, first_byte: int = 0
) -> Iterator[Recording]:
    """Recordings of at most ``block`` frames (CSV: about that many) in file order, with the
    schema checked and time finite and strictly increasing across blocks. A chunk of a
    batch's long recording (:mod:`coupled_ik.pipeline.parts`) starts later: a Parquet file's
    row groups before ``first_row_group`` are not read, nor a CSV's bytes before
    ``first_byte`` (the start of a line; 0: the first after the header).

    Raises:
        _CannotStream: anything the full reader reports with a better message.
    """
    from coupled_ik.io.recordings import _check_recording_schema  # the reader's own check

    parquet = path.suffix.lower() == ".parquet"
    batches = _parquet_batches(path, block, first_row_group) if parquet else None
    if batches is None:
        batches = _csv_batches(path, block, first_byte)
    last = -math.inf
    try:
        for batch in batches:
            names = batch.schema.names
            if "time" not in names or len(set(names)) != len(names):
                raise _CannotStream
            _check_recording_schema(names, path, False)
            cols = {n: _floats(batch.column(n)) for n in names}
            t = cols.pop("time")
            if len(t) == 0:
                continue
            if not np.all(np.isfinite(t)) or t[0] <= last or np.any(np.diff(t) <= 0):
                raise _CannotStream
            last = float(t[-1])
            yield Recording(t, cols, path)
    except _CannotStream:
        raise
    except Exception as exc:  # pyarrow's parse errors, a schema problem: the full reader's
        raise _CannotStream from exc


def _floats(column) -> np.ndarray:

    if not (pa.types.is_floating(column.type) or pa.types.is_integer(column.type)):
        raise _CannotStream
    # from the buffers, as the full reader (to_numpy of a column with nulls imports pandas)
    as_float = column if column.type == pa.float64() else column.cast(pa.float64(), safe=False)
    values = _column_array(pa.chunked_array([as_float]))
    if pa.types.is_integer(column.type) and len(values) and np.fmax.reduce(np.abs(values)) > 2**53:
        raise _CannotStream  # beyond what a float64 holds exactly: the full reader says so
    return values


def _parquet_batches(path: Path, block: int, first_row_group: int = 0):

    try:
        pf = pq.ParquetFile(path, page_checksum_verification=True)  # as the full reader
    except Exception as exc:
        raise _CannotStream from exc
    # Row group by row group: ParquetFile.iter_batches's memory grows with the file's length
    # (measured in benchmarks/results/batch.md), one row group's does not.
    for i in range(first_row_group, pf.metadata.num_row_groups):
        yield from pf.read_row_group(i).to_batches(max_chunksize=block)


def _csv_batches(path: Path, block: int, first_byte: int = 0):

    with open(path, "rb") as f:
        header = f.readline()
        sample = f.read(1 << 16)
    names = header.decode("utf-8", "replace").strip().split(",")
    row_bytes = max(16, len(sample) // max(1, sample.count(b"\n")))
    convert = pacsv.ConvertOptions(
        column_types={n.strip(): pa.float64() for n in names},
        null_values=["", "nan", "NaN", "NAN"],
        strings_can_be_null=False,
    )
    size = max(1 << 16, block * row_bytes)
    read = pacsv.ReadOptions(use_threads=False, block_size=2 * size + len(header))
    # Each block of lines parsed on its own: pyarrow's streaming reader (open_csv) holds
    # hundreds of MB ahead of the batches it gives (830 MB of a 780 MB file at the first).
    for lines in _line_blocks(path, size, first_byte):
        table = pacsv.read_csv(
            pa.py_buffer(header + lines), read_options=read, convert_options=convert
        )
        yield from table.to_batches()


def _line_blocks(path: Path, size: int, first_byte: int = 0):
    """The file after its header (from ``first_byte``, where not 0) in pieces of about
    ``size`` bytes that end at a line end."""
    with open(path, "rb") as f:
        f.readline()
        if first_byte:
            f.seek(first_byte)
        rest = b""
        while data := f.read(size):
            data = rest + data
            cut = data.rfind(b"\n") + 1
            data, rest = data[:cut], data[cut:]
            if data:
                yield data
        if rest.strip():
            yield rest


def solve_file_in_blocks(
    pipeline,
    in_path: str | os.PathLike[str],
    out_path: str | os.PathLike[str],
    *,
    on_invalid: str = "flag",
    jobs: int | None = 1,
    block: int = BLOCK_FRAMES,
    report=lambda k: None,
) -> tuple[int, int]:
    """Solve ``in_path`` into ``out_path`` block by block (atomically: the output appears
    complete or not at all).

    Returns:
        (frames, valid frames).

    Raises:
        CoupledIKError: as ``read_recording``, ``Pipeline.solve_recording`` and
            ``write_table`` do.
    """

    in_path, out_path = Path(in_path), Path(out_path)
    streamable = pipeline.alignment_tracker is None and not getattr(
        pipeline.solver, "uses_readings", False
    )
    if streamable:
        try:
            return _stream(pipeline, in_path, out_path, on_invalid, jobs, block, report)
        except _CannotStream:
            pass
    rec = read_recording(in_path)
    cols, summary = pipeline.solve_recording(rec, on_invalid=on_invalid, jobs=jobs)
    parquet = out_path.suffix.lower() == ".parquet"
    meta = output_metadata(pipeline, rec.frame_rate) if parquet else None
    write_table(out_path, cols, inputs=[in_path], metadata=meta)
    report(summary.frames)
    return summary.frames, summary.valid


def _stream(pipeline, in_path, out_path, on_invalid, jobs, block, report) -> tuple[int, int]:

    check_output(out_path, inputs=[in_path])
    recs = iter_blocks(in_path, block)
    return solve_blocks(pipeline, recs, out_path, on_invalid, jobs, block, report)


def solve_blocks(
    pipeline, recs, out_path, on_invalid, jobs, block, report, warm_start=None
) -> tuple[int, int]:
    """Solve the blocks ``recs`` (consecutive pieces of one recording), each warm-started
    from the previous block's last solution (the first from ``warm_start``), into
    ``out_path`` in one atomic write; (frames, valid frames)."""
    frames = valid = 0
    q0 = warm_start
    joints = pipeline.hand.joint_names
    with atomic_open(out_path, "wb") as f, _BlockWriter(f, out_path, pipeline) as writer:
        for rec in _ending_valid(pipeline, recs, block):
            cols, summary = pipeline.solve_recording(
                rec, on_invalid=on_invalid, jobs=jobs, warm_start=q0
            )
            ok = np.flatnonzero(np.asarray(cols["valid"]) > 0)
            if ok.size:
                q0 = np.array([cols[j][ok[-1]] for j in joints])
            writer.write(cols, rec.frame_rate)
            frames += summary.frames
            valid += summary.valid
            report(summary.frames)
            del cols
    return frames, valid


def _ending_valid(pipeline, recs: Iterator[Recording], block: int) -> Iterator[Recording]:
    """The blocks, each cut after its last valid frame, the invalid frames after it moved to
    the next block: the next block's first solved frame then sees the gap before it (the
    temporal prior's span) as the whole-recording solve does. At most ``block`` frames are
    held back, so a long run of invalid frames is still solved in bounded memory."""
    held: Recording | None = None
    for rec in recs:
        if held is not None:
            rec = _concat(held, rec)
            held = None
        _, ok, _ = pipeline.glove_angles(rec)
        cut = int(np.flatnonzero(ok)[-1]) + 1 if ok.any() else 0
        if cut < len(rec) and len(rec) - cut <= block:
            held = _slice(rec, cut, len(rec))
            rec = _slice(rec, 0, cut)
        if len(rec):
            yield rec
    if held is not None:
        yield held


def _slice(rec: Recording, a: int, b: int) -> Recording:
    return Recording(rec.time[a:b], {k: v[a:b] for k, v in rec.columns.items()}, rec.path)


def _concat(a: Recording, b: Recording) -> Recording:
    cols = {k: np.concatenate([a.columns[k], b.columns[k]]) for k in b.columns}
    return Recording(np.concatenate([a.time, b.time]), cols, b.path)


class _BlockWriter:
    """Appends blocks of columns to an open binary file as CSV rows or Parquet row groups,
    in the format ``write_table`` writes; a Parquet file with what solved it in its metadata
    (:func:`~coupled_ik.ik.adaptive_use.output_metadata` of ``pipeline`` at the first block's
    frame rate), as ``solve`` writes one."""

    def __init__(self, f, path: Path, pipeline=None):
        self.f, self.path, self.parquet = f, path, path.suffix.lower() == ".parquet"
        self.pipeline = pipeline
        self.writer = None
        self.header = False

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        if self.writer is not None:
            self.writer.close()

    def write(self, cols, rate_hz: float | None = None) -> None:

        arrays = table_write._prepare_columns(self.path, cols)
        if self.parquet:
            table = table_write._arrow_table(arrays)
            if self.writer is None:
                schema = table.schema
                if self.pipeline is not None:
                    schema = schema.with_metadata(output_metadata(self.pipeline, rate_hz))
                self.writer = pq.ParquetWriter(self.f, schema, write_page_checksum=True)
            self.writer.write_table(table)
            return
        if not self.header:
            self.f.write((",".join(arrays) + "\n").encode("utf-8"))
            self.header = True
        table_write._write_csv_chunk(self.f, arrays, None)
