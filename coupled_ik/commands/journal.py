"""The journal of a recording in progress: every sample on disk as it arrives.

``coupled-ik record`` keeps its samples in memory and writes the recording once, at the end
(the board clock is mapped onto the host's after the last sample). A crash, a kill or a power
cut before that end would lose the whole session, so every sample also goes to a journal,
``<output>.journal``, flushed to the disk about once a second. A clean end (the duration, a
Ctrl-C, the device giving up) writes the recording and deletes the journal; a second Ctrl-C
(abort) deletes it too. A journal left behind is an interrupted recording:
``coupled-ik recover <output>.journal`` writes the recording it holds, the same file ``record``
would have written from those samples.

Format: JSON Lines. The first line is a header ``{"coupled_ik_record_journal": 1, "output":
...}``. A names line ``{"raw": [glove joints], "angles": [glove joints]}`` gives the channels
of the sample lines after it (written again when they change); a sample line is ``[time,
device_time, received_time, ok, reason, raw values, angle values]`` (seconds on the host's
monotonic clock and the board's, ``null`` where unknown; counts and rad in the order of the
names). NaN is written as ``NaN``. About 300 bytes a sample with 10 raw and 10 angle
channels (10 MB a minute at 500 Hz). The last line may be cut short by the crash: it is
skipped and counted.
"""

from __future__ import annotations

import json
import logging
import os
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from coupled_ik.errors import RecordingError

log = logging.getLogger(__name__)

SUFFIX = ".journal"
FORMAT_KEY = "coupled_ik_record_journal"
VERSION = 1
SYNC_INTERVAL = 1.0  # s between two flushes to the disk


def journal_path(output: Path) -> Path:
    """Where the journal of a recording to ``output`` goes: ``<output>.journal``."""
    return output.with_name(output.name + SUFFIX)


class Journal:
    """Appends samples to ``<output>.journal`` (see the module docstring).

    A write that fails once recording runs (a full disk) stops the journal, with a warning,
    and the recording goes on in memory: the journal is a safeguard, not the recording.
    ``failed`` says why it stopped.

    Raises:
        RecordingError: a journal is there already (an earlier recording to ``output`` that
            did not finish), or it cannot be created.
    """

    def __init__(self, output: Path, clock=time.monotonic):
        self.path = journal_path(output)
        if self.path.exists():
            raise RecordingError(
                f"{self.path.name} is there: an earlier recording to {output.name} did not "
                f"finish. Recover it (coupled-ik recover {self.path}) or delete it",
                self.path,
            )
        try:
            self._file = open(self.path, "x", encoding="utf-8")  # noqa: SIM115 (closed by close())
        except OSError as exc:
            raise RecordingError(f"cannot create the journal: {exc.strerror}", self.path) from exc
        self._clock = clock
        self._dumps = json.JSONEncoder(separators=(",", ":")).encode
        self._file.write(self._dumps({FORMAT_KEY: VERSION, "output": output.name}) + "\n")
        self._synced = clock()
        self._names: tuple[tuple[str, ...], tuple[str, ...]] | None = None
        self.failed: str | None = None

    def add(self, sample, converted) -> None:
        """One sample (a GloveSample and its conversion), on disk within a second."""
        if self.failed is not None:
            return
        raw, angles = converted.raw, converted.angles
        names = (tuple(raw), tuple(angles))
        line = [
            sample.time,
            sample.device_time,
            sample.received_time,
            1 if converted.ok else 0,
            converted.reason,
            list(raw.values()),
            list(angles.values()),
        ]
        try:
            if names != self._names:
                self._file.write(self._dumps({"raw": names[0], "angles": names[1]}) + "\n")
                self._names = names
            self._file.write(self._dumps(line) + "\n")
            if self._clock() - self._synced >= SYNC_INTERVAL:
                self.sync()
        except OSError as exc:
            self._fail(exc)

    def sync(self) -> None:
        """Everything added so far onto the disk."""
        self._file.flush()
        os.fsync(self._file.fileno())
        self._synced = self._clock()

    def _fail(self, exc: OSError) -> None:
        self.failed = exc.strerror or str(exc)
        log.warning(
            "%s: %s; the journal stops here, the recording goes on in memory",
            self.path,
            self.failed,
        )
        try:
            self._file.close()
        except OSError:
            pass

    def close(self, remove: bool) -> None:
        """Close; delete the journal when ``remove`` (the recording is written, or abandoned)."""
        try:
            if not self._file.closed:
                if not remove:
                    self.sync()
                self._file.close()
        except OSError as exc:
            self._fail(exc)
        if remove:
            self.path.unlink(missing_ok=True)


@dataclass(frozen=True)
class JournalSample:
    """A sample as the journal keeps it (what :class:`RecordingTable` reads of one)."""

    time: float
    device_time: float | None
    received_time: float | None


@dataclass(frozen=True)
class JournalEntry:
    sample: JournalSample
    ok: bool
    reason: str | None
    raw: dict[str, float]
    angles: dict[str, float]


def read_journal(path: Path) -> tuple[str, list[JournalEntry], list[int]]:
    """The output name, the samples, and the line numbers that could not be read.

    A line cut short at the end (the crash) or one that is not a sample is skipped and its
    number returned, so that the caller can count and report it.

    Raises:
        RecordingError: the file is missing or unreadable, or is not a journal (no header).
    """
    try:
        f = open(path, encoding="utf-8")  # noqa: SIM115
    except OSError as exc:
        raise RecordingError(f"cannot read the journal: {exc.strerror}", path) from exc
    try:
        with f:
            return _read(path, f)
    except UnicodeDecodeError as exc:
        raise RecordingError(f"not a coupled-ik record journal (not text: {exc})", path) from exc


def _read(path: Path, f) -> tuple[str, list[JournalEntry], list[int]]:
    """The body of :func:`read_journal`, on the open file."""
    lines = _lines(f)
    header = next(lines, None)
    try:
        head = json.loads(header[1]) if header else None
    except ValueError:
        head = None
    if not isinstance(head, dict) or head.get(FORMAT_KEY) != VERSION:
        raise RecordingError(
            f'not a coupled-ik record journal (expected a header with "{FORMAT_KEY}": {VERSION})',
            path,
            line=1,
        )
    entries, bad = [], []
    raw_names = angle_names = None  # from the last names line
    for number, text in lines:
        try:
            item = json.loads(text)
            if isinstance(item, dict):
                raw_names = [str(n) for n in item["raw"]]
                angle_names = [str(n) for n in item["angles"]]
                continue
            t, dev, rec, ok, reason, raw, angles = item
            if raw_names is None or len(raw) != len(raw_names) or len(angles) != len(angle_names):
                raise ValueError("values do not match the names")
            entry = JournalEntry(
                JournalSample(float(t), _opt(dev), _opt(rec)),
                bool(ok),
                None if reason is None else str(reason),
                dict(zip(raw_names, map(float, raw))),
                dict(zip(angle_names, map(float, angles))),
            )
        except (ValueError, TypeError, KeyError):
            bad.append(number)
            continue
        entries.append(entry)
    output = head.get("output")
    return (output if isinstance(output, str) else ""), entries, bad


def _lines(f) -> Iterator[tuple[int, str]]:
    for number, text in enumerate(f, start=1):
        if text.strip():
            yield number, text


def _opt(v) -> float | None:
    return None if v is None else float(v)
