"""A long recording of a batch solved as chunks that run as separate tasks (local workers or
Dask), then joined (:func:`coupled_ik.pipeline.many.solve_many`).

A chunk is rows ``start:stop`` of the input file. Each chunk but the first first solves the
:data:`~coupled_ik.pipeline.batch.CHUNK_LEAD_IN` frames before it, cold-started, and starts
warm from their last valid solution, as ``--jobs`` splits one recording
(``Pipeline.solve_recording``); inside a chunk the frames are read, solved and written in
blocks (:mod:`coupled_ik.pipeline.blocks`), read from the Parquet row group or the CSV line
just before the chunk, not from the file's start. Each chunk writes a hidden part file beside the
output (atomically); :func:`join` appends the parts into the output in one atomic write and
removes them. A chunk is the same function of the same file on every backend, so the local
and the Dask backends give the same numbers.
"""

from __future__ import annotations

import dataclasses
import math
import shutil
import time
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq

from coupled_ik.io.atomic import atomic_open
from coupled_ik.io.recordings import Recording, read_recording
from coupled_ik.io.table_write import check_output
from coupled_ik.pipeline import blocks
from coupled_ik.pipeline.batch import CHUNK_LEAD_IN, MIN_FRAMES_PER_JOB

CHUNK_FRAMES = blocks.BLOCK_FRAMES
"""Frames of one chunk of a long recording in a batch (500 s at 100 Hz): one block of the
block-wise solve (:mod:`coupled_ik.pipeline.blocks`), whatever the recording's length, so that
a worker holds the same at every length (benchmarks/results/batch_memory.md)."""


@dataclasses.dataclass(frozen=True)
class Chunk:
    """Rows ``start:stop`` of ``input`` (``stop`` None: to the end) solved into ``part``."""

    input: Path
    part: Path
    start: int
    stop: int | None
    frames: int

    def __str__(self) -> str:
        return f"{self.input} frames {self.start}:{'' if self.stop is None else self.stop}"


def chunks_of(input: Path, output: Path, frames: int, at_least: int = 1) -> list[Chunk]:
    """The chunks of a recording of about ``frames`` frames: :data:`CHUNK_FRAMES` each from
    its start, the last one the rest (a rest under :data:`MIN_FRAMES_PER_JOB` joins the chunk
    before it), smaller where that makes at least ``at_least`` chunks of at least
    :data:`MIN_FRAMES_PER_JOB` frames; one chunk (the recording whole) is an empty list."""
    wanted = min(at_least, frames // MIN_FRAMES_PER_JOB)
    size = CHUNK_FRAMES if wanted <= 1 else min(CHUNK_FRAMES, math.ceil(frames / wanted))
    starts = list(range(0, frames, size))
    if len(starts) > 1 and frames - starts[-1] < MIN_FRAMES_PER_JOB:
        starts.pop()
    if len(starts) <= 1:
        return []
    stops = [*starts[1:], None]  # the last chunk to the file's end (frames is an estimate)
    return [
        Chunk(input, part_path(output, k), a, b, (frames if b is None else b) - a)
        for k, (a, b) in enumerate(zip(starts, stops))
    ]


def part_path(output: Path, k: int) -> Path:
    """The hidden part file of chunk ``k`` of ``output`` (in its folder, its format)."""
    return output.with_name(f".{output.stem}.part{k}{output.suffix}")


def _rows(path: Path, start: int, stop: int | None) -> Iterator[Recording]:
    """Blocks of the rows ``start:stop`` of a recording. Reading starts at the Parquet row
    group, or the CSV line, of row ``start - 1`` (:func:`_start_of`), and that row is checked
    with the rest: each pair of consecutive times is then checked by some chunk, so a bad
    time anywhere fails the recording."""
    where, pos = _start_of(path, start - 1)
    try:
        for rec in blocks.iter_blocks(path, **where):
            n = len(rec)
            lo, hi = max(start, pos), pos + n if stop is None else min(stop, pos + n)
            if lo < hi:
                yield blocks._slice(rec, lo - pos, hi - pos)
            pos += n
            if stop is not None and pos >= stop:
                return
    except blocks._CannotStream:  # the full reader's error message, or the recording whole
        rec = read_recording(path)
        end = len(rec) if stop is None else min(stop, len(rec))
        if max(start, pos) < end:
            yield blocks._slice(rec, max(start, pos), end)


def _start_of(path: Path, row: int) -> tuple[dict[str, int], int]:
    """Where to read from for row ``row``: :func:`~coupled_ik.pipeline.blocks.iter_blocks`'s
    start argument and the first row read there. A Parquet file's row group holding ``row``;
    a CSV's line of ``row`` (:func:`_csv_line`); the file's start (``{}, 0``) for a row
    before the first or where the metadata or the lines do not say (the reader then judges
    the file from its start)."""
    if row <= 0:
        return {}, 0
    if path.suffix.lower() != ".parquet":
        return _csv_line(path, row)
    try:
        meta = pq.ParquetFile(path).metadata
    except Exception:  # read from the start, where the streaming reader judges it
        return {}, 0
    first = 0
    for i in range(meta.num_row_groups):
        n = meta.row_group(i).num_rows
        if row < first + n:
            return {"first_row_group": i}, first
        first += n
    return {}, 0


def _csv_line(path: Path, row: int, piece: int = 1 << 20) -> tuple[dict[str, int], int]:
    """``({"first_byte": offset}, row)``: the byte offset of data line ``row`` (0: the first
    after the header), found by counting line ends, not parsing. Only where every line before
    it is one row as the parser sees it (no empty line, no carriage return but in CRLF; a CRLF
    cut by a piece's end counts as not): else, or in a shorter file, ``({}, 0)``. The count
    goes on from the last line found in the same file in this process (a worker takes a
    recording's chunks in order)."""
    stat = path.stat()
    key = (str(path), stat.st_size, stat.st_mtime_ns)
    known = _LINES.get(key)
    with open(path, "rb") as f:
        header = f.readline()
        at, offset, prev = (0, len(header), header[-2:]) if known is None else known
        if at > row:
            at, offset, prev = 0, len(header), header[-2:]
        f.seek(offset)
        while at < row:
            data = f.read(piece)
            if not data:
                return {}, 0
            ends = data.count(b"\n")
            if at + ends >= row:
                cut = -1
                for _ in range(row - at):
                    cut = data.index(b"\n", cut + 1)
                data, ends = data[: cut + 1], row - at
            crs = data.count(b"\r")
            seen = prev + data
            if b"\n\n" in seen or crs and (b"\n\r\n" in seen or crs != data.count(b"\r\n")):
                return {}, 0
            at, offset, prev = at + ends, offset + len(data), data[-2:]
    _LINES.clear()  # one file at a time
    _LINES[key] = (row, offset, prev)
    return {"first_byte": offset}, row


_LINES: dict[tuple, tuple[int, int, bytes]] = {}  # (path, size, mtime) -> (row, offset, tail)


def solve_chunk(
    pipeline, chunk: Chunk, on_invalid: str, report: Callable[[int], object]
) -> tuple[int, int, float]:
    """Solve one chunk into its part file: (frames, valid frames, run time in s)."""
    t0 = time.perf_counter()
    q0 = None
    a = max(0, chunk.start - CHUNK_LEAD_IN)
    if a < chunk.start:  # the lead-in, cold-started, thrown away
        lead = list(_rows(chunk.input, a, chunk.start))
        rec = Recording(
            np.concatenate([r.time for r in lead]),
            {k: np.concatenate([r.columns[k] for r in lead]) for k in lead[0].columns},
            chunk.input,
        )
        cols, _ = pipeline.solve_recording(rec, on_invalid=on_invalid)
        ok = np.flatnonzero(np.asarray(cols["valid"]) > 0)
        if ok.size:
            q0 = np.array([cols[j][ok[-1]] for j in pipeline.hand.joint_names])
    check_output(chunk.part, inputs=[chunk.input])
    recs = _rows(chunk.input, chunk.start, chunk.stop)
    frames, valid = blocks.solve_blocks(
        pipeline, recs, chunk.part, on_invalid, 1, blocks.BLOCK_FRAMES, report, warm_start=q0
    )
    return frames, valid, time.perf_counter() - t0


def join(output: Path, parts: Sequence[Path]) -> None:
    """Append the part files into ``output`` (one atomic write: Parquet row groups one at a
    time, CSV bytes without the parts' headers after the first), then remove them."""
    with atomic_open(output, "wb") as f:
        if output.suffix.lower() == ".parquet":
            _join_parquet(f, parts)
        else:
            for k, part in enumerate(parts):
                with open(part, "rb") as src:
                    if k:
                        src.readline()  # the header, written once
                    shutil.copyfileobj(src, f, 1 << 20)
    remove(parts)


def _join_parquet(f, parts: Sequence[Path]) -> None:
    writer = None
    try:
        for part in parts:
            pf = pq.ParquetFile(part, page_checksum_verification=True)
            if writer is None:
                writer = pq.ParquetWriter(f, pf.schema_arrow, write_page_checksum=True)
            for i in range(pf.metadata.num_row_groups):
                writer.write_table(pf.read_row_group(i))
    finally:
        if writer is not None:
            writer.close()


def remove(parts: Sequence[Path]) -> None:
    """Remove part files (those that exist)."""
    for part in parts:
        part.unlink(missing_ok=True)
