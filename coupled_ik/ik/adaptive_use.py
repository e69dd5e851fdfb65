"""The adaptive estimates where they are used: live, a running noise estimate the frame loop
carries (:class:`RunningNoise`); on the command line, ``solve --noise auto`` and
``--coupling auto`` (:func:`fit_pipeline`, on the solver the pipeline's backend resolves to);
and in the outputs, what solved them, every value with its unit, learned or given
(:func:`used`, written by :func:`write_solved`, read back by :func:`read_used`;
``docs/formats.md``). The estimates are :mod:`coupled_ik.ik.adaptive`'s.
"""

from __future__ import annotations

import json
import math
import os
import time
from collections import deque
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from coupled_ik.errors import CoupledIKError, RecordingError
from coupled_ik.ik.adaptive import (
    _DEG,
    _MAD,
    CEILING_ORIENTATION_DEG,
    FLOOR_ORIENTATION_DEG,
    FLOOR_POSITION_MM,
    LEARN_FRAMES,
    LEARNABLE,
    adapt,
    learning_frames,
    residuals,
)
from coupled_ik.ik.estimator import AUTO, Estimator
from coupled_ik.io.atomic import check_target, write_text_atomic
from coupled_ik.io.table_write import check_output, write_table
from coupled_ik.models.hand import HandModel
from coupled_ik.naming import LONG_FINGERS
from coupled_ik.pipeline.batch import Pipeline
from coupled_ik.pipeline.summary import estimator_text


class RunningNoise:
    """A live estimate of the glove's noise from the stream so far.

    The frame loop gives it each solved frame (:meth:`update`); it keeps the last ``window``
    leverage-corrected residuals per component and, once ``warm_up`` frames are in, its
    :meth:`estimator` has the MAD sigmas (never below the floors, nor below ``floor`` x the
    prior's); before that the prior's.

    Args:
        hand: the hand model.
        prior: the estimator the stream starts with (the population prior).
        warm_up: frames before the estimate replaces the prior.
        window: (frame, digit) residuals kept per component.
        floor: the smallest fraction of the prior's sigmas an estimate may reach.
    """

    def __init__(
        self,
        hand: HandModel,
        prior: Estimator | None = None,
        warm_up: int = 100,
        window: int = 4000,
        floor: float = 0.1,
    ):
        self.hand = hand
        self.prior = prior if prior is not None else Estimator()
        self.warm_up = int(warm_up)
        self.floor = float(floor)
        self.frames = 0
        self._pos: deque[np.ndarray] = deque(maxlen=window)
        self._ori: deque[np.ndarray] = deque(maxlen=window)
        self._current = self.prior

    def update(self, targets: Mapping[str, np.ndarray], q: np.ndarray, warm: bool = True) -> None:
        """One solved frame: ``targets`` ``{digit: T_palm_tip}``, its solution ``q`` (rad)."""
        q = np.asarray(q, dtype=float)[None]
        one = {d: np.asarray(T)[None] for d, T in targets.items()}
        res = residuals(self.hand, one, q, self._current, warm=warm)
        for r, h in zip(res.position, res.position_leverage):
            self._pos.append(np.abs(r) / np.sqrt(1.0 - h))
        for r, h in zip(res.orientation, res.orientation_leverage):
            self._ori.append(np.abs(r) / np.sqrt(1.0 - h))
        self.frames += 1
        if self.frames >= self.warm_up and self.frames % 10 == 0:
            self._current = self._estimate()

    def _estimate(self) -> Estimator:
        p = self.prior
        sp = _MAD * float(np.median(np.concatenate(self._pos))) * 1e3
        axes = _MAD * np.median(np.stack(self._ori), axis=0) / _DEG
        prior_axes = (p.sigma_orientation_deg, p.sigma_yaw_deg, p.sigma_roll_deg)
        axes = [
            min(max(a, FLOOR_ORIENTATION_DEG, self.floor * b), CEILING_ORIENTATION_DEG)
            for a, b in zip(axes, prior_axes)
        ]
        return p.replace(
            sigma_position_mm=max(sp, FLOOR_POSITION_MM, self.floor * p.sigma_position_mm),
            sigma_orientation_deg=axes[0],
            sigma_yaw_deg=axes[1],
            sigma_roll_deg=axes[2],
        )

    def estimator(self) -> Estimator:
        """The estimator the next frames should be solved with."""
        return self._current


# -- the command line (solve --noise auto, --coupling auto) --------------------------------
def learned_from_args(args: Any) -> tuple[str, ...]:
    """What the command line asks to learn: ``"noise"`` for ``--noise auto``, ``"coupling"``
    for ``--coupling auto``."""
    return tuple(k for k in ("noise", "coupling") if getattr(args, k, None) == "auto")


ESTIMATOR_KEY = "coupled_ik.estimator"
"""The key of :func:`used`'s record in a Parquet output's key-value metadata (JSON)."""
ESTIMATOR_SUFFIX = ".estimator.json"
"""A CSV output's sidecar with :func:`used`'s record, ``<output>.estimator.json``: written
where something was learned from the recording (``--noise auto``, ``--coupling auto``)."""


def _sigma(x: float | None) -> float | None:
    """A sigma for JSON: None where it is infinite or absent (the term is not used)."""
    return None if x is None or math.isinf(x) else float(x)


def estimator_record(
    est: Estimator, learned: Iterable[str] = (), rate_hz: float | None = None
) -> dict[str, Any]:
    """An estimator's values with their units (the names say them: mm, deg, deg per frame)
    and, per group (``noise``, ``coupling``, ``temporal_prior``), whether it was learned from
    the data (:data:`~coupled_ik.ik.adaptive.LEARNABLE`) or given: a JSON-able dict, the
    read-back of what a solve used. None (JSON null) for an infinite sigma or an absent
    term: an ignored orientation axis, a finger without coupling, the temporal prior off.
    The temporal prior is at ``rate_hz`` (None: the estimator's own rate or the default);
    ``follows_rate``: its law scales it to each recording's rate."""
    learned = set(learned)
    c = est.coupling
    coupling = None
    if c is not None:
        ratios, sigmas = c.ratios(), c.sigmas()
        coupling = {
            "learned": "coupling" in learned,
            "robust": c.robust,
            "scale": float(c.scale),
            "fingers": {
                f: {"ratio": ratios[f], "sigma_deg": _sigma(sigmas[f])} for f in LONG_FINGERS
            },
        }
    return {
        "noise": {
            "learned": "noise" in learned,
            "sigma_position_mm": float(est.sigma_position_mm),
            "position_huber": est.position_huber,
            "sigma_orientation_deg": _sigma(est.sigma_orientation_deg),
            "sigma_yaw_deg": _sigma(est.sigma_yaw_deg),
            "sigma_roll_deg": _sigma(est.sigma_roll_deg),
        },
        "coupling": coupling,
        "temporal_prior": {
            "learned": "motion" in learned,
            "sigma_deg_per_frame": _sigma(est.motion_sigma(rate_hz)),
            "frame_rate_hz": est.rate_hz(rate_hz),
            "follows_rate": est.sigma_motion_deg == AUTO and est.frame_rate_hz is None,
        },
    }


def used(
    pipeline: Any,
    rate_hz: float | None = None,
    fit: Fit | None = None,
    *,
    tracking: bool | None = None,
) -> dict[str, Any]:
    """What solves a recording in ``pipeline``: the solver and, for a solver with an
    estimator, the backend that runs it and :func:`estimator_record` of it at the data's
    ``rate_hz``, with what ``fit`` (:func:`fit_pipeline`) learned and from how many frames
    (``learned_from``). ``tracking``: with alignment tracking (None: as the pipeline's
    tracker is set). The record in a Parquet output's metadata (:data:`ESTIMATOR_KEY`), a
    CSV output's sidecar (:data:`ESTIMATOR_SUFFIX`), a batch's manifest and solve's summary
    (``docs/formats.md``)."""
    out: dict[str, Any] = {"format": 1, "solver": pipeline.solver.name}
    est = getattr(pipeline.solver, "estimator", None)
    if est is not None:  # a solver without an estimator runs its own loop: no backend
        out["backend"] = pipeline.backend_for(tracking)
        out.update(estimator_record(est, fit.learned if fit else (), rate_hz))
    if fit is not None and fit.learned:
        out["learned_from"] = {"frames": fit.frames, "solves": fit.solves}
    return out


def output_metadata(pipeline: Any, rate_hz: float | None = None) -> dict[str, str]:
    """A Parquet output's key-value metadata: :func:`used`'s record of ``pipeline`` at
    ``rate_hz`` under :data:`ESTIMATOR_KEY` (JSON)."""
    return {ESTIMATOR_KEY: json.dumps(used(pipeline, rate_hz), sort_keys=True)}


def sidecar_path(output: str | os.PathLike[str]) -> Path:
    """A CSV output's estimator sidecar, ``<output>.estimator.json`` (:data:`ESTIMATOR_SUFFIX`)."""
    output = Path(output)
    return output.with_name(output.name + ESTIMATOR_SUFFIX)


def write_solved(
    path: str | os.PathLike[str],
    columns: Mapping[str, Any],
    record: dict[str, Any],
    inputs: Iterable[str | os.PathLike[str]] = (),
) -> Path:
    """Write a solved table (:func:`~coupled_ik.io.table_write.write_table`) with what solved
    it (:func:`used`'s ``record``): a Parquet file in its key-value metadata
    (:data:`ESTIMATOR_KEY`, JSON), a CSV file in a sidecar (:func:`sidecar_path`, written
    atomically after the table) where something was learned from the recording, since the
    command line does not say it then. A sidecar of an earlier run is removed first: one
    left beside a CSV always describes it."""
    path = check_output(path, inputs=inputs)
    text = json.dumps(record, sort_keys=True)
    parquet = path.suffix.lower() == ".parquet"
    sidecar = sidecar_path(path)
    side = not parquet and "learned_from" in record
    if side:  # checked before the table is written: both are written, or neither
        try:
            check_target(sidecar)
        except OSError as exc:
            raise RecordingError(f"cannot write: {exc.strerror}", sidecar) from None
    if sidecar.is_file():
        sidecar.unlink()
    write_table(path, columns, inputs=inputs, metadata={ESTIMATOR_KEY: text} if parquet else None)
    if side:
        try:
            write_text_atomic(sidecar, json.dumps(record, indent=2, sort_keys=True) + "\n")
        except OSError as exc:
            raise RecordingError(f"cannot write: {exc.strerror}", sidecar) from None
    return path


def read_used(path: str | os.PathLike[str]) -> dict[str, Any] | None:
    """What solved an output (:func:`used`'s record): a Parquet file's metadata, a CSV
    file's sidecar; None where it has none."""
    path = Path(path)
    if path.suffix.lower() == ".parquet":
        import pyarrow.parquet as pq  # lazy: pyarrow stays off the start-up path

        meta = pq.read_schema(path).metadata or {}
        text, where = meta.get(ESTIMATOR_KEY.encode()), path
    else:
        where = sidecar_path(path)
        text = where.read_text() if where.is_file() else None
    if text is None:
        return None
    try:
        return json.loads(text)
    except ValueError as exc:
        raise RecordingError(f"the estimator record is not JSON ({exc})", where) from None


def describe(est: Estimator, learned: Iterable[str] = LEARNABLE) -> str:
    """The values of ``est`` that ``learned`` names, with their units, for a summary."""
    learned = tuple(learned)
    return estimator_text(estimator_record(est, learned), learned)


def like(solver: Any, estimator: Estimator) -> Any:
    """A solver of ``solver``'s type and settings (iteration cap, tolerances; the batched
    backend's kernel, chunks and lead-in) on another ``estimator``."""
    kw = {
        "estimator": estimator,
        "max_iterations": solver.max_iterations,
        "tolerance": solver.tolerance,
        "reach_tolerance_mm": solver.reach_tolerance * 1e3,
    }
    for name in ("kernel", "chunk_frames", "lead_in"):  # BatchedSolver's
        if hasattr(solver, name):
            kw[name] = getattr(solver, name)
    return type(solver)(solver.hand, **kw)


class Fit(NamedTuple):
    """What :func:`fit_pipeline` gives: the pipeline with the learned estimator, the text
    saying what was learned, and how (``learned`` the groups of
    :data:`~coupled_ik.ik.adaptive.LEARNABLE` learned, ``frames`` the frames learned from,
    ``solves`` the learning solves, ``seconds`` their wall time)."""

    pipeline: Any
    text: str
    learned: tuple[str, ...]
    frames: int
    solves: int
    seconds: float


def fit_pipeline(pipeline: Any, rec: Any, learn: Iterable[str]) -> Fit:
    """A pipeline whose coupled solver has the estimator :func:`adapt` learns from a
    recording (what ``learn`` names; the solver's own estimator is the starting point and its
    noise sigmas the floors; at most :data:`~coupled_ik.ik.adaptive.LEARN_FRAMES` frames),
    and what was learned (:class:`Fit`).

    The learning solves run on the solver the pipeline's backend resolves to
    (``pipeline.backend_for()``: the batched backend's
    :class:`~coupled_ik.ik.batched.BatchedSolver` where it solves the recording, else the
    coupled solver itself), so that learning costs what the pipeline's own solve costs.

    Args:
        pipeline: a :class:`~coupled_ik.pipeline.batch.Pipeline` with a coupled solver.
        rec: the :class:`~coupled_ik.io.recordings.Recording`.
        learn: ``"noise"`` and/or ``"coupling"``.
    """
    learn = tuple(learn)
    solver = pipeline.solver
    if solver.name != "coupled":
        raise CoupledIKError(f"--{learn[0]} auto: only the coupled solver learns it")
    angles, ok, _ = pipeline.glove_angles(rec)
    digits = pipeline.digits_in(angles, rec.path)
    names = list(angles)
    mat = np.column_stack([angles[n] for n in names])
    targets, valid = pipeline._chunk_targets(mat, names, ok, digits, 0, len(ok))
    if not valid.any():
        return Fit(pipeline, "nothing (no valid frame)", (), 0, 0, 0.0)
    start, t0 = solver.estimator, time.perf_counter()
    backend_solver = pipeline.batch_solver if pipeline.backend_for() == "batched" else solver
    out = adapt(
        lambda e: like(backend_solver, e),
        pipeline.hand,
        targets,
        estimator=start,
        fixed=[x for x in LEARNABLE if x not in learn],
        valid=valid,
        rate_hz=rec.frame_rate,
        at_least=start,
        learn_frames=LEARN_FRAMES,
        solve_all=False,  # the pipeline solves every frame next
    )
    new = Pipeline(
        pipeline.hand,
        pipeline.glove,
        like(solver, out.estimator),
        pipeline.T_palm_glove,
        pipeline.sensors,
        pipeline.alignment_tracker,
        backend=pipeline.backend,
    )
    took = time.perf_counter() - t0
    frames = int(learning_frames(valid, LEARN_FRAMES, rec.frame_rate).sum())
    text = f"{describe(out.estimator, learn)} ({out.passes} solves, {took:.2f} s)"
    return Fit(new, text, learn, frames, out.passes, took)
