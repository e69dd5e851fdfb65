"""Recording or stream -> sensor calibration -> glove FK -> alignment -> IK -> hand angles.

:class:`Pipeline` holds the models and the solver; :meth:`Pipeline.solve_recording` runs a whole
recording (warm-starting each frame from the previous one) and returns the output columns and a
:class:`Summary`. Bad frames (NaN readings, raw values outside the sensor calibration, glove
angles outside the glove's joint limits) are marked ``valid = 0`` with NaN joint angles and
counted; they never abort the batch unless the policy says so.
"""

from __future__ import annotations

import os
import time
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING

import numpy as np
from tqdm import tqdm

from coupled_ik import naming
from coupled_ik.errors import CoupledIKError, RecordingError
from coupled_ik.ik.base import Solution, Solver, Trajectory
from coupled_ik.ik.batched import batch_backend
from coupled_ik.ik.sequence import FrameContext
from coupled_ik.io.recordings import Recording
from coupled_ik.io.schema import solved_columns, true_column
from coupled_ik.models.glove import default_alignment
from coupled_ik.models.hand import HandModel
from coupled_ik.naming import DIGITS
from coupled_ik.pipeline import parallel
from coupled_ik.pipeline.stream import FrameStream
from coupled_ik.pipeline.summary import SolvedOutput, summarize
from coupled_ik.pipeline.summary import Summary as Summary  # re-exported (its old home)
from coupled_ik.readings.conversion import glove_angles
from coupled_ik.tracking.defaults import (
    TRACKING_DEFAULTS,
    TRACKING_DIGITS,
    alignment_drift,
)

if TYPE_CHECKING:
    from coupled_ik.tracking.alignment import AlignmentTracker

INVALID_POLICIES = ("flag", "fail")

MIN_FRAMES_PER_JOB = 2000
"""Fewest valid frames per worker process of :meth:`Pipeline.solve_recording`: below it the
process start and the cold start of a chunk cost more than they save."""

CHUNK_LEAD_IN = 200
"""Frames before a chunk's start that a worker solves first, and throws away, when a recording
is split over processes (``jobs`` > 1): the chunk then starts warm from where the stream would
be (the solver's temporal prior makes a stream's solution depend on the frames before it)."""


def resolve_jobs(jobs: int | None) -> int:
    """Worker processes for ``jobs``: None (or 0) means one per usable core."""
    if jobs is None or jobs == 0:
        try:
            return max(1, len(os.sched_getaffinity(0)))
        except AttributeError:  # not on Linux
            return max(1, os.cpu_count() or 1)
    if not isinstance(jobs, int) or jobs < 0:
        raise CoupledIKError(f"jobs must be a positive integer or None, got {jobs!r}")
    return jobs


def _progress_bar(n: int, label: str | None, progress: bool | None):
    """A tqdm bar over ``n`` frames (None: shown only on a terminal)."""
    return tqdm(
        total=n,
        desc=label or "solving",
        unit="frame",
        disable=None if progress is None else not progress,
        leave=False,
        mininterval=0.5,
    )


def check_backend(backend: str, tracking: bool) -> None:
    """Refuse what a backend does not support: alignment tracking runs on the placo backend
    only (it learns frame by frame from the solutions).

    Raises:
        CoupledIKError: tracking asked of another backend.
    """
    if tracking and backend not in ("placo", "auto"):
        raise CoupledIKError(
            f"the {backend} backend does not support alignment tracking (it solves frame by "
            "frame); use the placo backend"
        )


class Pipeline:
    """The estimation chain from glove readings to hand joint angles.

    Args:
        hand: the user's hand model.
        glove: the glove model (its FK gives ``T_glove_tip``).
        solver: an IK solver on ``hand``.
        T_palm_glove: pose of the glove base in the palm frame (4x4); None uses the
            glove's default alignment for the hand's side.
        sensors: a sensor calibration for recordings with raw columns, or None.
        alignment_tracker: follow a slipping glove: an
            :class:`~coupled_ik.tracking.alignment.AlignmentTracker` (started from its own
            initial alignment), True for one with :data:`TRACKING_DEFAULTS` started from
            ``T_palm_glove``, or None (the alignment stays fixed). After each solved frame the
            tracker takes the pairs (fingertip frames of the IK solution, glove fingertip
            frames) of the :attr:`tracking_digits` (default the long fingers) whose IK
            residual is small, and the next frame's targets use its current estimate. See
            ``docs/drift.md`` for what it can and cannot see.
        backend: what solves whole recordings (:meth:`solve_recording`'s batch path):
            ``"auto"`` (batched where it solves ``solver``'s problem exactly, else ``solver``),
            ``"placo"`` (``solver`` itself) or ``"batched"`` (a
            :class:`~coupled_ik.ik.batched.BatchedSolver` on ``solver``'s estimator,
            :func:`~coupled_ik.ik.batched.batch_backend`); frame by frame (streams, alignment
            tracking) ``solver`` solves. :meth:`backend_for` says which one runs.
    """

    def __init__(
        self,
        hand: HandModel,
        glove,
        solver: Solver,
        T_palm_glove=None,
        sensors=None,
        alignment_tracker=None,
        backend: str = "auto",
    ):
        if solver.hand is not hand:
            raise CoupledIKError("Pipeline: the solver must be built on the same hand model")
        self.hand = hand
        self.glove = glove
        self.solver = solver
        self.backend = backend
        self.batch_solver = batch_backend(solver, backend)
        """The solver of :meth:`solve_recording`'s batch path (:func:`batch_backend`)."""
        if T_palm_glove is None:
            T_palm_glove = default_alignment(hand.side)
        T = np.asarray(T_palm_glove, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise CoupledIKError("Pipeline: T_palm_glove must be a finite 4x4 transform")
        self.T_palm_glove = T
        self.sensors = sensors
        self._glove_limits = glove.joint_limits()
        self.alignment_tracker = alignment_tracker
        self.tracking_digits: tuple[str, ...] = TRACKING_DIGITS
        """Digits the alignment tracker learns from (all digits are still solved)."""

    def backend_for(self, tracking: bool | None = None) -> str:
        """The backend that solves a recording: ``"batched"`` or ``"placo"`` (``solver``
        itself, frame by frame or in its own loop), with alignment tracking (None: as the
        pipeline's tracker is set)."""
        if tracking is None:
            tracking = self.alignment_tracker is not None
        batched = self.batch_solver is not self.solver and not tracking
        return "batched" if batched else "placo"

    @property
    def alignment_tracker(self) -> AlignmentTracker | None:
        """The alignment tracker (None: the alignment stays fixed). Set it to an
        :class:`~coupled_ik.tracking.alignment.AlignmentTracker`, True (one with
        :data:`~coupled_ik.tracking.defaults.TRACKING_DEFAULTS` from ``T_palm_glove``) or
        None."""
        return self._tracker

    @alignment_tracker.setter
    def alignment_tracker(self, tracker: AlignmentTracker | bool | None) -> None:
        self._tracker = self._check_tracker(tracker)

    def _check_tracker(self, tracker):
        if tracker is None or tracker is False:
            return None
        from coupled_ik.tracking.alignment import AlignmentTracker  # SciPy: only when tracking

        if getattr(self.solver, "uses_readings", False):
            raise CoupledIKError(
                f"Pipeline: alignment tracking needs a solver on fingertip targets, not "
                f"{self.solver.name!r}"
            )
        if tracker is True:
            return AlignmentTracker(self.T_palm_glove, **TRACKING_DEFAULTS)
        if not isinstance(tracker, AlignmentTracker):
            raise CoupledIKError(
                "Pipeline: alignment_tracker must be an AlignmentTracker, True or None, got "
                f"{type(tracker).__name__}"
            )
        return tracker

    # -- one frame ---------------------------------------------------------------------------
    def targets(
        self, readings: Mapping[str, float] | np.ndarray, T_palm_glove: np.ndarray | None = None
    ) -> dict[str, np.ndarray]:
        """Fingertip targets ``{digit: T_palm_tip}`` from glove readings (rad), through
        ``T_palm_glove`` (default: the pipeline's fixed alignment)."""
        T_glove = self.glove.fingertip_frames(readings)
        X = self.T_palm_glove if T_palm_glove is None else T_palm_glove
        return {d: X @ T for d, T in T_glove.items()}

    def digits_in(self, names, path=None) -> tuple[str, ...]:
        """Digits whose glove joints are all among ``names``; a digit with some of its joints
        but not all raises :class:`RecordingError` naming the missing columns (and the
        recording ``path``)."""
        names = set(names)
        out = []
        for d in self.glove.digits:
            joints = [naming.glove_joint(d, k) for k in naming.glove_joint_kinds(d)]
            present = [j for j in joints if j in names]
            if present and len(present) < len(joints):
                missing = ", ".join(j for j in joints if j not in names)
                raise RecordingError(f"digit {d!r} lacks glove columns {missing}", path)
            if present:
                out.append(d)
        if not out:
            raise RecordingError("no digit has all of its glove joint columns", path)
        return tuple(out)

    def solve_frame(
        self,
        readings: Mapping[str, float],
        q0: np.ndarray | None = None,
        digits: tuple[str, ...] | None = None,
        T_palm_glove: np.ndarray | None = None,
        *,
        span: int = 1,
        rate_hz: float | None = None,
    ) -> Solution:
        """One frame: glove readings (rad) -> FK -> alignment -> IK (warm start ``q0``, the
        frame intervals ``span`` since its frame, the data's frame rate ``rate_hz``).

        ``T_palm_glove`` overrides the pipeline's alignment for this frame (e.g. a tracked
        one); :meth:`stream` does the tracking."""
        targets = self.targets(readings, T_palm_glove)
        if digits is not None:
            targets = {d: targets[d] for d in digits}
        if getattr(self.solver, "uses_readings", False):
            return self.solver.solve_readings(readings, targets, q0)
        return self.solver.solve_frame(targets, FrameContext(q0, span, rate_hz))

    def stream(
        self,
        digits: tuple[str, ...] | None = None,
        predict: bool = False,
        rate_hz: float | None = None,
    ) -> FrameStream:
        """A frame-by-frame solver for live data at ``rate_hz`` frames/s, warm-starting each
        frame."""
        return FrameStream(self, digits, predict, rate_hz)

    # -- a recording -------------------------------------------------------------------------
    def glove_angles(self, rec: Recording) -> tuple[dict[str, np.ndarray], np.ndarray, dict]:
        """Glove joint angles (rad) from a recording's angle or raw columns, checked against
        the sensor calibration and the glove's joint limits
        (:func:`coupled_ik.readings.glove_angles`).

        Returns:
            angles by glove joint, a per-frame validity mask, and invalid counts by reason.
        """
        return glove_angles(rec, self.sensors, self._glove_limits)

    def solve_recording(
        self,
        rec: Recording,
        *,
        progress: bool | None = False,
        on_invalid: str = "flag",
        label: str | None = None,
        jobs: int | None = 1,
        warm_start: np.ndarray | None = None,
    ) -> SolvedOutput:
        """Solve every frame of a recording (each warm-started from the previous solution).

        Args:
            rec: the recording.
            progress: show a progress bar (None: only on a terminal).
            on_invalid: ``"flag"`` (mark and count) or ``"fail"`` (raise on the first one).
            label: text for the progress bar.
            jobs: worker processes (None: one per core; threads where the batch solver
                runs without the GIL, the batched backend's compiled kernel: the same numbers).
                With N > 1 the recording is split
                into N contiguous chunks solved in parallel; each chunk but the first starts
                by solving the :data:`CHUNK_LEAD_IN` frames before it (cold-started, results
                thrown away) and goes on warm from there, so results agree with ``jobs=1`` up
                to the solver tolerance (unless the lead-in settles on another IK branch than
                the stream had). Chunks
                hold at least :data:`MIN_FRAMES_PER_JOB` frames; alignment tracking and
                solvers on glove readings always run in one process (they are sequential).
            warm_start: hand joint angles (rad, in ``hand.joint_names`` order) the first frame
                starts from instead of a cold start: the last solution of the frames before
                ``rec``, for a long recording solved in blocks (the batch path only).

        Returns:
            The output columns (``time``, hand joints in rad, quality columns, ground truth
            passed through) and the summary.
        """
        angles, ok, reasons = self._checked_angles(rec, on_invalid)
        digits = self.digits_in(angles, rec.path)
        if on_invalid == "fail" and not ok.all():
            first = int(np.flatnonzero(~ok)[0])
            raise RecordingError(
                f"invalid frame {first + 1} at time {rec.time[first]:.6f} s "
                f"({', '.join(reasons)}); use --on-invalid flag to mark and continue",
                rec.path,
                line=rec.line_of(first),
            )
        names = list(angles)
        mat = np.column_stack([angles[n] for n in names])
        tracker = self.alignment_tracker
        check_backend(self.backend, tracking=tracker is not None)
        drift = None
        t0 = time.perf_counter()
        with _progress_bar(len(rec), label, progress) as bar:
            if tracker is None and not getattr(self.solver, "uses_readings", False):
                # The batch path: glove FK of all frames at once, then the solver's own loop.
                traj = self._solve_batch(
                    mat, names, ok, digits, jobs, bar.update, rec.frame_rate, warm_start
                )
            else:
                traj, drift, tracked = self._solve_frames(
                    mat, names, ok, digits, bar.update, rec.frame_rate
                )
        elapsed = time.perf_counter() - t0
        cols = solved_columns(
            rec.time,
            {name: traj.q[:, j] for j, name in enumerate(self.hand.joint_names)},
            ok.astype(np.int8),
            traj.converged.astype(np.int8),
            traj.iterations,
            {d: traj.tip_position_error[d] for d in digits},
            tip_orientation={d: traj.tip_orientation_error[d] for d in digits},
            drift=drift,
            truth={joint: rec[true_column(joint)] for joint in rec.true_names},
        )
        summary = summarize(traj, ok, reasons, elapsed)
        if tracker is not None:
            summary.alignment = tracker.T_palm_glove
            summary.alignment_drift_translation, summary.alignment_drift_rotation = alignment_drift(
                tracker.T_palm_glove, tracker.T_initial
            )
            summary.alignment_updates = tracked
        return SolvedOutput(cols, summary)

    def _checked_angles(self, rec: Recording, on_invalid: str):
        if on_invalid not in INVALID_POLICIES:
            raise CoupledIKError(
                f"on_invalid must be one of {', '.join(INVALID_POLICIES)}, got {on_invalid!r}"
            )
        return self.glove_angles(rec)

    def _solve_frames(self, mat, names, ok, digits, progress, rate_hz):
        """Frame by frame through :meth:`stream` (alignment tracking, solvers on glove
        readings): the trajectory, the tracked alignment's drift per frame (None without
        tracking) and the frames the tracker used."""
        tracker = self.alignment_tracker
        if tracker is not None:
            tracker.reset()  # every recording starts from the initial alignment
        n = len(ok)
        traj = Trajectory.empty(n, self.hand.joint_names, digits)
        drift = (np.full(n, np.nan), np.full(n, np.nan)) if tracker is not None else None
        stream = self.stream(digits, rate_hz=rate_hz)
        index = {name: i for i, name in enumerate(names)}
        readings = dict.fromkeys(names, 0.0)
        for i in range(n):
            progress()
            if not ok[i]:
                stream.gap()
                continue
            row = mat[i]
            for name, j in index.items():
                readings[name] = row[j]
            traj.record(i, stream.step(readings))
            if drift is not None:
                drift[0][i], drift[1][i] = alignment_drift(tracker.T_palm_glove, tracker.T_initial)
        return traj, drift, stream.tracked

    def _chunk_targets(self, mat, names, ok, digits, start, stop):
        glove = self.glove
        Q = np.zeros((stop - start, len(glove.joint_names)))
        column = {name: i for i, name in enumerate(glove.joint_names)}
        for j, name in enumerate(names):
            Q[:, column[name]] = mat[start:stop, j]
        valid = ok[start:stop]
        Q[~valid] = 0.0  # not solved; keeps NaN out of the FK
        if sorted(digits) != sorted(DIGITS):
            T_glove = glove.fingertip_frames_batch(Q)
            return {d: self.T_palm_glove @ T_glove[d] for d in digits}, valid
        # every digit: views of one (N, 5, 4, 4) block, which the batched backend takes as it
        # is (no copies of 64 MB per 100 000 frames: fresh memory costs page faults)
        block = np.empty((stop - start, len(DIGITS), 4, 4))
        views = {d: block[:, k] for k, d in enumerate(DIGITS)}
        return glove.fingertip_frames_batch(Q, self.T_palm_glove, views), valid

    def _solve_chunk(
        self, mat, names, ok, digits, start, stop, progress, rate_hz, lead_in: int = 0, q0=None
    ) -> Trajectory:
        """Frames ``start:stop`` of a recording's glove angles. With ``lead_in``, the frames
        before ``start`` (at most that many) are solved first, cold-started, and their last
        valid solution is the chunk's warm start; else the chunk starts from ``q0`` (None:
        cold)."""
        a = max(0, start - lead_in)
        if a < start:
            targets, valid = self._chunk_targets(mat, names, ok, digits, a, start)
            if valid.any():
                lead = self.batch_solver.solve_trajectory(targets, valid, rate_hz=rate_hz)
                q0 = lead.q[np.flatnonzero(valid)[-1]]
        targets, valid = self._chunk_targets(mat, names, ok, digits, start, stop)
        return self.batch_solver.solve_trajectory(
            targets, valid, q0=q0, progress=progress, rate_hz=rate_hz
        )

    def _solve_batch(self, mat, names, ok, digits, jobs, progress, rate_hz, q0=None) -> Trajectory:
        self.glove.vector(dict.fromkeys(names, 0.0))  # unknown glove joints: the usual error
        n = len(ok)
        jobs = resolve_jobs(jobs)
        jobs = max(1, min(jobs, int(ok.sum()) // MIN_FRAMES_PER_JOB))
        if jobs == 1:
            return self._solve_chunk(mat, names, ok, digits, 0, n, progress, rate_hz, q0=q0)
        bounds = np.linspace(0, n, jobs + 1).round().astype(int)
        chunks = list(zip(bounds[:-1].tolist(), bounds[1:].tolist()))
        data = (mat, names, ok, digits)

        def chunk(start, stop, report):
            return self._solve_chunk(
                *data, start, stop, report, rate_hz, CHUNK_LEAD_IN, None if start else q0
            )

        if getattr(self.batch_solver, "releases_gil", False):
            # the compiled kernel runs without the GIL: threads share the arrays, no fork
            with ThreadPoolExecutor(jobs) as pool:
                parts = list(pool.map(lambda c: chunk(*c, progress), chunks))
        else:
            parts = parallel.map_chunks(chunk, chunks, progress)
        out = Trajectory.empty(0, self.hand.joint_names, digits)
        return Trajectory(
            q=np.concatenate([p.q for p in parts]),
            joint_names=out.joint_names,
            converged=np.concatenate([p.converged for p in parts]),
            iterations=np.concatenate([p.iterations for p in parts]),
            tip_position_error={
                d: np.concatenate([p.tip_position_error[d] for p in parts]) for d in digits
            },
            tip_orientation_error={
                d: np.concatenate([p.tip_orientation_error[d] for p in parts]) for d in digits
            },
        )
