"""``coupled-ik recover``: the recording an interrupted ``coupled-ik record`` left in its journal.

``record`` writes every sample to ``<output>.journal`` as it arrives and deletes the journal
once the recording is written (:mod:`coupled_ik.commands.journal`). After a crash, a kill or
a power cut the journal is still there; this command writes the recording from it, with the
same columns and the same board-to-host clock mapping ``record`` would have used, atomically.
A last line cut short by the crash is skipped and counted. The journal is kept until you
delete it (``--remove`` deletes it once the recording is written).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from coupled_ik.commands import live
from coupled_ik.commands.journal import SUFFIX, read_journal
from coupled_ik.commands.live import Converted
from coupled_ik.commands.record import RecordingTable, summary, write_recording
from coupled_ik.errors import RecordingError


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("journal", type=Path, metavar="JOURNAL", help="the <output>.journal file")
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        default=None,
        metavar="REC",
        help="the recording to write (default: the journal's name without .journal)",
    )
    p.add_argument(
        "--remove", action="store_true", help="delete the journal once the recording is written"
    )


def run(args: argparse.Namespace) -> int:
    path = args.journal
    name, entries, bad = read_journal(path)
    if args.output is not None:
        output = args.output
    elif path.name.endswith(SUFFIX) and len(path.name) > len(SUFFIX):
        output = path.with_name(path.name[: -len(SUFFIX)])
    else:
        output = path.with_name(name) if name else None
    if output is None:
        raise RecordingError("cannot tell the output's name: give -o REC", path)
    output = live.check_output_path(output)
    if not entries:
        raise RecordingError("the journal holds no sample; nothing written", path)
    table = RecordingTable()
    for e in entries:
        table.add(e.sample, Converted(e.angles, e.raw, e.ok, e.reason))
    columns = write_recording(output, table)
    print(f"{path} -> {output}")
    for line in summary(table, columns):
        if line:
            print(line)
    if bad:
        shown = ", ".join(str(n) for n in bad[:5]) + (", ..." if len(bad) > 5 else "")
        print(f"  unreadable lines skipped: {len(bad)} (line {shown}; a crash cuts the last one)")
    if args.remove:
        path.unlink()
        print(f"  removed {path}")
    return 0
