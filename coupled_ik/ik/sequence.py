"""The one frame loop: warm starts, invalid frames (gaps) and the frame rate, per frame.

Every sequence of frames is solved through a :class:`FrameLoop`: the solver's own
``solve_sequence`` and ``solve_trajectory``, the pipeline's batch and live paths, and the
comparison's runner. The loop keeps what changes from frame to frame and hands it to each
solve as a :class:`FrameContext`; solvers are configured once, when they are built, and never
told anything between frames.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from typing import TYPE_CHECKING, TypeVar

import numpy as np

from coupled_ik.errors import CoupledIKError

if TYPE_CHECKING:
    from coupled_ik.ik.base import Solution, Solver
    from coupled_ik.models.hand import HandModel

T = TypeVar("T")

PROGRESS_EVERY = 64
"""Frames between two progress callbacks of :meth:`FrameLoop.indices`."""


@dataclasses.dataclass(frozen=True)
class FrameContext:
    """What a solve needs to know of the frames before it.

    Attributes:
        q0: the warm start (rad, ``hand.joint_names`` order; the last valid frame's solution
            or a prediction from it), None for a cold start.
        span: frame intervals from ``q0``'s frame to this one: 1 for consecutive frames,
            ``k + 1`` after ``k`` invalid frames (a temporal prior widens across them).
        rate_hz: the data's frame rate (Hz), None where unknown.
    """

    q0: np.ndarray | None = None
    span: int = 1
    rate_hz: float | None = None


COLD = FrameContext()
"""A cold start: no warm start, nothing before the frame."""


class WarmStart:
    """Warm starts for consecutive frames: the last solution, or a constant-velocity guess.

    Args:
        hand: the hand model (for its limits).
        q0: the first guess, or None for a cold start.
        predict: guess ``2 q[k-1] - q[k-2]`` (clipped to the limits) instead of ``q[k-1]``:
            fewer steps on smooth noise-free motion, but on noisy glove data it extrapolates
            the noise and can carry the thumb across to its other IK branch, so it is off by
            default. A gap (invalid frame) resets the velocity.
    """

    def __init__(self, hand: HandModel, q0=None, predict: bool = False):
        self.hand = hand
        self.predict = predict
        self.prev = None if q0 is None else hand.vector(q0)
        self.before = None
        self.span = 1
        """Frame intervals from the last solution to the next frame: 1, or ``k + 1`` after
        ``k`` invalid frames (:attr:`FrameContext.span`)."""

    def guess(self) -> np.ndarray | None:
        if self.predict and self.prev is not None and self.before is not None:
            return self.hand.clip(2.0 * self.prev - self.before)
        return self.prev

    def update(self, q: np.ndarray) -> None:
        self.before, self.prev = self.prev, q
        self.span = 1

    def gap(self) -> None:
        self.before = None
        if self.prev is not None:  # (before any solution there is no prior to widen)
            self.span += 1

    def reset(self) -> None:
        self.prev = self.before = None
        self.span = 1


class FrameLoop:
    """A sequence of frames being solved: what each frame's solve is told, and its counts.

    Args:
        hand: the hand model.
        q0: warm start of the first frame, or None for a cold start.
        predict: constant-velocity warm starts (:class:`WarmStart`).
        rate_hz: the data's frame rate (Hz), None where unknown.

    Use: per frame either :meth:`gap` (an invalid frame) or :meth:`solve` (or
    :meth:`context`, then :meth:`solved` with the solution's joint angles).
    """

    def __init__(
        self,
        hand: HandModel,
        q0=None,
        predict: bool = False,
        rate_hz: float | None = None,
    ):
        self.warm = WarmStart(hand, q0, predict)
        self.rate_hz = None if rate_hz is None else float(rate_hz)
        self.solved_frames = 0
        self.invalid_frames = 0

    def context(self) -> FrameContext:
        """What the next frame's solve is told: the warm start, its span, the rate."""
        return FrameContext(self.warm.guess(), self.warm.span, self.rate_hz)

    def solved(self, q: np.ndarray) -> None:
        """The frame is solved at ``q`` (rad): the next frame's warm start."""
        self.warm.update(q)
        self.solved_frames += 1

    def gap(self) -> None:
        """The frame is invalid: the warm start stays, the next prior spans one more interval."""
        self.warm.gap()
        self.invalid_frames += 1

    def reset(self) -> None:
        """Forget the past frames: the next frame starts cold."""
        self.warm.reset()

    def solve(self, solve: Callable[..., T], *args) -> T:
        """``solve(*args, context)`` for the next frame; its result's ``q_array`` is the next
        warm start."""
        result = solve(*args, self.context())
        self.solved(result.q_array)
        return result

    def sequence(
        self, frames: Iterable[T | None], solve: Callable[..., object]
    ) -> Iterator[object | None]:
        """``solve(frame, context)`` for each frame, lazily; None (an invalid frame) yields
        None."""
        for frame in frames:
            if frame is None:
                self.gap()
                yield None
            else:
                yield self.solve(solve, frame)

    def indices(
        self, valid: Sequence[bool] | np.ndarray, progress: Callable[[int], object] | None = None
    ) -> Iterator[int]:
        """The indices of the valid frames, in order; the invalid ones are counted as gaps.
        The caller solves each frame it gets (:meth:`context` ... :meth:`solved`) before it
        asks for the next. ``progress`` is called now and then with the frames done since."""
        pending = 0
        for i, ok in enumerate(valid.tolist() if isinstance(valid, np.ndarray) else valid):
            if ok:
                yield i
            else:
                self.gap()
            pending += 1
            if progress is not None and pending >= PROGRESS_EVERY:
                progress(pending)
                pending = 0
        if progress is not None and pending:
            progress(pending)


def solve_sequence(
    solver: Solver,
    frames: Iterable[Mapping[str, np.ndarray] | None],
    q0: Mapping[str, float] | np.ndarray | None = None,
    predict: bool = False,
    rate_hz: float | None = None,
    *,
    backend: str = "placo",
) -> Iterator[Solution | None]:
    """A stream of frames solved by ``solver`` with ``backend``, one result per frame.

    ``"placo"``: ``solver.solve_sequence`` (lazy, frame by frame). ``"batched"``: the frames
    are taken all at once and solved by the batched backend on ``solver``'s estimator
    (:func:`~coupled_ik.ik.batched.batch_backend`: a CoupledSolver, the same answers to the
    bound of ``benchmarks/results/batched.md``); each :class:`~coupled_ik.ik.base.Solution`
    carries the same fields, its ``solve_time`` the batch's wall time per solved frame (s).

    Args:
        solver: the solver whose problem is solved.
        frames: fingertip targets ``{digit: T_palm_tip}`` per frame, None for an invalid
            frame (it yields None; the batched backend needs the same digits on every frame).
        q0, predict, rate_hz: as :meth:`~coupled_ik.ik.base.Solver.solve_sequence`
            (``predict`` is refused by the batched backend).
        backend: ``"placo"``, ``"batched"`` or ``"auto"`` (batched where it solves
            ``solver``'s problem exactly and ``predict`` is off, else placo).

    Raises:
        CoupledIKError: an unknown backend, a solver or setting the backend cannot batch,
            or frames whose digits differ.
    """
    from coupled_ik.ik.batched import batch_backend  # lazy: ik.batched imports this module

    batched = batch_backend(solver, "placo" if backend == "auto" and predict else backend)
    if batched is solver:
        return solver.solve_sequence(frames, q0, predict, rate_hz)
    frames = list(frames)
    solved = [i for i, f in enumerate(frames) if f is not None]
    if not solved:
        return iter([None] * len(frames))
    digits = list(frames[solved[0]])
    if any(sorted(frames[i]) != sorted(digits) for i in solved):
        raise CoupledIKError(
            f"solve_sequence: the {backend} backend needs the same digits on every frame"
        )
    eye = np.eye(4)
    targets = {d: np.stack([eye if f is None else f[d] for f in frames]) for d in digits}
    valid = np.array([f is not None for f in frames])
    t0 = time.perf_counter()
    traj = batched.solve_trajectory(targets, valid, q0=q0, predict=predict, rate_hz=rate_hz)
    per_frame = (time.perf_counter() - t0) / len(solved)
    out: list[Solution | None] = [None] * len(frames)
    for i in solved:
        out[i] = _solution_of(batched, traj, i, digits, per_frame)
    return iter(out)


def _solution_of(solver, traj, i: int, digits: list[str], solve_time: float) -> Solution:
    """Frame ``i`` of a trajectory as the :class:`Solution` a frame-by-frame solve gives."""
    from coupled_ik.ik.base import Solution  # lazy: ik.base imports this module

    hand, q = solver.hand, traj.q[i].copy()
    near = (q <= hand.lower + 1e-6) | (q >= hand.upper - 1e-6)
    return Solution(
        q_array=q,
        joint_names=traj.joint_names,
        converged=bool(traj.converged[i]),
        iterations=int(traj.iterations[i]),
        tip_position_error={d: float(traj.tip_position_error[d][i]) for d in digits},
        tip_orientation_error={d: float(traj.tip_orientation_error[d][i]) for d in digits},
        coupling_residual=solver._coupling_residuals(q),
        at_limits=tuple(hand.joint_names[j] for j in np.flatnonzero(near)),
        solve_time=solve_time,
    )
