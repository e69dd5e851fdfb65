"""What a solved recording gives besides its columns: :class:`Summary` (counts, fingertip
errors, timing) and :class:`SolvedOutput` (the pair :meth:`Pipeline.solve_recording
<coupled_ik.pipeline.batch.Pipeline.solve_recording>` returns)."""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable
from typing import Any, NamedTuple

import numpy as np

from coupled_ik.ik.base import Trajectory
from coupled_ik.ik.coupling import DEFAULT_COUPLING
from coupled_ik.naming import LONG_FINGERS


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
        alignment: with alignment tracking, the final ``T_palm_glove`` (4x4), else None.
        alignment_drift_translation: with tracking, how far the final alignment moved from
            the initial one (m), else NaN.
        alignment_drift_rotation: the same for the rotation (rad).
        alignment_updates: frames the alignment tracker accepted.
        estimator: what solved it (:func:`~coupled_ik.ik.adaptive_use.used`'s record: the
            solver, the backend, the estimator's values with their units, learned or
            given), or None where not recorded.
        learn_elapsed: wall-clock seconds of the learning solves before it (``--noise
            auto``, ``--coupling auto``), else 0.
    """

    frames: int = 0
    valid: int = 0
    invalid: int = 0
    converged: int = 0
    mean_tip_error: float = math.nan
    max_tip_error: float = math.nan
    elapsed: float = 0.0
    invalid_reasons: dict[str, int] = dataclasses.field(default_factory=dict)
    alignment: np.ndarray | None = None
    alignment_drift_translation: float = math.nan
    alignment_drift_rotation: float = math.nan
    alignment_updates: int = 0
    estimator: dict[str, Any] | None = None
    learn_elapsed: float = 0.0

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
        if self.alignment is not None:
            t = self.alignment[:3, 3] * 1e3
            lines.append(
                f"alignment tracking: drift {self.alignment_drift_translation * 1e3:.2f} mm, "
                f"{math.degrees(self.alignment_drift_rotation):.2f} deg "
                f"({self.alignment_updates}/{self.valid} frames used); final T_palm_glove "
                f"xyz [mm] = ({t[0]:.1f}, {t[1]:.1f}, {t[2]:.1f})"
            )
        if self.estimator is not None:
            lines.extend(estimator_lines(self.estimator, self.learn_elapsed))
        return "\n".join(lines)

    def _repr_html_(self) -> str:
        from coupled_ik.io.exports.dataframes import summary_html  # pandas-free, on use

        return summary_html(self)


class SolvedOutput(NamedTuple):
    """What :meth:`Pipeline.solve_recording` returns, a pair: ``cols, summary = ...``.

    Attributes:
        columns: the output columns (``time``, hand joints in rad, quality columns, truth).
        summary: counts and timing.
    """

    columns: dict[str, np.ndarray]
    summary: Summary

    def to_pandas(self):
        """The columns as a pandas DataFrame, the summary in ``attrs`` (the ``pandas`` extra)."""
        from coupled_ik.io.exports.dataframes import solved_to_pandas  # lazy: pandas extra

        return solved_to_pandas(self.columns, self.summary)

    def _repr_html_(self) -> str:
        return self.summary._repr_html_()


def summarize(traj: Trajectory, ok: np.ndarray, reasons: dict[str, int], elapsed: float) -> Summary:
    """The counts and fingertip errors of a solved recording."""
    tip = traj.tip_position_error
    errs = np.column_stack(list(tip.values()))[ok] if ok.any() and tip else np.zeros((0,))
    return Summary(
        frames=len(ok),
        valid=int(ok.sum()),
        invalid=int((~ok).sum()),
        converged=int(traj.converged.sum()),
        mean_tip_error=float(np.mean(errs)) if errs.size else math.nan,
        max_tip_error=float(np.max(errs)) if errs.size else math.nan,
        elapsed=elapsed,
        invalid_reasons=reasons,
    )


_GROUPS = {"noise": "noise", "coupling": "coupling", "motion": "temporal_prior"}
"""The learnable groups (:data:`~coupled_ik.ik.adaptive.LEARNABLE`) by their record's key."""


def estimator_text(record: dict[str, Any], groups: Iterable[str]) -> str:
    """The values of an estimator record (:func:`~coupled_ik.ik.adaptive_use.used`) in the
    ``groups`` named (``noise``, ``coupling``, ``motion``), with their units, for people."""
    parts = []
    for group in groups:
        key = _GROUPS[group]
        if key not in record:
            continue
        value = record[key]
        if key == "noise":
            axes = " / ".join(
                f"{_deg(value[f'sigma_{k}_deg'])} ({a})"
                for k, a in (("orientation", "flexion"), ("yaw", "yaw"), ("roll", "roll"))
            )
            parts.append(
                f"noise: fingertip position {value['sigma_position_mm']:.2f} mm, orientation "
                f"{axes} deg"
            )
        elif key == "coupling":
            if value is None:
                parts.append("coupling off")
                continue
            each = ", ".join(
                f"{f} {v['ratio']:.2f} +- {_deg(v['sigma_deg'], 1)} deg"
                for f, v in value["fingers"].items()
            )
            parts.append(f"coupling DIP = r PIP, r +- spread: {each}")
        elif value["sigma_deg_per_frame"] is None:
            parts.append("temporal prior off")
        else:
            parts.append(
                f"temporal prior {value['sigma_deg_per_frame']:.2f} deg per frame at "
                f"{value['frame_rate_hz']:.3g} frames/s"
            )
    return "; ".join(parts)


def _deg(x: float | None, digits: int = 2) -> str:
    return "inf" if x is None else f"{x:.{digits}f}"


def _num(x: float | None) -> str:
    return "inf" if x is None else f"{x:.4g}"


def options_text(record: dict[str, Any], groups: Iterable[str]) -> str:
    """``coupled-ik solve`` options that fix the values of an estimator record in the
    ``groups`` named (to 4 significant digits): ``--noise MM,FLEX,YAW,ROLL``,
    ``--coupling-ratio`` and ``--coupling`` per finger (or ``--no-coupling``),
    ``--sigma-motion-deg``."""
    words = []
    for group in groups:
        value = record.get(_GROUPS[group])
        if group == "noise":
            axes = ("position_mm", "orientation_deg", "yaw_deg", "roll_deg")
            words.append("--noise " + ",".join(_num(value[f"sigma_{k}"]) for k in axes))
        elif group == "coupling" and value is None:
            words.append("--no-coupling")
        elif group == "coupling":
            fingers = [value["fingers"][f] for f in LONG_FINGERS]  # the options' order
            words.append("--coupling-ratio " + " ".join(_num(v["ratio"]) for v in fingers))
            words.append("--coupling " + ",".join(_num(v["sigma_deg"]) for v in fingers))
            if (value["robust"], value["scale"]) != (
                DEFAULT_COUPLING.robust,
                DEFAULT_COUPLING.scale,
            ):
                robust = value["robust"] or "none"
                words.append(f"--coupling-robust {robust} --coupling-scale {value['scale']:g}")
        elif value["sigma_deg_per_frame"] is None:
            words.append("--no-motion-prior")
        else:
            words.append(f"--sigma-motion-deg {_num(value['sigma_deg_per_frame'])}")
    return " ".join(words)


def estimator_lines(record: dict[str, Any], learn_elapsed: float = 0.0) -> list[str]:
    """The summary's lines of an estimator record: what was learned from the recording
    (from how many frames, in how many solves and seconds) and what was given."""
    if "noise" not in record:  # a solver without an estimator
        return [f"solver: {record['solver']}"]
    learned = [g for g, k in _GROUPS.items() if (record[k] or {}).get("learned")]
    given = [g for g in _GROUPS if g not in learned]
    lines = []
    if learned:
        how = record.get("learned_from", {})
        lines.append(
            f"learned from the recording: {estimator_text(record, learned)} (from "
            f"{how.get('frames', 0)} frames, {how.get('solves', 0)} solves, "
            f"{learn_elapsed:.2f} s)"
        )
        lines.append(f"  the same values, fixed: {options_text(record, learned)}")
    if given:
        lines.append("given: " + estimator_text(record, given))
    return lines
