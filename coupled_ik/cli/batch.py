"""``coupled-ik batch``: many recordings (files, folders, globs) into a mirrored output folder,
resumable through a manifest beside each output (:func:`coupled_ik.pipeline.many.solve_many`).
"""

from __future__ import annotations

import argparse

from coupled_ik.cli import solve
from coupled_ik.errors import CoupledIKError
from coupled_ik.io.exports.formats import EXPORT_FORMATS
from coupled_ik.pipeline.batch import check_backend

JOBS_HELP = (
    "local worker processes (default: one per core), forked once, each taking recording after "
    "recording; a recording longer than 50 000 frames goes to them as chunks of 50 000, each "
    "with a lead-in of frames (solved and thrown away) so that it starts warm; 1 solves all "
    "in this process"
)


def add_arguments(p: argparse.ArgumentParser) -> None:
    solve.add_arguments(p, jobs_help=JOBS_HELP)  # --force, --backend and --jobs among them
    g = p.add_argument_group("batch")
    g.add_argument(
        "--scheduler",
        metavar="tcp://HOST:PORT",
        help="send the recordings to this Dask scheduler (the `dask` extra) instead of "
        "local worker processes",
    )
    g.add_argument(
        "--dask-local",
        type=int,
        metavar="N",
        help="start a Dask LocalCluster of N worker processes on 127.0.0.1 for the run",
    )


def run(args: argparse.Namespace) -> int:
    if args.format in EXPORT_FORMATS:
        raise CoupledIKError(
            f"batch --format {args.format}: batch writes joint-angle tables (csv or parquet); "
            "an export is written by solve (one recording, or several with -o FOLDER)"
        )
    if args.strict or args.on_invalid == "fail":
        flag = "--strict" if args.strict else "--on-invalid fail"
        raise CoupledIKError(
            f"batch {flag}: a batch reports a recording that fails and goes on (exit code 2 "
            "if any failed); use solve for a run that stops at the first failure or warning"
        )
    tracking = args.track_alignment or args.track_rate is not None
    check_backend(args.backend, tracking)  # once, not for every recording
    with solve.sigterm_as_interrupt():  # as Ctrl-C: no temporary file left, exit code 130
        return solve.run_many(args, "batch")
