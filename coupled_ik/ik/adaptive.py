"""Adaptive estimation: the glove's noise, each finger's coupling and the temporal prior's
spread learned from a solved recording (empirical Bayes), and the passes that do it.

The :class:`~coupled_ik.ik.estimator.Estimator`'s uncertainties are population priors; a
recording says how noisy its glove is and how coupled its hand moves. Per frame and digit the
solution's residuals ``r`` (fingertip position, m; orientation ``log(R^T R*)`` in the
fingertip's local axes, rad) and the digit's linearized problem (Jacobian ``J``, data weights
``W``, prior precision ``P``: the regularization, the temporal prior and the coupling) give the
residual's leverage ``h = diag(W J (J^T W J + P)^-1 J^T)``: the share of a component's noise the
fitted joints absorb. For a linear Gaussian model ``E[r^2] = sigma^2 (1 - h)``, the degrees of
freedom the fit leaves. The noise estimate is the MAD scale of the leverage-corrected
residuals ``r / sqrt(1 - h)`` (1.4826 x the median absolute value) over those whose leverage
is at most :data:`LEVERAGE_CAP` (:func:`robust_scale`): a slipped glove or a few bad frames do
not inflate it. Solving with the new sigmas changes ``h``, so :func:`adapt` repeats
solve and estimate until the sigmas are stable (an EM iteration).

A cold-started recording (every frame solved alone, no temporal prior) leaves its residuals
no degrees of freedom in position and flexion: a digit's four joints fit those four components
of each frame, noise included, and the estimate would fall to the hard floors. There the
noise floors are the data's own resolution (:func:`data_floor`): the white noise in the
targets' sequence, from their second differences over consecutive frames
(:func:`~coupled_ik.ik.adaptive_residuals.resolution`), which no fit absorbs. A warm stream's
temporal prior leaves the noise in the residuals, which see the slow errors too (a model
mismatch, a slip) that differences miss; its floors stay the caller's (``at_least``).

The coupling (:func:`estimate_coupling`) is learned per finger from the frames where the data
pin the DIP (its posterior standard deviation from the data alone, without the coupling, below
:data:`DETERMINED_DIP_DEG`: flexed fingers, where the fingertip orientation fixes it): the ratio
``r`` of ``DIP ~ r PIP`` and the spread of ``DIP - r PIP`` as posteriors from the population
prior (ratio :data:`~coupled_ik.ik.coupling.DEFAULT_RATIO`, a broad spread,
:data:`PRIOR_SPREAD_DEG`), in the default coupling's Cauchy loss; the spread is the EM step of a
variance (the mean of ``(DIP - r PIP)^2`` plus its posterior variance), not a robust scale,
since the coupling acts on every frame. Coupled motion tightens it; where it explains less than
:data:`EXPLAINED_MIN` of the DIP's variance (decoupled motion, a pinch's extended DIP) the
finger gets no coupling at all: a wide coupling still pulls an undetermined DIP towards
``r PIP``.

The temporal prior (:func:`estimate_motion`) is the RMS frame-to-frame change of the
well-determined joints (their data posterior below :data:`DETERMINED_JOINT_DEG`), less the
noise of the two estimates: it follows the frame rate and the task without a fitted law.

:func:`adapt` does not learn the temporal prior unless asked (``fixed`` without
``"motion"``): the frame-to-frame change of the well-determined joints is far below the prior
that scores best (a random walk is not how a hand moves), and a stream solved with it lags.

Live, :class:`~coupled_ik.ik.adaptive_use.RunningNoise` keeps the leverage-corrected residuals
of the stream so far; ``solve --noise auto`` and ``--coupling auto`` run :func:`adapt` on the
recording (:mod:`coupled_ik.ik.adaptive_use`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from coupled_ik.errors import CoupledIKError
from coupled_ik.ik.adaptive_residuals import CORRELATION_S as CORRELATION_S
from coupled_ik.ik.adaptive_residuals import MAD as _MAD
from coupled_ik.ik.adaptive_residuals import Residuals, residuals, resolution
from coupled_ik.ik.adaptive_residuals import _axis_index as _axis_index  # the benchmark's
from coupled_ik.ik.adaptive_residuals import _log3 as _log3  # the benchmark's
from coupled_ik.ik.base import Trajectory, frame_count
from coupled_ik.ik.coupling import DEFAULT_RATIO, Coupling
from coupled_ik.ik.estimator import Estimator
from coupled_ik.models.hand import HandModel
from coupled_ik.naming import LONG_FINGERS

_DEG = math.pi / 180.0

FLOOR_POSITION_MM = 0.05
"""The smallest learned fingertip position sigma (mm): exact data would otherwise give an
infinite weight and an ill-conditioned QP."""
FLOOR_ORIENTATION_DEG = 0.2
"""The smallest learned orientation sigma (deg), for the same reason."""
CEILING_ORIENTATION_DEG = 60.0
"""The largest learned orientation sigma (deg): beyond it an axis carries no information."""
LEVERAGE_CAP = 0.9
"""A residual whose leverage is above this is left out of the noise estimate
(:func:`robust_scale`): a component the fit absorbs almost fully says little of its noise,
and ``1 / sqrt(1 - h)`` would amplify its rounding."""
MIN_RESIDUALS = 10
"""The fewest residuals below :data:`LEVERAGE_CAP` a noise estimate uses alone."""

DETERMINED_DIP_DEG = 6.0
"""A frame's DIP is well determined where its posterior standard deviation from the data alone
(the fingertip pose, regularization and temporal prior, no coupling) is below this (deg)."""
DETERMINED_JOINT_DEG = 1.5
"""A joint is well determined for the temporal prior where its data posterior standard
deviation is below this (deg)."""
PRIOR_RATIO_SPREAD = 0.2
"""The population prior's standard deviation of a finger's ratio (hand_data.md section 4: a
spread of about +-0.15-0.2)."""
PRIOR_SPREAD_DEG = 15.0
"""The population prior's spread (deg) of ``DIP - r PIP``: the default coupling's sigma."""
PRIOR_SPREAD_SAMPLES = 2.0
"""The spread prior's weight, in independent postures' worth of evidence: broad, so that a few
seconds of a determined DIP outweigh it."""
FLOOR_SPREAD_DEG = 1.0
"""The smallest learned coupling spread (deg)."""
FLOOR_MOTION_DEG = 0.2
"""The smallest learned temporal prior (deg per frame)."""
LEARNED_ROBUST = "cauchy"
LEARNED_SCALE = 0.5
"""The learned coupling's loss and knee (in units of its sigma): the default coupling's
(:data:`~coupled_ik.ik.coupling.DEFAULT_COUPLING`), whose sigma and ratio the data replace."""
EXPLAINED_MIN = 0.5
"""The least share of a finger's DIP variance its learned coupling must explain to be applied
(:func:`estimate_coupling`); below it the finger is treated as decoupled (no coupling)."""
HUBER_K = 1.345
"""The Huber constant of the ratio's robust fit (the textbook 95 % efficiency)."""

LEARNABLE = ("noise", "coupling", "motion")
"""What :func:`adapt` learns; each can be held at the given estimator's value (``fixed``)."""


def robust_scale(r: np.ndarray, h: np.ndarray) -> float:
    """The noise scale of residuals ``r`` with leverages ``h``: the MAD scale (1.4826 x the
    median absolute value) of the leverage-corrected residuals ``r / sqrt(1 - h)``, over the
    residuals whose leverage is at most :data:`LEVERAGE_CAP` (all of them, capped, where
    fewer than :data:`MIN_RESIDUALS` are); NaN without any.

    Those beyond the cap are left out rather than capped: the fit absorbed nearly all of their
    noise, and a capped correction under-corrects them, which pulls the estimate below the
    truth wherever most of the residuals are such (a weak temporal prior at a low frame rate).
    Which residuals have a high leverage depends on the problem, not on their noise, so the
    selection leaves the corrected residuals' scale unbiased."""
    r = np.asarray(r, dtype=float).ravel()
    if not r.size:
        return math.nan
    h = np.asarray(h, dtype=float).ravel()
    keep = h <= LEVERAGE_CAP
    if keep.sum() >= MIN_RESIDUALS:
        r, h = r[keep], h[keep]
    h = np.minimum(h, LEVERAGE_CAP)
    return float(_MAD * np.median(np.abs(r) / np.sqrt(1.0 - h)))


def estimate_noise(
    res: Residuals, estimator: Estimator, at_least: Estimator | None = None
) -> Estimator:
    """``estimator`` with the fingertip position sigma (pooled over axes and digits) and the
    per-axis orientation sigmas estimated from a trajectory's residuals, within the floors.
    ``at_least``: an estimator whose sigmas are floors too (the population prior, at whose
    sigmas the temporal prior's law is fitted: :func:`adapt`)."""
    if not len(res.position):
        return estimator
    sp = robust_scale(res.position, res.position_leverage) * 1e3
    axes = [
        robust_scale(res.orientation[:, k], res.orientation_leverage[:, k]) / _DEG for k in range(3)
    ]
    floors = [FLOOR_ORIENTATION_DEG] * 3
    if at_least is not None:
        sp = max(sp, at_least.sigma_position_mm)
        floors = [at_least.sigma_orientation_deg, at_least.sigma_yaw_deg, at_least.sigma_roll_deg]
    axes = [min(max(a, lo), CEILING_ORIENTATION_DEG) for a, lo in zip(axes, floors)]
    return estimator.replace(
        sigma_position_mm=max(sp, FLOOR_POSITION_MM),
        sigma_orientation_deg=axes[0],
        sigma_yaw_deg=axes[1],
        sigma_roll_deg=axes[2],
    )


def estimate_coupling(res: Residuals, prior: Coupling | None = None) -> Coupling | None:
    """Each finger's ratio and spread of ``DIP - r PIP`` (module docstring) from the frames
    where its DIP is determined, as posteriors from the population prior; a finger without such
    frames keeps the prior's. ``prior``: the coupling solved with (its ratios are the prior
    means where given; default the population's). None if no finger was targeted."""
    if not res.pip:
        return prior
    prior_ratios = (
        prior.ratios() if prior is not None else dict.fromkeys(LONG_FINGERS, DEFAULT_RATIO)
    )
    ratios, sigmas = dict(prior_ratios), dict.fromkeys(LONG_FINGERS, PRIOR_SPREAD_DEG)
    for f in res.pip:
        sel = res.dip_sd[f] < DETERMINED_DIP_DEG * _DEG
        pip, dip, sd = res.pip[f][sel], res.dip[f][sel], res.dip_sd[f][sel]
        v_e = _posterior_variances(res, f, sel, sd)
        if len(pip) < 5:
            continue
        r0, tau2 = prior_ratios[f], PRIOR_RATIO_SPREAD**2
        s2 = (PRIOR_SPREAD_DEG * _DEG) ** 2
        n, n0 = res.samples(len(pip)), PRIOR_SPREAD_SAMPLES
        each = n / len(pip)  # the evidence of one frame, in independent postures
        r = r0
        for _ in range(4):  # the ratio's posterior mean by Huber-weighted least squares
            v = s2 + sd**2
            u = np.abs(dip - r * pip) / np.sqrt(v)
            hw = each * np.minimum(1.0, HUBER_K / np.maximum(u, 1e-12)) / v
            r = float((r0 / tau2 + np.sum(hw * pip * dip)) / (1.0 / tau2 + np.sum(hw * pip * pip)))
            r = min(max(r, 0.0), 2.0)
            # the EM step of a variance: the mean of e^2 plus its posterior variance (the
            # solution was pulled towards the ratio line by the coupling it was solved with).
            # Not a robust scale: the coupling applies to every frame, and the frames a robust
            # scale would discount (a pinch's extended DIP) are those where it does harm
            spread2 = float(np.mean((dip - r * pip) ** 2 + v_e))
            spread2 = max(spread2, (FLOOR_SPREAD_DEG * _DEG) ** 2)
            s2 = (n0 * (PRIOR_SPREAD_DEG * _DEG) ** 2 + n * spread2) / (n0 + n)
        ratios[f], sigmas[f] = r, math.sqrt(s2) / _DEG
        if _uninformative(dip - r * pip, dip):
            sigmas[f] = math.inf  # decoupled: the coupling out of the way
    return Coupling(ratio=ratios, sigma_deg=sigmas, robust=LEARNED_ROBUST, scale=LEARNED_SCALE)


def _posterior_variances(res: Residuals, finger: str, sel: np.ndarray, sd: np.ndarray):
    """The posterior variance (rad^2) of ``DIP - r PIP`` on the frames ``sel`` of a finger,
    with the coupling they were solved with; the data-alone DIP variance where the residuals
    have none (no coupling)."""
    if finger in res.coupling_var:
        return res.coupling_var[finger][sel]
    return sd**2


def _uninformative(e: np.ndarray, dip: np.ndarray) -> bool:
    """Whether a finger's coupling says little of its DIP: over the determined frames the
    solved ``DIP - r PIP`` (``e``, rad) leaves more than ``1 - EXPLAINED_MIN`` of the solved
    DIP's variance unexplained, where the DIP moves by more than :data:`DETERMINED_DIP_DEG` (a
    still finger's DIP has no variance to explain). The point estimates, not the posterior
    variances: what the data leave uncertain is not variance the coupling fails to explain.
    There a coupling of any spread pulls the DIP towards ``r PIP`` on the frames the data
    leave it free, where the truth is as likely anywhere else."""
    var = float(np.var(dip))
    if var <= (DETERMINED_DIP_DEG * _DEG) ** 2:
        return False
    return 1.0 - float(np.mean(e**2)) / var < EXPLAINED_MIN


def estimate_motion(q: np.ndarray, res: Residuals) -> float | None:
    """The temporal prior (deg per frame): the RMS change between consecutive frames of the
    well-determined joints of the solved ``q`` (N, joints, rad), less their estimates' noise,
    the top 1 % trimmed; None with fewer than 20 such changes."""
    frames = res.frames
    consecutive = np.flatnonzero(np.diff(frames) == 1)
    if len(consecutive) < 5:
        return None
    a, b = frames[consecutive], frames[consecutive] + 1
    dq = q[b] - q[a]
    sd_a, sd_b = res.joint_sd[consecutive], res.joint_sd[consecutive + 1]
    good = (sd_a < DETERMINED_JOINT_DEG * _DEG) & (sd_b < DETERMINED_JOINT_DEG * _DEG)
    good &= np.isfinite(dq)
    if good.sum() < 20:
        return None
    d2 = dq[good] ** 2 - (sd_a[good] ** 2 + sd_b[good] ** 2)
    d2 = np.sort(d2)[: max(1, int(0.99 * len(d2)))]
    sigma = math.sqrt(max(float(np.mean(d2)), 0.0)) / _DEG
    return max(sigma, FLOOR_MOTION_DEG)


@dataclasses.dataclass
class Adapted:
    """What :func:`adapt` found.

    Attributes:
        estimator: the learned estimator (the given one's fields where held fixed).
        trajectory: the recording solved with it.
        passes: the solves it took.
        history: per pass the estimator it solved with.
    """

    estimator: Estimator
    trajectory: Any
    passes: int
    history: list[Estimator]


def learn(
    hand: HandModel,
    targets: Mapping[str, np.ndarray],
    q: np.ndarray,
    estimator: Estimator,
    *,
    fixed: Iterable[str] = (),
    warm: bool = True,
    rate_hz: float | None = None,
    at_least: Estimator | None = None,
) -> Estimator:
    """One empirical-Bayes step: the estimator learned from a trajectory ``q`` solved with
    ``estimator`` (noise, coupling and temporal prior, except those in ``fixed``,
    :data:`LEARNABLE`); ``at_least``: floors of the noise sigmas (:func:`estimate_noise`)."""
    fixed = _check_fixed(fixed)
    res = residuals(hand, targets, q, estimator, warm=warm, rate_hz=rate_hz)
    out = estimator
    if "noise" not in fixed:
        out = estimate_noise(res, out, at_least)
    if "coupling" not in fixed and estimator.coupling is not None:
        out = out.replace(coupling=estimate_coupling(res, estimator.coupling))
    if "motion" not in fixed and warm and estimator.has_motion_prior:
        sigma = estimate_motion(q, res)
        if sigma is not None:
            out = out.replace(sigma_motion_deg=sigma)
    return out


LEARN_FRAMES = 600
"""The learning budget of ``solve --noise auto`` / ``--coupling auto`` (frames): about 6 s at
100 frames/s, 10 to 20 independent postures per window set (:data:`CORRELATION_S`)."""
LEARN_WINDOW_S = 1.0
"""The length (s) of each window of consecutive frames a subsampled :func:`adapt` learns from:
long enough for the temporal prior and the warm starts to behave as in the whole stream."""


def adapt(
    solver_factory,
    hand: HandModel,
    targets: Mapping[str, np.ndarray],
    *,
    estimator: Estimator | None = None,
    fixed: Iterable[str] = ("motion",),
    valid: np.ndarray | None = None,
    q0: np.ndarray | None = None,
    cold: bool = False,
    rate_hz: float | None = None,
    max_passes: int = 4,
    tolerance: float = 0.05,
    at_least: Estimator | None = None,
    learn_frames: int | None = None,
    solve_all: bool = True,
) -> Adapted:
    """Solve a recording, learn the estimator from its residuals, solve again, until stable.

    Args:
        solver_factory: ``factory(estimator) -> solver`` (e.g.
            ``lambda e: CoupledSolver(hand, estimator=e)``).
        hand: the hand model.
        targets: ``{digit: (N, 4, 4) T_palm_tip}``.
        estimator: the starting point, the population prior; default ``Estimator()``.
        fixed: what is not learned (:data:`LEARNABLE`); default the temporal prior (module
            docstring).
        valid: (N,) frames to solve (default all).
        q0: the first frame's warm start, None for cold.
        cold: every frame solved from scratch (no temporal prior).
        rate_hz: the frames' rate (Hz).
        max_passes: solves at most (of the learning frames).
        tolerance: stop when every learned sigma changes by less than this fraction.
        at_least: floors of the learned noise sigmas (e.g. the population prior
            ``Estimator()``: noise is learned where the glove is worse than the prior says);
            ``cold`` or without a temporal prior: raised to the data's resolution
            (:func:`data_floor`, module docstring).
        learn_frames: learn from at most this many frames (windows of
            :data:`LEARN_WINDOW_S`, evenly spread, the first at frame 0), then solve every
            frame once with what was learned: the cost of a long recording is then about one
            solve. None: learn from every frame.
        solve_all: with ``learn_frames``, the last solve of every frame (False: the caller
            solves them; ``trajectory`` is then the last learning pass's).
    """
    est = estimator if estimator is not None else Estimator()
    n = len(next(iter(targets.values())))
    valid = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    if cold or not est.has_motion_prior:  # each frame's fit absorbs its noise (no prior ties
        at_least = data_floor(targets, valid, at_least)  # it to the others): the resolution
    sub = learning_frames(valid, learn_frames, rate_hz)
    history: list[Estimator] = []
    traj, stale = None, False
    for _ in range(max_passes):
        history.append(est)
        traj = _solve(solver_factory(est), targets, sub, q0, cold, rate_hz)
        new = learn(
            hand,
            targets,
            traj.q,
            est,
            fixed=fixed,
            warm=not cold,
            rate_hz=rate_hz,
            at_least=at_least,
        )
        stable = _close(new, est, tolerance)
        if len(history) == max_passes or stable:
            if new != est and (len(history) < max_passes or sub is not valid):
                est, stale = new, True
            break
        est = new
    if solve_all and (stale or sub is not valid):  # the last estimate, on every frame
        history.append(est)
        traj = _solve(solver_factory(est), targets, valid, q0, cold, rate_hz)
    return Adapted(est, traj, len(history), history)


def data_floor(
    targets: Mapping[str, np.ndarray],
    valid: np.ndarray | None = None,
    at_least: Estimator | None = None,
) -> Estimator:
    """The noise floors a recording's targets set by themselves: their white noise
    (:func:`~coupled_ik.ik.adaptive_residuals.resolution`), within the hard floors, and at
    least ``at_least``'s sigmas where given; the hard floors alone (or ``at_least``) where the
    recording is too short to tell."""
    found = resolution(targets, valid)
    sp, so = (FLOOR_POSITION_MM, [FLOOR_ORIENTATION_DEG] * 3) if found is None else found
    sp, so = max(sp, FLOOR_POSITION_MM), [max(float(x), FLOOR_ORIENTATION_DEG) for x in so]
    if at_least is not None:
        sp = max(sp, at_least.sigma_position_mm)
        given = (at_least.sigma_orientation_deg, at_least.sigma_yaw_deg, at_least.sigma_roll_deg)
        so = [max(a, b) for a, b in zip(so, given)]
    return Estimator(
        sigma_position_mm=sp, sigma_orientation_deg=so[0], sigma_yaw_deg=so[1], sigma_roll_deg=so[2]
    )


def learning_frames(
    valid: np.ndarray, learn_frames: int | None, rate_hz: float | None
) -> np.ndarray:
    """The frames :func:`adapt` learns from: ``valid`` itself where it has at most
    ``learn_frames`` frames (or ``learn_frames`` is None), else windows of
    :data:`LEARN_WINDOW_S` (100 frames without a rate) evenly spread over the recording,
    the first at frame 0, about ``learn_frames`` frames in all."""
    if learn_frames is None or int(valid.sum()) <= learn_frames:
        return valid
    n = len(valid)
    window = max(10, round(LEARN_WINDOW_S * rate_hz)) if rate_hz else 100
    window = min(window, learn_frames)
    count = max(1, round(learn_frames / window))
    starts = np.linspace(0, n - window, count).round().astype(int)
    mask = np.zeros(n, dtype=bool)
    for a in starts:
        mask[a : a + window] = True
    return mask & valid


def _solve(solver, targets, valid, q0, cold, rate_hz):
    """A recording solved warm (a stream from ``q0``) or cold (every frame from scratch: the
    solver's own ``solve_cold`` where it has one, the batched backend's)."""
    if not cold:
        return solver.solve_trajectory(targets, valid=valid, q0=q0, rate_hz=rate_hz)
    n = frame_count(targets)
    valid = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    if hasattr(solver, "solve_cold"):
        return solver.solve_cold(targets, valid)
    out = Trajectory.empty(n, solver.hand.joint_names, list(targets))
    for i in np.flatnonzero(valid):
        out.record(i, solver.solve({d: targets[d][i] for d in targets}, None))
    return out


def sigmas_of(est: Estimator) -> dict[str, float]:
    """The learnable sigmas of an estimator, by name (mm, deg, deg per frame)."""
    out = {
        "sigma_position_mm": est.sigma_position_mm,
        "sigma_orientation_deg": est.sigma_orientation_deg,
        "sigma_yaw_deg": est.sigma_yaw_deg,
        "sigma_roll_deg": est.sigma_roll_deg,
    }
    m = est.motion_sigma()
    if m is not None:
        out["sigma_motion_deg"] = m
    if est.coupling is not None:
        for f, s in est.coupling.sigmas().items():
            out[f"coupling_sigma_{f}_deg"] = s
    return out


def _close(a: Estimator, b: Estimator, tolerance: float) -> bool:
    sa, sb = sigmas_of(a), sigmas_of(b)
    return all(
        k in sb and (sa[k] == sb[k] or abs(sa[k] - sb[k]) <= tolerance * max(abs(sb[k]), 1e-12))
        for k in sa
    )


def _check_fixed(fixed: Iterable[str]) -> frozenset[str]:
    fixed = frozenset(fixed)
    for name in fixed:
        if name not in LEARNABLE:
            raise CoupledIKError(f"adapt: fixed must name {', '.join(LEARNABLE)}, got {name!r}")
    return fixed
