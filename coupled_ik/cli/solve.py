"""``coupled-ik solve``: glove recordings in, hand joint angles and quality columns out."""

from __future__ import annotations

import argparse
import contextlib
import signal
import sys
from pathlib import Path

from coupled_ik.cli import common
from coupled_ik.errors import CoupledIKError
from coupled_ik.ik import adaptive_use as adaptive
from coupled_ik.ik import batched_warm
from coupled_ik.ik.batched import BACKENDS
from coupled_ik.io.exports.formats import EXPORT_FORMATS, default_output, write_export
from coupled_ik.io.exports.rosbag import check_bag_path
from coupled_ik.io.recordings import is_user_column, read_recording, timing_warnings
from coupled_ik.io.table_write import check_output
from coupled_ik.pipeline.batch import Pipeline
from coupled_ik.pipeline.inputs import output_folder

CONVERGED_FRACTION = 0.5
"""Below this fraction of solved frames converged, the summary warns (and ``--strict``
fails): the angles of frames that did not converge are the solver's best effort only."""


def add_arguments(p: argparse.ArgumentParser, jobs_help: str | None = None) -> None:
    """solve's options on ``p``; ``jobs_help``: another help text of ``-j`` (batch's)."""
    _io_arguments(p)
    _run_arguments(p, jobs_help)
    _add_force(p)
    common.add_estimation_arguments(p)


def _io_arguments(p: argparse.ArgumentParser) -> None:
    """What is read and what is written."""
    p.add_argument(
        "recordings",
        nargs="+",
        type=Path,
        metavar="REC",
        help="recordings (.csv or .parquet) with a time column and glove joint "
        "columns (rad) or raw sensor columns",
    )
    p.add_argument(
        "-o",
        "--output",
        type=Path,
        metavar="OUT",
        help="output file for one recording, or a folder for several "
        "(default: REC_solved.csv next to each input)",
    )
    p.add_argument(
        "--format",
        choices=("csv", "parquet", *EXPORT_FORMATS),
        help="output format: csv or parquet (when OUT is a folder or not given; default: "
        "csv), or an export instead of the joint angles: openxr (a table of the 26 OpenXR "
        "hand joints), keypoints21 (the 21 retargeting keypoints), rosbag2 (a ROS 2 bag "
        "folder); see docs/formats.md",
    )
    p.add_argument(
        "--keep-columns",
        action="store_true",
        help="pass the recording's own columns (subject, trial, markers, ...) through to the "
        "output without a warning; without it they are passed through with one",
    )
    common.add_sensors_option(p)


JOBS_HELP = (
    "workers (default: one per core): a recording is split into N contiguous "
    "chunks, each but the first starting a little earlier (a lead-in of frames, solved "
    "and thrown away) so that it is warm where the single stream would be; the batched "
    "backend solves them in N threads of this process (its compiled kernel runs without "
    "the GIL), placo in N worker processes; 1 solves it in this process"
)
"""The help text of solve's ``-j``."""


def _run_arguments(p: argparse.ArgumentParser, jobs_help: str | None = None) -> None:
    """How the run treats bad frames and warnings, and what solves it where."""
    p.add_argument(
        "--on-invalid",
        choices=("flag", "fail"),
        default="flag",
        help="a bad frame is marked invalid and counted (flag, default) or stops "
        "the run with exit code 2 (fail); of several recordings, one that cannot be "
        "read or solved is reported and skipped, the others solved, and the run exits "
        "with code 2 (flag), or it stops the run (fail)",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="exit with code 1 when a warning is given (fewer than half of the solved "
        "frames converged, implausible or bursty timestamps); the outputs are written",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--backend",
        choices=BACKENDS,
        default="auto",
        help="what solves the recording: auto (default: batched where it solves the same "
        "problem with its compiled kernel: the coupled solver with settings it supports, a "
        "hand from a profile, no alignment tracking, the fast extra; else placo), placo (the "
        "reference) or batched (the same problem and iteration as array code, PlaCo's answers "
        "to rounding on converged frames: a numba kernel where the fast extra is installed, "
        "compiled once and cached, else numpy; see benchmarks/results/batched.md); the "
        "summary of one recording names the one that ran, a batch's manifests record it",
    )
    p.add_argument(
        "-j",
        "--jobs",
        type=_jobs,
        default=None,
        metavar="N",
        help=jobs_help or JOBS_HELP,
    )


def _add_force(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--force",
        action="store_true",
        help="with several recordings and -o FOLDER, as in batch: solve every recording again, "
        "even those whose output and manifest match",
    )


def _jobs(text: str) -> int:
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise argparse.ArgumentTypeError(f"expected a positive number of processes, got {text!r}")
    return n


def output_paths(inputs: list[Path], output: Path | None, fmt: str | None) -> list[Path]:
    """One output path per input: OUT itself for one input, else files in the folder OUT.

    Each is checked before anything is solved (:func:`check_output`: known format, not an
    input, not a device, a writable folder).

    Raises:
        CoupledIKError: an output that cannot be written, named with the reason.
    """
    ext = "." + (fmt or "csv")
    if output is not None and len(inputs) == 1 and (fmt == "rosbag2" or not output.is_dir()):
        return [_check_output(output, fmt, inputs)]
    folder = output
    if folder is not None:
        output_folder(folder, "with several recordings, -o must be a folder")
    if fmt in EXPORT_FORMATS:
        paths = [default_output(rec, fmt, folder) for rec in inputs]
    else:
        paths = [(folder or rec.parent) / f"{rec.stem}_solved{ext}" for rec in inputs]
    if len(set(paths)) != len(paths):
        raise CoupledIKError("two recordings would write the same output; rename one")
    for path in paths:
        _check_output(path, fmt, inputs)
    return paths


def _check_output(path: Path, fmt: str | None, inputs: list[Path]) -> Path:
    """A table output as :func:`check_output` checks it; a bag folder: new or a bag."""
    if fmt == "rosbag2":
        return check_bag_path(path)
    return check_output(path, inputs=inputs)


@contextlib.contextmanager
def sigterm_as_interrupt():
    """SIGTERM raises KeyboardInterrupt like Ctrl-C: an atomic write in progress removes its
    temporary file and the command exits with 130."""

    def interrupt(signum, frame):
        raise KeyboardInterrupt

    try:
        previous = signal.signal(signal.SIGTERM, interrupt)
    except ValueError:  # not the main thread: leave the signal alone
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def run(args: argparse.Namespace) -> int:
    with sigterm_as_interrupt():
        return _run(args)


def _run(args: argparse.Namespace) -> int:
    if _through_batch(args):
        return run_many(args, "solve")
    outputs = output_paths(args.recordings, args.output, args.format)
    hand = common.load_hand(args)
    glove = common.load_glove(args, hand.side)
    pipeline = Pipeline(
        hand,
        glove,
        common.make_solver(args, hand, adaptive=True),
        common.load_alignment(args, hand.side),
        common.load_sensors(args.sensors),
        backend=args.backend,
    )
    tracking = args.track_alignment or args.track_rate is not None
    if pipeline.backend_for(tracking) == "batched":
        batched_warm.start()  # numba's kernel loaded while the recording is read
    progress = None if not args.no_progress else False
    failed: list[Path] = []
    warned = 0
    for rec_path, out_path in zip(args.recordings, outputs):
        try:
            warned += _solve_one(args, pipeline, rec_path, out_path, progress)
        except CoupledIKError as exc:
            # One recording that cannot be read or solved does not cost the others: it is
            # reported and skipped, and the run fails at the end (unless it stops at once).
            if len(outputs) == 1 or args.on_invalid == "fail":
                raise
            print(f"coupled-ik solve: error: {exc} (skipped)", file=sys.stderr)
            failed.append(rec_path)
    if failed:
        names = ", ".join(str(p) for p in failed)
        print(
            f"coupled-ik solve: {len(outputs) - len(failed)} of {len(outputs)} recordings "
            f"solved; not solved: {names}",
            file=sys.stderr,
        )
        return 2
    if warned and args.strict:
        print(f"coupled-ik solve: --strict: {warned} warning(s), exit code 1", file=sys.stderr)
        return 1
    return 0


def _through_batch(args: argparse.Namespace) -> bool:
    """Several recordings into the folder -o go the batch's way (a manifest beside each
    output, a rerun skips those that match, --force redoes them): all but exports,
    ``--noise/--coupling auto``, ``--on-invalid fail``, ``--strict``, a missing file and
    recordings with user columns, which are solved one by one below."""
    recs = args.recordings
    if len(recs) < 2 or args.output is None or args.format in EXPORT_FORMATS:
        return False
    # the first failure stops the run; --strict counts the warnings of the full summaries
    if args.on_invalid == "fail" or args.strict:
        return False
    if adaptive.learned_from_args(args) or not all(p.is_file() for p in recs):
        return False
    return not any(map(_has_user_columns, recs))


def _has_user_columns(path: Path) -> bool:
    try:
        if path.suffix.lower() == ".parquet":
            # lazy: pyarrow.parquet stays off coupled-ik's start-up (only several inputs read it)
            import pyarrow.parquet as pq

            names = pq.read_schema(path).names
        else:
            with open(path, encoding="utf-8", errors="replace") as f:
                names = f.readline().strip().split(",")
    except (OSError, ValueError):  # unreadable: the one-by-one solve reports it
        return True
    return any(is_user_column(n.strip()) for n in names)


def run_many(args: argparse.Namespace, command: str) -> int:
    """The recordings (files, folders, globs) into the folder -o through
    :func:`~coupled_ik.pipeline.many.solve_many`; a line per recording (solve) or per
    failure (batch, as it happens), then the counts. Exit code 2 if one failed."""
    if args.output is None:
        raise CoupledIKError(f"{command} needs -o OUTPUT_FOLDER")
    # lazy: the batch machinery (parts, manifests, the Dask backend) stays off the start-up
    from coupled_ik.pipeline.many import solve_many

    table = solve_many(
        args.recordings,
        args.output,
        jobs=args.jobs,
        scheduler=getattr(args, "scheduler", None),
        dask_local=getattr(args, "dask_local", None),
        format=args.format or ("csv" if command == "solve" else None),
        force=args.force,
        options=args,
        progress=None if not args.no_progress else False,
    )
    status = table["status"]
    if command == "solve":
        for row in zip(*(table[k] for k in ("input", "output", "status", "frames", "reason"))):
            print(f"{row[0]} -> {row[1]} ({row[2]}, {row[3]} frames{_why(row[4])})")
    counts = {k: status.count(k) for k in ("solved", "skipped", "failed")}
    frames = sum(f for f, s in zip(table["frames"], status) if s == "solved")
    print(
        f"{len(status)} recordings: {counts['solved']} solved ({frames} frames), "
        f"{counts['skipped']} skipped (manifest matches), {counts['failed']} failed"
    )
    if counts["failed"]:  # each failure's reason is printed as it happens
        failed = ", ".join(p for p, s in zip(table["input"], status) if s == "failed")
        done = len(status) - counts["failed"]
        print(
            f"coupled-ik {command}: {done} of {len(status)} recordings solved; not solved: "
            f"{failed}",
            file=sys.stderr,
        )
        return 2
    return 0


def _why(reason: str | None) -> str:
    return f": {reason}" if reason else ""


def _solve_one(args, pipeline, rec_path: Path, out_path: Path, progress) -> int:
    """Solve and write one recording; returns the number of warnings given."""
    rec = read_recording(rec_path, allow_extra=is_user_column)
    warnings = timing_warnings(rec.time)
    user = {name: rec[name] for name in rec.columns if is_user_column(name)}
    if user and not args.keep_columns:
        warnings.append(
            f"columns {', '.join(user)} are not glove, raw, truth or valid columns: passed "
            "through to the output (--keep-columns keeps them silently)"
        )
    if args.track_alignment or args.track_rate is not None:
        pipeline.alignment_tracker = common.make_tracker(
            args, pipeline.T_palm_glove, rec.frame_rate or 100.0
        )
    fit, auto = None, adaptive.learned_from_args(args)
    if auto:  # --noise auto, --coupling auto: learned from this recording first
        fit = adaptive.fit_pipeline(pipeline, rec, auto)
        pipeline = fit.pipeline
    cols, summary = pipeline.solve_recording(
        rec,
        progress=progress,
        on_invalid=args.on_invalid,
        label=rec_path.name,
        jobs=args.jobs,
    )
    summary.estimator = adaptive.used(pipeline, rec.frame_rate, fit)
    summary.learn_elapsed = fit.seconds if fit is not None else 0.0
    if summary.valid and summary.converged < CONVERGED_FRACTION * summary.valid:
        warnings.append(
            f"only {summary.converged} of {summary.valid} solved frames converged: the "
            "angles of the others are the solver's best effort (check the alignment, the "
            "models and the timestamps)"
        )
    if args.format in EXPORT_FORMATS:
        what = write_export(
            args.format, out_path, pipeline.hand, cols, inputs=[rec_path], passthrough=user
        )
    else:
        clash = [name for name in user if name in cols]
        if clash:
            raise CoupledIKError(f"{rec_path}: user column {clash[0]!r} is an output column")
        adaptive.write_solved(out_path, {**cols, **user}, summary.estimator, inputs=[rec_path])
        what = common.solver_text(pipeline.solver, rec.frame_rate)
    backend = pipeline.backend_for()
    if backend == "batched" or pipeline.solver.name == "coupled":  # PlaCo's problem: who ran
        what += f"; {backend} backend"
    print(f"{rec_path} -> {out_path} ({what})")
    print("  " + summary.format().replace("\n", "\n  "))
    for text in warnings:
        print(f"  warning: {text}")
    sys.stdout.flush()
    return len(warnings)
