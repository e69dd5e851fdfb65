"""Recording or stream -> sensor calibration -> glove FK -> alignment -> IK -> hand angles.

:class:`Pipeline` holds the models and the solver; :meth:`Pipeline.solve_recording` runs a whole
recording (warm-starting each frame from the previous one) and returns the output columns and a
:class:`Summary`. Bad frames (NaN readings, raw values outside the sensor calibration) are marked
``valid = 0`` with NaN joint angles and counted; they never abort the batch unless the policy
says so.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Mapping

import numpy as np

from coupled_ik.errors import CoupledIKError, RecordingError
from coupled_ik.ik.base import Solution, Solver, WarmStart
from coupled_ik.models import naming
from coupled_ik.models.hand import HandModel
from coupled_ik.models.naming import DIGITS
from coupled_ik.recordings import (
    RAW_PREFIX,
    TIME_COLUMN,
    TRUE_PREFIX,
    VALID_COLUMN,
    Recording,
    tip_error_column,
)

INVALID_POLICIES = ("flag", "fail")


def tip_orientation_column(digit: str) -> str:
    """Name of the fingertip orientation error column of a solved output, in rad."""
    return f"{digit}_tip_orientation_error"


@dataclasses.dataclass
class Summary:
    """Counts and timing of one solved recording or stream.

    Attributes:
        frames: frames read.
        valid: frames solved.
        invalid: frames flagged invalid (NaN or out-of-range readings).
        converged: solved frames whose IK converged within the reach tolerance.
        mean_tip_error: mean fingertip position error over solved frames and digits (m).
        max_tip_error: largest fingertip position error (m).
        elapsed: wall-clock seconds for the solve (I/O excluded).
        invalid_reasons: count per reason.
    """

    frames: int = 0
    valid: int = 0
    invalid: int = 0
    converged: int = 0
    mean_tip_error: float = math.nan
    max_tip_error: float = math.nan
    elapsed: float = 0.0
    invalid_reasons: dict[str, int] = dataclasses.field(default_factory=dict)

    @property
    def frames_per_second(self) -> float:
        return self.frames / self.elapsed if self.elapsed > 0 else math.inf

    def format(self) -> str:
        """A human-readable summary (millimetres, labelled)."""
        lines = [
            f"frames {self.frames}, solved {self.valid}, invalid {self.invalid}, "
            f"converged {self.converged}/{self.valid}",
            f"fingertip error: mean {self.mean_tip_error * 1e3:.2f} mm, "
            f"max {self.max_tip_error * 1e3:.2f} mm",
            f"speed: {self.frames_per_second:.0f} frames/s ({self.elapsed:.2f} s)",
        ]
        if self.invalid_reasons:
            reasons = ", ".join(f"{k}: {v}" for k, v in sorted(self.invalid_reasons.items()))
            lines.append(f"invalid frames by reason: {reasons}")
        return "\n".join(lines)


class Pipeline:
    """The estimation chain from glove readings to hand joint angles.

    Args:
        hand: the user's hand model.
        glove: the glove model (its FK gives ``T_glove_tip``).
        solver: an IK solver on ``hand``.
        T_palm_glove: pose of the glove base in the palm frame (4x4); None uses the
            glove's default alignment for the hand's side.
        sensors: a sensor calibration for recordings with raw columns, or None.
    """

    def __init__(self, hand: HandModel, glove, solver: Solver, T_palm_glove=None, sensors=None):
        if solver.hand is not hand:
            raise CoupledIKError("Pipeline: the solver must be built on the same hand model")
        self.hand = hand
        self.glove = glove
        self.solver = solver
        if T_palm_glove is None:
            from coupled_ik.models.glove import default_alignment

            T_palm_glove = default_alignment(hand.side)
        T = np.asarray(T_palm_glove, dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise CoupledIKError("Pipeline: T_palm_glove must be a finite 4x4 transform")
        self.T_palm_glove = T
        self.sensors = sensors

    # -- one frame ---------------------------------------------------------------------------
    def targets(self, readings: Mapping[str, float] | np.ndarray) -> dict[str, np.ndarray]:
        """Fingertip targets ``{digit: T_palm_tip}`` from glove readings (rad)."""
        T_glove = self.glove.fingertip_frames(readings)
        return {d: self.T_palm_glove @ T for d, T in T_glove.items()}

    def digits_in(self, names) -> tuple[str, ...]:
        """Digits whose glove joints are all among ``names``; a digit with some of its joints
        but not all raises :class:`RecordingError` naming the missing columns."""
        names = set(names)
        out = []
        for d in self.glove.digits:
            joints = [naming.glove_joint(d, k) for k in naming.glove_joint_kinds(d)]
            present = [j for j in joints if j in names]
            if present and len(present) < len(joints):
                missing = ", ".join(j for j in joints if j not in names)
                raise RecordingError(f"digit {d!r} lacks glove columns {missing}")
            if present:
                out.append(d)
        if not out:
            raise RecordingError("no digit has all of its glove joint columns")
        return tuple(out)

    def solve_frame(
        self,
        readings: Mapping[str, float],
        q0: np.ndarray | None = None,
        digits: tuple[str, ...] | None = None,
    ) -> Solution:
        """One frame: glove readings (rad) -> FK -> alignment -> IK (warm start ``q0``)."""
        targets = self.targets(readings)
        if digits is not None:
            targets = {d: targets[d] for d in digits}
        if getattr(self.solver, "uses_readings", False):
            return self.solver.solve_readings(readings, targets, q0)
        return self.solver.solve(targets, q0)

    def stream(self, digits: tuple[str, ...] | None = None, predict: bool = False) -> FrameStream:
        """A frame-by-frame solver for live data, warm-starting each frame."""
        return FrameStream(self, digits, predict)

    # -- a recording -------------------------------------------------------------------------
    def glove_angles(self, rec: Recording) -> tuple[dict[str, np.ndarray], np.ndarray, dict]:
        """Glove joint angles (rad) from a recording's angle or raw columns.

        Returns:
            angles by glove joint, a per-frame validity mask, and invalid counts by reason.
        """
        n = len(rec)
        ok = np.ones(n, dtype=bool)
        reasons: dict[str, int] = {}
        angles: dict[str, np.ndarray] = {name: rec[name] for name in rec.glove_joint_names}
        raw = {name[len(RAW_PREFIX) :]: rec[name] for name in rec.raw_names}
        if raw:
            if self.sensors is None:
                if not angles:
                    raise RecordingError(
                        "the recording has raw sensor columns only: give a sensor "
                        "calibration (--sensors FILE)",
                        rec.path,
                    )
            else:
                converted, in_range = self.sensors.apply(raw)
                out = ~np.asarray(in_range, dtype=bool)
                out &= np.all(np.isfinite(np.column_stack(list(raw.values()))), axis=1)
                if out.any():
                    reasons["raw value outside the sensor calibration"] = int(out.sum())
                ok &= ~out
                for k, v in converted.items():
                    angles.setdefault(k, v)
        if not angles:
            raise RecordingError("no glove joint columns to solve", rec.path)
        mat = np.column_stack(list(angles.values()))
        nan = ~np.all(np.isfinite(mat), axis=1)
        if nan.any():
            reasons["missing or NaN reading"] = int((nan & ok).sum())
        ok &= ~nan
        if VALID_COLUMN in rec:
            flagged = rec[VALID_COLUMN] != 1
            if (flagged & ok).any():
                reasons["marked invalid in the recording"] = int((flagged & ok).sum())
            ok &= ~flagged
        return angles, ok, reasons

    def solve_recording(
        self,
        rec: Recording,
        *,
        progress: bool | None = False,
        on_invalid: str = "flag",
        label: str | None = None,
    ) -> tuple[dict[str, np.ndarray], Summary]:
        """Solve every frame of a recording (each warm-started from the previous solution).

        Args:
            rec: the recording.
            progress: show a progress bar (None: only on a terminal).
            on_invalid: ``"flag"`` (mark and count) or ``"fail"`` (raise on the first one).
            label: text for the progress bar.

        Returns:
            The output columns (``time``, hand joints in rad, quality columns, ground truth
            passed through) and the summary.
        """
        if on_invalid not in INVALID_POLICIES:
            raise CoupledIKError(
                f"on_invalid must be one of {', '.join(INVALID_POLICIES)}, got {on_invalid!r}"
            )
        angles, ok, reasons = self.glove_angles(rec)
        digits = self.digits_in(angles)
        if on_invalid == "fail" and not ok.all():
            first = int(np.flatnonzero(~ok)[0])
            raise RecordingError(
                f"invalid frame at time {rec.time[first]:.6f} s "
                f"({', '.join(reasons)}); use --on-invalid flag to mark and continue",
                rec.path,
                line=first + 2,
            )
        names = list(angles)
        mat = np.column_stack([angles[n] for n in names])
        n = len(rec)
        nj = len(self.hand.joint_names)
        q_out = np.full((n, nj), np.nan)
        converged = np.zeros(n, dtype=np.int8)
        iterations = np.zeros(n, dtype=np.int32)
        tip_err = {d: np.full(n, np.nan) for d in digits}
        ori_err = {d: np.full(n, np.nan) for d in digits}
        from tqdm import tqdm

        t0 = time.perf_counter()
        stream = self.stream(digits)
        index = {name: i for i, name in enumerate(names)}
        rows = range(n)
        bar = tqdm(
            rows,
            total=n,
            desc=label or "solving",
            unit="frame",
            disable=None if progress is None else not progress,
            leave=False,
            mininterval=0.5,
        )
        readings = dict.fromkeys(names, 0.0)
        for i in bar:
            if not ok[i]:
                stream.gap()
                continue
            row = mat[i]
            for name, j in index.items():
                readings[name] = row[j]
            sol = stream.step(readings)
            q_out[i] = sol.q_array
            converged[i] = sol.converged
            iterations[i] = sol.iterations
            for d in digits:
                tip_err[d][i] = sol.tip_position_error[d]
                ori_err[d][i] = sol.tip_orientation_error[d]
        bar.close()
        elapsed = time.perf_counter() - t0

        cols: dict[str, np.ndarray] = {TIME_COLUMN: rec.time}
        for j, name in enumerate(self.hand.joint_names):
            cols[name] = q_out[:, j]
        cols[VALID_COLUMN] = ok.astype(np.int8)
        cols["converged"] = converged
        cols["iterations"] = iterations
        for d in digits:
            cols[tip_error_column(d)] = tip_err[d]
        for d in digits:
            cols[tip_orientation_column(d)] = ori_err[d]
        for joint in rec.true_names:
            cols[TRUE_PREFIX + joint] = rec[TRUE_PREFIX + joint]
        errs = np.column_stack([tip_err[d] for d in digits])[ok] if ok.any() else np.zeros((0,))
        summary = Summary(
            frames=n,
            valid=int(ok.sum()),
            invalid=int((~ok).sum()),
            converged=int(converged.sum()),
            mean_tip_error=float(np.mean(errs)) if errs.size else math.nan,
            max_tip_error=float(np.max(errs)) if errs.size else math.nan,
            elapsed=elapsed,
            invalid_reasons=reasons,
        )
        return cols, summary


class FrameStream:
    """Frame-by-frame solving for live data: warm starts, gaps, counts.

    Use :meth:`Pipeline.stream`. ``step(readings)`` solves one frame; ``gap()`` marks an
    invalid frame (no velocity is extrapolated across it).
    """

    def __init__(self, pipeline: Pipeline, digits: tuple[str, ...] | None, predict: bool):
        self.pipeline = pipeline
        self.digits = digits
        self.warm = WarmStart(pipeline.hand, None, predict)
        self.solved = 0
        self.invalid = 0

    def step(self, readings: Mapping[str, float]) -> Solution:
        sol = self.pipeline.solve_frame(readings, self.warm.guess(), self.digits)
        self.warm.update(sol.q_array)
        self.solved += 1
        return sol

    def gap(self) -> None:
        self.warm.gap()
        self.invalid += 1

    def reset(self) -> None:
        self.warm.reset()


def joint_errors(
    solved: Mapping[str, np.ndarray], truth: Mapping[str, np.ndarray] | None = None, digits=DIGITS
) -> dict[str, dict[str, float]]:
    """Joint-angle errors against ground truth, by joint type (rad).

    Args:
        solved: output columns with hand joint angles (and ``valid``).
        truth: ``true_<joint>`` columns; by default taken from ``solved`` itself.
        digits: digits to include.

    Returns:
        ``{joint type: {"mae": rad, "rmse": rad, "max": rad, "n": count}}`` for the types
        ``MCP abduction``, ``MCP``, ``PIP``, ``DIP`` (long fingers) and ``thumb CMC abduction``,
        ``thumb CMC``, ``thumb MCP``, ``thumb IP``.
    """
    truth = solved if truth is None else truth
    valid = np.asarray(solved.get(VALID_COLUMN, np.ones(len(solved[TIME_COLUMN]))), bool)
    groups: dict[str, list[np.ndarray]] = {}
    finger_types = dict(zip(naming.HAND_JOINT_KINDS, ("MCP abduction", "MCP", "PIP", "DIP")))
    thumb_types = dict(
        zip(naming.HAND_JOINT_KINDS, ("thumb CMC abduction", "thumb CMC", "thumb MCP", "thumb IP"))
    )
    for d in digits:
        for kind in naming.HAND_JOINT_KINDS:
            name = naming.hand_joint(d, kind)
            tname = TRUE_PREFIX + name
            if name not in solved or tname not in truth:
                continue
            label = (thumb_types if d == "thumb" else finger_types)[kind]
            e = np.asarray(solved[name])[valid] - np.asarray(truth[tname])[valid]
            groups.setdefault(label, []).append(e[np.isfinite(e)])
    out = {}
    for label, parts in groups.items():
        e = np.concatenate(parts)
        if e.size == 0:
            continue
        out[label] = {
            "mae": float(np.mean(np.abs(e))),
            "rmse": float(np.sqrt(np.mean(e**2))),
            "max": float(np.max(np.abs(e))),
            "n": int(e.size),
        }
    return out
