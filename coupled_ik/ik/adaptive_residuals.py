"""The residuals of a solved trajectory and their leverages, the input of the adaptive
estimates (:mod:`coupled_ik.ik.adaptive`, whose module docstring gives the model).

Per frame and digit: the fingertip position residual (m), the orientation residual
``log(R^T R*)`` in the fingertip's local axes (rad), the digit's linearized problem (the stacked
Jacobian ``A``, the data weights ``W``, the prior precision ``P``) and from it each component's
leverage ``h = diag(W A (A^T W A + P)^-1 A^T)`` and each joint's data posterior standard
deviation. Every (frame, digit) pair is computed at once, as array operations, with the
closed-form chain kinematics (:mod:`~coupled_ik.ik.batched_kinematics`): no Python loop over
frames.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping

import numpy as np

from coupled_ik import naming
from coupled_ik.ik.batched_kinematics import DigitChains, forward, log3
from coupled_ik.ik.coupling import Coupling
from coupled_ik.ik.estimator import Estimator
from coupled_ik.models.hand import HandModel
from coupled_ik.naming import DIGITS, LONG_FINGERS

CORRELATION_S = 0.3
"""The time (s) over which a hand's posture decorrelates: consecutive frames are not
independent postures, so a finger's frames count as ``duration / CORRELATION_S`` samples at
most (natural motion's key postures lie 0.4-0.8 s apart, ``coupled_ik.sim.motion``)."""


@dataclasses.dataclass
class Residuals:
    """A solved trajectory's residuals and their leverages, per valid frame and digit.

    Attributes:
        position: (M, 3) fingertip position residuals (m) of M (frame, digit) pairs.
        position_leverage: (M, 3) their leverages (dimensionless, [0, 1]).
        orientation: (M, 3) orientation residuals (rad) per axis (flexion, yaw, roll).
        orientation_leverage: (M, 3) their leverages.
        dip_sd: ``{finger: (K,) rad}`` the DIP's data posterior standard deviation per frame.
        pip, dip: ``{finger: (K,) rad}`` the solved PIP and DIP per frame.
        joint_sd: (K, joints) every joint's data posterior standard deviation (rad).
        frames: (K,) the frame indices these rows belong to.
        rate_hz: the frames' rate (Hz), None where unknown.
        coupling_var: ``{finger: (K,) rad^2}`` the posterior variance of ``DIP - r PIP`` per
            frame, with the coupling the frames were solved with.
        dip_var: ``{finger: (K,) rad^2}`` the DIP's posterior variance, the same way.
    """

    position: np.ndarray
    position_leverage: np.ndarray
    orientation: np.ndarray
    orientation_leverage: np.ndarray
    dip_sd: dict[str, np.ndarray]
    pip: dict[str, np.ndarray]
    dip: dict[str, np.ndarray]
    joint_sd: np.ndarray
    frames: np.ndarray
    rate_hz: float | None = None
    coupling_var: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    dip_var: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)

    def samples(self, frames: int) -> float:
        """How many independent postures ``frames`` of these rows are worth
        (:data:`CORRELATION_S`)."""
        if not len(self.frames) or self.rate_hz is None:
            return float(frames)
        # each run of consecutive frames (a subsample's window) is worth its own span's
        # postures, at least one and at most its frames
        breaks = np.flatnonzero(np.diff(self.frames) > 1)
        length = np.diff(np.r_[0, breaks + 1, len(self.frames)])
        worth = np.clip(length / self.rate_hz / CORRELATION_S, 1.0, length)
        return max(1.0, frames * float(worth.sum()) / len(self.frames))


def _axis_index(digit: str) -> tuple[int, int, int]:
    """The fingertip's local x, y, z indices of its flexion, yaw and roll axes."""
    return (1, 0, 2) if digit == "thumb" else (0, 1, 2)


def residuals(
    hand: HandModel,
    targets: Mapping[str, np.ndarray],
    q: np.ndarray,
    estimator: Estimator,
    *,
    warm: bool = True,
    rate_hz: float | None = None,
    max_frames: int = 1500,
) -> Residuals:
    """The residuals of a solved trajectory and their leverages (module docstring).

    Every (frame, digit) pair is computed at once with the closed-form chain kinematics
    (:mod:`~coupled_ik.ik.batched_kinematics`): the residuals cost a fraction of a solve.

    Args:
        hand: the hand model.
        targets: ``{digit: (N, 4, 4) T_palm_tip}``.
        q: (N, joints) the solution (rad), NaN rows for frames not solved.
        estimator: the estimator it was solved with (its weights give the leverages).
        warm: the frames were warm-started (the temporal prior was on).
        rate_hz: the frames' rate (Hz), None where unknown.
        max_frames: at most this many frames, evenly spread, are used.
    """
    q = np.asarray(q, dtype=float)
    digits = [d for d in hand.digits if d in targets]
    ok = _sample_frames(q, max_frames)
    names = hand.joint_names
    w = np.array([estimator.w_position] * 3 + list(estimator.w_axis))
    w_prior = _prior_weight(estimator, warm, rate_hz)
    ratios = estimator.coupling.ratios() if estimator.coupling is not None else {}
    chains = _chains(hand)
    ks = [DIGITS.index(d) for d in digits]
    qs = q[ok]
    # every digit's frames at once: (D, K, ...) arrays, digit by digit as in ``digits``
    A, pos, ori = _linearized(chains, ks, qs, [targets[d][ok] for d in digits], digits)
    H = np.einsum("dmri,r,dmrj->dmij", A, w, A) + w_prior * np.eye(A.shape[3])
    S = S_data = np.linalg.inv(H)
    sd = np.sqrt(np.clip(np.diagonal(S_data, axis1=2, axis2=3), 0, None))
    joint_sd = np.full((len(ok), len(names)), np.nan)
    for i, k in enumerate(ks):
        joint_sd[:, chains.index[k]] = sd[i]
    coupled = [i for i, d in enumerate(digits) if d in ratios]
    dip_sd, post = {digits[i]: np.sqrt(S_data[i, :, 3, 3]) for i in coupled}, {}
    if coupled:
        Hc = np.stack(
            [
                H[i]
                + _coupling_precision(estimator.coupling, digits[i], ratios[digits[i]], qs, names)
                for i in coupled
            ]
        )
        S = S_data.copy()
        S[coupled] = np.linalg.inv(Hc)
        for i in coupled:
            g = np.array([0.0, 0.0, -ratios[digits[i]], 1.0])
            post[digits[i]] = (np.einsum("i,mij,j->m", g, S[i], g), S[i, :, 3, 3])
    h = np.clip(w * np.einsum("dmri,dmij,dmrj->dmr", A, S, A), 0.0, 1.0)
    parts = [(pos[i], ori[i], h[i]) for i in range(len(digits))]
    res = _assemble(parts, dip_sd, q, ok, joint_sd, names, rate_hz)
    res.coupling_var = {f: v for f, (v, _) in post.items()}
    res.dip_var = {f: v for f, (_, v) in post.items()}
    return res


_CHAINS: dict[int, tuple[HandModel, DigitChains]] = {}


def _chains(hand: HandModel) -> DigitChains:
    """The hand's :class:`DigitChains`, built once per hand (a live stream asks per frame)."""
    kept = _CHAINS.get(id(hand))
    if kept is None or kept[0] is not hand:
        if len(_CHAINS) > 32:
            _CHAINS.clear()
        kept = _CHAINS[id(hand)] = (hand, DigitChains(hand))
    return kept[1]


def _sample_frames(q: np.ndarray, max_frames: int) -> np.ndarray:
    """The solved frames' indices, at most ``max_frames`` of them: evenly spread pairs of
    consecutive frames beyond that (:func:`estimate_motion` uses the pairs)."""
    ok = np.flatnonzero(np.isfinite(q).all(axis=1))
    if len(ok) > max_frames:
        starts = ok[np.linspace(0, len(ok) - 2, max_frames // 2).round().astype(int)]
        ok = np.intersect1d(np.union1d(starts, starts + 1), ok)
    return ok


def _prior_weight(estimator: Estimator, warm: bool, rate_hz: float | None) -> float:
    """The joints' prior precision the frames were solved with (1/rad^2): the regularization,
    plus the temporal prior on warm starts."""
    w_prior = estimator.regularization
    if warm and estimator.has_motion_prior:
        w_prior += estimator.motion_weight(rate_hz)
    return w_prior


def _linearized(chains: DigitChains, ks: list[int], qs: np.ndarray, T_star: list, digits):
    """The digits' linearized data terms at their solved joints (``qs``: (K, joints)), all
    at once: the stacked Jacobians ``A`` (D, K, 6, 4) of position (m/rad) and local-axis
    orientation (flexion, yaw, roll), and the residuals: position (D, K, 3) in m, orientation
    ``log(R^T R*)`` (D, K, 3) in rad; ``ks``: the digits' indices in ``DIGITS``, ``T_star``:
    each digit's (K, 4, 4) targets."""
    n, m = len(ks), len(qs)
    placements = np.broadcast_to(chains.placements[ks][:, None], (n, m, 5, 4, 4))
    axes = np.broadcast_to(chains.axes[ks][:, None], (n, m, 4, 3))
    qd = np.swapaxes(qs[:, chains.index[ks]], 0, 1)
    flat = (n * m,)
    p, R, Jv, Jw = forward(
        placements.reshape(flat + (5, 4, 4)), axes.reshape(flat + (4, 3)), qd.reshape(flat + (4,))
    )
    T = np.stack([np.asarray(t, dtype=float) for t in T_star]).reshape(flat + (4, 4))
    Rt = np.swapaxes(R, 1, 2)
    e = log3(Rt @ T[:, :3, :3]).reshape(n, m, 3)
    J = -(Rt @ Jw).reshape(n, m, 3, 4)  # d e_local / dq, to first order
    local = [list(_axis_index(d)) for d in digits]
    e_local = np.stack([e[i][:, c] for i, c in enumerate(local)])
    J_local = np.stack([J[i][:, c] for i, c in enumerate(local)])
    A = np.concatenate([Jv.reshape(n, m, 3, 4), J_local], axis=2)
    return A, (p - T[:, :3, 3]).reshape(n, m, 3), e_local


def _coupling_precision(coupling: Coupling, finger: str, ratio: float, q: np.ndarray, names):
    """The coupling's precision (K, 4, 4) on a long finger's joints (abduction, proximal,
    middle, distal) at its IRLS weight of the solved ``DIP - r PIP`` (``q``: (K, joints))."""
    i_pip = names.index(naming.hand_joint(finger, "middle"))
    i_dip = names.index(naming.hand_joint(finger, "distal"))
    e = q[:, i_dip] - ratio * q[:, i_pip]
    wc = coupling.irls_weight(e, finger)
    g = np.array([0.0, 0.0, -ratio, 1.0])
    return wc[:, None, None] * np.outer(g, g)[None]


def _assemble(parts, dip_sd, q, ok, joint_sd, names, rate_hz) -> Residuals:
    """The :class:`Residuals` of the digits' ``(position, orientation, leverage)`` parts,
    ordered by frame, then digit."""
    pos = np.stack([p for p, _, _ in parts], axis=1).reshape(-1, 3)
    ori = np.stack([o for _, o, _ in parts], axis=1).reshape(-1, 3)
    h = np.stack([x for _, _, x in parts], axis=1).reshape(-1, 6)
    used = [f for f in LONG_FINGERS if f in dip_sd]
    pip_i = {f: names.index(naming.hand_joint(f, "middle")) for f in used}
    dip_i = {f: names.index(naming.hand_joint(f, "distal")) for f in used}
    return Residuals(
        position=pos,
        position_leverage=h[:, :3],
        orientation=ori,
        orientation_leverage=h[:, 3:],
        dip_sd=dip_sd,
        pip={f: q[ok, pip_i[f]] for f in used},
        dip={f: q[ok, dip_i[f]] for f in used},
        joint_sd=joint_sd,
        frames=ok,
        rate_hz=rate_hz,
    )


def _log3(R: np.ndarray) -> np.ndarray:
    """The rotation vector (rad) of a rotation matrix."""
    c = np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0)
    angle = math.acos(c)
    v = np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    s = math.sin(angle)
    if s < 1e-9:
        return 0.5 * v
    return v * (angle / (2.0 * s))


MAD = 1.4826
"""The MAD's consistency factor for a Gaussian."""


def resolution(
    targets: Mapping[str, np.ndarray], valid: np.ndarray | None = None
) -> tuple[float, np.ndarray] | None:
    """The white noise of a recording's targets, seen in their own sequence: the MAD scale of
    the second differences of each fingertip's position (mm, pooled over axes and digits) and
    of the first differences of its frame-to-frame rotation in the local axes (deg per axis:
    flexion, yaw, roll), each normalized to the noise's scale (``/ sqrt(6)``).

    A difference-based estimate of a noise variance (Rice 1984; Gasser, Sroka and
    Jennen-Steinmetz 1986): the motion is smooth over three frames, the noise is not, so the
    second differences are the noise's; the fit cannot absorb it, as it absorbs a residual.
    It misses what is slow (a slipped glove, a model mismatch): that is the residuals'.
    None with fewer than 10 triples of consecutive valid frames."""
    n = len(next(iter(targets.values())))
    valid = np.ones(n, dtype=bool) if valid is None else np.asarray(valid, dtype=bool)
    mid = np.flatnonzero(valid[1:-1] & valid[:-2] & valid[2:]) + 1
    if len(mid) < 10:
        return None
    pos, ori = [], []
    for d, T in targets.items():
        T = np.asarray(T, dtype=float)
        p = T[:, :3, 3]
        pos.append(p[mid + 1] - 2.0 * p[mid] + p[mid - 1])
        R = T[:, :3, :3]
        local = list(_axis_index(d))
        w_after = log3(np.swapaxes(R[mid], 1, 2) @ R[mid + 1])[:, local]
        w_before = log3(np.swapaxes(R[mid - 1], 1, 2) @ R[mid])[:, local]
        ori.append(w_after - w_before)
    scale = MAD / math.sqrt(6.0)
    sp = scale * float(np.median(np.abs(np.concatenate(pos)))) * 1e3
    so = scale * np.median(np.abs(np.concatenate(ori)), axis=0) * 180.0 / math.pi
    return sp, so
