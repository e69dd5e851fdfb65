"""BatchedSolver: the Estimator's MAP problem solved for many frames at once with numpy.

The same problem and the same iteration as :class:`~coupled_ik.ik.coupled.CoupledSolver`
(PlaCo), written as array operations over (frame, digit) problems instead of a PlaCo call per
digit per step. Per digit and Gauss-Newton step, exactly PlaCo's QP
(``placo/kinematics/*_task.cpp``, ``problem.cpp``)::

    min_dq  w_p |J_p dq - (p* - p)|^2                       position (Huber: IRLS weight)
          + sum_axis w_axis (R*^T J_w dq - R*^T log3(R* R^T))_axis^2    orientation, target axes
          + w_c (dq_dip - r dq_pip + e)^2                    coupling (robust: IRLS weight)
          + w_j |dq - (q_j - q)|^2 + 1e-8 |dq|^2              prior (motion or rest), PlaCo's reg.
    s.t.    q_min - q <= dq <= q_max - q                      (:func:`~.batched_qp.box_qp`)

with the fingertip poses and Jacobians in closed form (:mod:`~.batched_kinematics`). The
stopping rule is PlaCo's: a digit stops once its largest joint step is below the tolerance;
a frame has converged when every digit stopped within the cap (``max_iterations`` warm,
twice that cold, the cold seed the closed form); a thumb left on its mirrored branch is
re-solved from the closed form and the better kept (:data:`~.backend.BRANCH_MARGIN`).

The temporal prior couples consecutive frames, so the numpy path cuts a recording into chunks
of :attr:`BatchedSolver.chunk_frames` frames, each but the first preceded by a lead-in of
:data:`LEAD_IN` frames solved from a cold start and thrown away (as ``--jobs`` splits a
recording); the chunks advance in lockstep, one frame each per step, all their digits solved as
one batch. The compiled kernel (:mod:`~coupled_ik.ik.batched_kernel`, numba) runs the same
arithmetic one problem at a time and the recording as one stream, the PlaCo path's order.
Agreement with PlaCo and speed: ``benchmarks/results/batched.md``.
"""

from __future__ import annotations

import dataclasses
import importlib.util
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from coupled_ik import naming
from coupled_ik.errors import CoupledIKError
from coupled_ik.ik import batched_warm
from coupled_ik.ik.backend import BRANCH_MARGIN, EstimatorSolver, mirror_joints
from coupled_ik.ik.base import Solution, Targets, Trajectory, frame_count, tip_errors
from coupled_ik.ik.batched_kinematics import DigitChains, forward
from coupled_ik.ik.batched_numpy import NumpyLockstep
from coupled_ik.ik.coupled import DEFAULT_TOLERANCE, CoupledSolver
from coupled_ik.ik.coupling import Coupling
from coupled_ik.ik.estimator import UNSET, Estimator
from coupled_ik.ik.sequence import FrameContext
from coupled_ik.models.hand import HandModel
from coupled_ik.naming import DIGITS

DEFAULT_CHUNK_FRAMES = 1000
"""Frames per chunk of a recording (each with a lead-in): the lockstep's width is the number of
chunks; shorter chunks are more lanes per step and more lead-in frames."""

LEAD_IN = 200
"""Frames a chunk but the first solves before its start, cold-started, thrown away: the
pipeline's ``CHUNK_LEAD_IN`` (the temporal prior makes a frame depend on those before it)."""

COLD_BLOCK = 20000
"""Frames solved at once in a cold solve of independent frames (bounds the memory)."""

_ESTIMATOR_FIELDS = (
    "coupling",
    "sigma_position_mm",
    "position_huber",
    "sigma_orientation_deg",
    "sigma_yaw_deg",
    "sigma_roll_deg",
    "sigma_motion_deg",
    "motion_gap_exponent",
    "frame_rate_hz",
    "regularization",
)
_COUPLING_FIELDS = ("ratio", "sigma_deg", "robust", "scale")


def unsupported(estimator: Estimator) -> str | None:
    """What of ``estimator`` the batched backend does not solve, or None: a field it does not
    know (set away from its default) or a coupling it cannot read."""
    for f in dataclasses.fields(estimator):
        if f.name not in _ESTIMATOR_FIELDS and getattr(estimator, f.name) != f.default:
            return f"the estimator setting {f.name}={getattr(estimator, f.name)!r}"
    c = estimator.coupling
    if c is not None:
        if type(c) is not Coupling:
            return f"a coupling of type {type(c).__name__}"
        for f in dataclasses.fields(c):
            if f.name not in _COUPLING_FIELDS and getattr(c, f.name) != f.default:
                return f"the coupling setting {f.name}={getattr(c, f.name)!r}"
        if c.robust not in (None, "cauchy", "huber"):
            return f"the robust coupling {c.robust!r}"
    return None


class BatchedSolver(NumpyLockstep, EstimatorSolver):
    """The Estimator's MAP problem on many frames at once, PlaCo's iteration in numpy.

    Args:
        hand: the hand model; one generated from a profile (the cold seed is the closed form).
        coupling: the PIP-DIP coupling, or None to turn it off; not given: the estimator's.
        chunk_frames: frames per chunk of a recording; None: the whole recording in one with
            the compiled kernel (it gains nothing from chunks: each is solved in order), else
            :data:`DEFAULT_CHUNK_FRAMES` (the numpy lockstep's width is the chunks).
        lead_in: frames solved before a chunk, cold-started and thrown away (:data:`LEAD_IN`).
        kernel: ``"numba"`` (the compiled kernel, :mod:`~.batched_kernel`; the ``fast``
            extra), ``"numpy"`` (the lockstep over lanes, the reference) or ``"auto"``
            (numba where installed).
        **kwargs: as :class:`~coupled_ik.ik.backend.EstimatorSolver` (``estimator``,
            ``max_iterations``, ``tolerance``, ``reach_tolerance_mm``, Estimator fields).

    Raises:
        CoupledIKError: an estimator feature it does not solve, or a hand without a profile.
    """

    name = "batched"
    default_tolerance = DEFAULT_TOLERANCE

    def __init__(
        self,
        hand: HandModel,
        coupling: Coupling | None = UNSET,
        *,
        chunk_frames: int | None = None,
        lead_in: int = LEAD_IN,
        kernel: str = "auto",
        **kwargs: Any,
    ):
        super().__init__(hand, coupling, **kwargs)
        problem = unsupported(self.estimator)
        if problem is not None:
            raise CoupledIKError(f"BatchedSolver does not support {problem}; use the placo backend")
        if self._analytic is None:
            raise CoupledIKError(
                "BatchedSolver needs a hand generated from a profile (its cold seed is the "
                "closed form); use the placo backend for a foreign URDF"
            )
        bad = isinstance(chunk_frames, bool) or not isinstance(chunk_frames, int | None)
        if bad or (chunk_frames is not None and chunk_frames < 1):
            raise CoupledIKError(f"BatchedSolver: chunk_frames must be >= 1, got {chunk_frames!r}")
        self.lead_in = int(lead_in)
        if kernel not in ("auto", "numba", "numpy"):
            raise CoupledIKError(
                f"BatchedSolver: kernel must be auto, numba or numpy, got {kernel!r}"
            )
        numba = _compiled_kernel()
        if kernel == "numba" and not numba:
            raise CoupledIKError(
                "BatchedSolver: kernel='numba' needs numba (pip install 'coupled-ik[fast]')"
            )
        self.kernel = "numba" if kernel == "auto" and numba else kernel
        self.kernel = "numpy" if self.kernel == "auto" else self.kernel
        if chunk_frames is None:
            chunk_frames = 2**62 if self.kernel == "numba" else DEFAULT_CHUNK_FRAMES
        self.chunk_frames = chunk_frames
        self.chains = DigitChains(hand)
        w = self.w_axis  # flexion, yaw, roll -> the fingertip's local x, y, z
        self._w_local = np.array([(w[1], w[0], w[2]) if d == "thumb" else w for d in DIGITS])
        self._gear = np.zeros((5, 4))  # per digit: dq . gear = d(q_dip - r q_pip)
        self._gear_w = np.zeros(5)
        self._gear_knee = np.ones(5)
        self._robust = None if self.coupling is None else self.coupling.robust
        if self.coupling is not None:
            for f, r in self.coupling.ratios().items():
                k = DIGITS.index(f)
                self._gear[k, 2:] = (-r, 1.0)
                self._gear_w[k] = _finger_value(self.coupling, "weight", f)
                self._gear_knee[k] = _finger_value(self.coupling, "knee", f)
        self._mirror = {DIGITS.index(d): i for d, i in mirror_joints(hand).items()}
        self._seed_digits = self._seed[self.chains.index]  # (5, 4) bent seed per digit

    @property
    def releases_gil(self) -> bool:
        """Whether :meth:`solve_trajectory` runs mostly without the GIL (the compiled kernel):
        the pipeline then solves a recording's chunks in threads, not worker processes."""
        return self.kernel == "numba"

    # -- the lockstep iteration ------------------------------------------------------------
    def _motion(self, spans: np.ndarray, rate_hz: float | None) -> np.ndarray:
        """The temporal prior's weight per span (NaN where there is none)."""
        out = np.empty(len(spans))
        for s in np.unique(spans):
            w = self.motion_weight(FrameContext(None, int(s), rate_hz))
            out[spans == s] = np.nan if w is None else w
        return out

    def solve_frame(self, targets: Targets, context: FrameContext) -> Solution:
        t0 = time.perf_counter()
        targets = self._check_targets(targets)
        wanted = np.tile(np.eye(4), (1, 5, 1, 1))
        on = np.array([d in targets for d in DIGITS])
        for d, T in targets.items():
            wanted[0, DIGITS.index(d)] = T
        warm = context.q0 is not None
        q_prev = self.hand.clip(self.hand.vector(context.q0))[None] if warm else np.zeros((1, 20))
        motion = self._motion(np.array([context.span]), context.rate_hz) if warm else [np.nan]
        p, R = self._lanes(wanted, on)
        q, steps, done = self._frame_step(p, R, on, q_prev, np.array([warm]), np.asarray(motion))
        qvec = q[0]
        reached = self.hand.fingertip_frames(qvec)
        pos, rot = {}, {}
        for d, T in targets.items():
            e_p, e_r = tip_errors(reached[d], np.asarray(T, dtype=float))
            pos[d], rot[d] = float(e_p), float(e_r)
        lim = self.hand.joint_names
        near = (qvec <= self.hand.lower + 1e-6) | (qvec >= self.hand.upper - 1e-6)
        quality = (pos, rot, tuple(lim[i] for i in np.flatnonzero(near)))
        coupling = self._coupling_residuals(qvec)
        return self._solution(qvec, bool(done[0]), int(steps[0]), quality, t0, coupling)

    def _solve_arrays(self, targets, valid, q0, predict, progress, rate_hz) -> Trajectory:
        """:meth:`~coupled_ik.ik.base.Solver.solve_trajectory` (``predict`` is refused): a
        recording's frames, each warm-started from the previous solution, in chunks advanced
        in lockstep (module docstring)."""
        if predict:
            raise CoupledIKError(
                "BatchedSolver does not support predicted warm starts (predict=True); "
                "use the placo backend"
            )
        wanted, on, valid, digits = self._checked_arrays(targets, valid)
        n = len(valid)
        q_start = None if q0 is None else self.hand.clip(self.hand.vector(q0))
        starts = list(range(0, n, self.chunk_frames))
        chunks = [(max(0, s - self.lead_in), s, min(n, s + self.chunk_frames)) for s in starts]
        if self.kernel == "numba":
            q, steps, done = self._compiled(wanted, on, valid, chunks, q_start, rate_hz)
            return self._trajectory(q, steps, done, valid, wanted, digits)
        q = np.full((n, len(self.hand.joint_names)), np.nan)
        steps = np.zeros(n, dtype=np.int32)
        done = np.zeros(n, dtype=bool)
        c = len(chunks)
        first = np.array([a for a, _, _ in chunks])
        begin = np.array([s for _, s, _ in chunks])
        end = np.array([e for _, _, e in chunks])
        q_prev = np.zeros((c, len(self.hand.joint_names)))
        warm = np.zeros(c, dtype=bool)
        if q_start is not None:  # every chunk whose lead-in starts at the first frame
            q_prev[first == 0], warm[first == 0] = q_start, True
        span = np.ones(c, dtype=int)
        p_all, R_all = self._lanes(wanted, on)
        reported = 0
        for t in range(int((end - first).max(initial=0))):
            i = first + t
            live = np.flatnonzero((i < end) & valid[np.minimum(i, n - 1)])
            gap = np.flatnonzero((i < end) & ~valid[np.minimum(i, n - 1)])
            span[gap[warm[gap]]] += 1
            if live.size:
                fi = i[live]
                motion = self._motion(span[live], rate_hz)
                ql, sl, dl = self._frame_step(
                    p_all[fi], R_all[fi], on, q_prev[live], warm[live], motion
                )
                q_prev[live], warm[live], span[live] = ql, True, 1
                keep = fi >= begin[live]
                q[fi[keep]], steps[fi[keep]], done[fi[keep]] = ql[keep], sl[keep], dl[keep]
            if progress is not None:
                now = int(np.minimum(np.maximum(i + 1 - begin, 0), end - begin).sum())
                if now - reported >= 1024:
                    progress(now - reported)
                    reported = now
        if progress is not None and n > reported:
            progress(n - reported)
        return self._trajectory(q, steps, done, valid, wanted, digits)

    def solve_cold(
        self, targets: Mapping[str, np.ndarray], valid: np.ndarray | None = None
    ) -> Trajectory:
        """Every frame from a cold start (no warm start, no temporal prior): independent
        problems, solved :data:`COLD_BLOCK` frames at a time."""
        wanted, on, valid, digits = self._checked_arrays(targets, valid)
        n = len(valid)
        q = np.full((n, len(self.hand.joint_names)), np.nan)
        steps = np.zeros(n, dtype=np.int32)
        done = np.zeros(n, dtype=bool)
        frames = np.flatnonzero(valid)
        if self.kernel == "numba":
            chunks = [(int(i), int(i), int(i) + 1) for i in frames]
            q, steps, done = self._compiled(wanted, on, valid, chunks, None, None)
            return self._trajectory(q, steps, done, valid, wanted, digits)
        p_all, R_all = self._lanes(wanted, on)
        for s in range(0, len(frames), COLD_BLOCK):
            fi = frames[s : s + COLD_BLOCK]
            f = len(fi)
            nan = np.full(f, np.nan)
            q[fi], steps[fi], done[fi] = self._frame_step(
                p_all[fi], R_all[fi], on, np.zeros((f, 20)), np.zeros(f, dtype=bool), nan
            )
        return self._trajectory(q, steps, done, valid, wanted, digits)

    def _compiled(self, wanted, on, valid, chunks, q_start, rate_hz):
        """:meth:`solve_trajectory`'s chunks through the compiled kernel
        (:func:`~.batched_kernel.run_chunks`): its seeds and prior weights prepared here."""
        from coupled_ik.ik import batched_kernel  # numba: loaded where a kernel runs

        batched_warm.ensure_ready()  # compiled or loaded once, under the cache's file lock
        n, nj = len(valid), len(self.hand.joint_names)
        if n == 0:
            return np.zeros((0, nj)), np.zeros(0, dtype=np.int32), np.zeros(0, dtype=bool)
        first, begin, end = (np.array([ch[k] for ch in chunks], dtype=np.int64) for k in range(3))
        warm = (first == 0) & (q_start is not None)
        # the targets as views of ``wanted`` (identity for the digits not targeted: _lanes'
        # numbers without its copies)
        p_all, R_all = wanted[..., :3, 3], wanted[..., :3, :3]
        # the cold seeds: the closed form at each cold chunk's first valid frame
        cum = np.concatenate([[0], np.cumsum(valid)])
        has = cum[end] > cum[first]
        ranks = np.minimum(cum[first], max(int(valid.sum()) - 1, 0))
        first_valid = np.flatnonzero(valid)[ranks] if valid.any() else first
        cold = np.flatnonzero(~warm & has)
        seeds = np.zeros((len(chunks), 5, 4))
        if cold.size:
            fi = first_valid[cold]
            lanes = self._frame_lanes(p_all[fi], R_all[fi], on)
            seeds[cold] = self._closed_form(lanes).reshape(-1, 5, 4)
        mirror_digit, mirror_joint = -1, 0
        mirror_seeds = np.zeros((n, 4))
        if self._mirror and valid.any():
            ((mirror_digit, j),) = self._mirror.items()
            mirror_joint = int(np.flatnonzero(self.chains.index[mirror_digit] == j)[0])
            if on[mirror_digit]:
                fi = np.flatnonzero(valid)
                T = wanted[fi, mirror_digit]
                mirror_seeds[fi] = self._analytic.solve_digit(DIGITS[mirror_digit], T)[0]
        gaps = np.diff(np.flatnonzero(np.concatenate([[True], valid, [True]])))
        spans = np.arange(int(gaps.max(initial=1)) + 2)
        span_w = self._motion(np.maximum(spans, 1), rate_hz)
        q = np.full((n, nj), np.nan)
        steps = np.zeros(n, dtype=np.int32)
        done = np.zeros(n, dtype=bool)
        ch = self.chains
        batched_kernel.run_chunks(
            ch.placements, ch.axes, ch.lower, ch.upper, self._w_local, self._gear,
            self._gear_w, self._gear_knee, ch.index, batched_kernel.ROBUST_CODES[self._robust],
            self.w_position, -1.0 if self._pos_knee is None else self._pos_knee, self.w_rest,
            self.tolerance, self.max_iterations, mirror_digit, mirror_joint, BRANCH_MARGIN,
            p_all, R_all, on, valid, first, begin, end,
            np.zeros(nj) if q_start is None else q_start, warm, seeds, mirror_seeds, span_w,
            q, steps, done,
        )  # fmt: skip
        return q, steps, done

    def _checked_arrays(self, targets, valid):
        """The targets (N, 5, 4, 4) (identity for digits not targeted), the targeted mask
        (5,), the valid frames (N,) and the targets' digits, checked."""
        digits = list(targets)
        naming.check_digits(digits, "digit in targets")
        n = frame_count(targets)
        valid = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
        if valid.shape != (n,):
            raise CoupledIKError(f"solve_trajectory: valid must have shape ({n},)")
        wanted = _one_block(targets, n)
        if wanted is None:
            wanted = np.empty((n, 5, 4, 4))
            for k, d in enumerate(DIGITS):  # identity for the digits not targeted
                if d not in digits:
                    wanted[:, k] = np.eye(4)
            for d in digits:
                T = np.asarray(targets[d], dtype=float)
                if T.shape != (n, 4, 4):
                    raise CoupledIKError(
                        f"targets[{d!r}]: expected shape ({n}, 4, 4), got {T.shape}"
                    )
                wanted[:, DIGITS.index(d)] = T
        finite = np.isfinite(wanted).all(axis=(1, 2, 3))
        if (valid & ~finite).any():
            i = int(np.flatnonzero(valid & ~finite)[0])
            raise CoupledIKError(f"targets of frame {i} are not finite")
        on = np.array([d in digits for d in DIGITS])
        return wanted, on, valid, digits

    def _trajectory(self, q, steps, done, valid, wanted, digits) -> Trajectory:
        """The :class:`Trajectory` of solved frames: the fingertip errors from the FK of
        all solved frames at once, converged where the iteration stopped within the cap and
        every fingertip is within the reach tolerance."""
        n = len(valid)
        out = Trajectory.empty(n, self.hand.joint_names, digits)
        out.q, out.iterations = q, np.where(valid, steps, 0).astype(np.int32)
        frames = np.flatnonzero(valid)
        worst = np.zeros(n)
        ch = self.chains
        if self.kernel == "numba":
            from coupled_ik.ik import batched_kernel  # numba: loaded where a kernel runs

            batched_warm.ensure_ready()
            pos, rot = np.full((n, len(digits)), np.nan), np.full((n, len(digits)), np.nan)
            ks = np.array([DIGITS.index(d) for d in digits], dtype=np.int64)
            batched_kernel.tip_errors(
                ch.placements, ch.axes, ch.index, q, wanted, frames, ks, pos, rot
            )
            for c, d in enumerate(digits):
                out.tip_position_error[d], out.tip_orientation_error[d] = pos[:, c], rot[:, c]
            worst[frames] = pos[frames].max(axis=1, initial=0.0)
            digits = []  # done
        for d in digits:
            k = DIGITS.index(d)
            qd = q[frames][:, ch.index[k]]
            p, R, _, _ = forward(
                np.broadcast_to(ch.placements[k], (len(frames), 5, 4, 4)),
                np.broadcast_to(ch.axes[k], (len(frames), 4, 3)),
                qd,
                jacobian=False,
            )
            reached = np.zeros((len(frames), 4, 4))
            reached[:, :3, :3], reached[:, :3, 3], reached[:, 3, 3] = R, p, 1.0
            pos, rot = tip_errors(reached, wanted[frames, k])
            out.tip_position_error[d][frames] = pos
            out.tip_orientation_error[d][frames] = rot
            worst[frames] = np.maximum(worst[frames], pos)
        out.converged = done & valid & (worst <= self.reach_tolerance)
        return out


def _one_block(targets: Mapping[str, Any], n: int) -> np.ndarray | None:
    """The (N, 5, 4, 4) float array whose digit slices (in :data:`DIGITS` order) the targets
    of every digit are (as the pipeline gives a recording's targets), or None; the solver
    reads such a block as it is, without a copy."""
    if sorted(targets) != sorted(DIGITS):
        return None
    block = getattr(targets[DIGITS[0]], "base", None)
    if not isinstance(block, np.ndarray) or block.shape != (n, 5, 4, 4):
        return None
    if block.dtype != np.float64 or not block.flags.c_contiguous:
        return None
    for k, d in enumerate(DIGITS):
        T, want = targets[d], block[:, k]
        if not isinstance(T, np.ndarray) or T.base is not block or T.strides != want.strides:
            return None
        if T.shape != want.shape or T.ctypes.data != want.ctypes.data:
            return None
    return block


def _finger_value(coupling: Coupling, what: str, finger: str) -> float:
    """A finger's coupling weight (1/rad^2) or knee (rad), per finger where the coupling has
    one per finger."""
    per_finger = getattr(coupling, f"{what}_of", None)
    return float(per_finger(finger)) if per_finger is not None else float(getattr(coupling, what))


BACKENDS = ("auto", "placo", "batched")
"""The backends of an offline solve (``coupled-ik solve --backend``, ``Pipeline(backend=)``):
``auto`` (batched where it solves the same problem, else the solver as given), ``placo``
(the solver as given) or ``batched`` (this module's :class:`BatchedSolver` on its estimator)."""


def _compiled_kernel() -> bool:
    """Whether numba is installed (the batched backend then runs its compiled kernel)."""
    return importlib.util.find_spec("numba") is not None


def batch_problem(solver: Any) -> str | None:
    """Why the batched backend cannot solve ``solver``'s problem, or None: a solver
    other than :class:`~coupled_ik.ik.coupled.CoupledSolver`, an estimator feature
    :class:`BatchedSolver` does not solve (:func:`unsupported`), or a hand without a profile
    (its cold seed is the closed form)."""
    if type(solver) is not CoupledSolver:
        return f"the batched backend solves the coupled solver's estimator, not {solver.name!r}"
    problem = unsupported(solver.estimator)
    if problem is not None:
        return f"BatchedSolver does not support {problem}; use the placo backend"
    if solver.hand.profile is None:
        return (
            "BatchedSolver needs a hand generated from a profile (its cold seed is the "
            "closed form); use the placo backend for a foreign URDF"
        )
    return None


def batch_backend(solver: Any, backend: str = "auto") -> Any:
    """The solver that solves whole recordings for ``solver`` with ``backend``.

    ``"placo"``: ``solver`` itself. ``"batched"``: a :class:`BatchedSolver` on the same hand
    with ``solver``'s estimator, iteration cap, tolerance and reach tolerance; ``solver``
    must be a :class:`~coupled_ik.ik.coupled.CoupledSolver` (the other solvers have no
    estimator to batch). ``"auto"``: batched where :func:`batch_problem` finds nothing in the
    way (the same answers, ``benchmarks/results/batched.md``) and the compiled kernel can run
    (numba, the ``fast`` extra; the numpy lockstep is slower than PlaCo's loop), else
    ``solver`` itself: never a different problem.

    Raises:
        CoupledIKError: an unknown backend; with ``"batched"``, a solver it cannot batch or
            an estimator feature :class:`BatchedSolver` does not support.
    """
    if backend not in BACKENDS:
        raise CoupledIKError(f"unknown backend {backend!r}; valid: {', '.join(BACKENDS)}")
    if backend == "placo":
        return solver
    problem = batch_problem(solver)
    if backend == "auto" and (problem is not None or not _compiled_kernel()):
        return solver
    if problem is not None:
        raise CoupledIKError(problem)
    return BatchedSolver(
        solver.hand,
        estimator=solver.estimator,
        max_iterations=solver.max_iterations,
        tolerance=solver.tolerance,
        reach_tolerance_mm=solver.reach_tolerance * 1e3,
    )
