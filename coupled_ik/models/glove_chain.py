"""Batched kinematics of one glove digit's serial chain, and the glove's inverse kinematics.

:class:`SerialChain` is a digit's chain as products of exponentials extracted from the
Pinocchio model (vectorized FK and Jacobians over frames). :class:`PlanarFollower` is the
closed-form glove IK of a split joint followed by three parallel flexion joints;
:func:`refine` the batched damped least squares (position first, then orientation) for the
joints a closed form does not cover (the thumb's rotate joint).
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from coupled_ik import naming
from coupled_ik.errors import ModelError
from coupled_ik.models.glove_profile import joint_digit
from coupled_ik.models.kinematics import KinematicTree
from coupled_ik.models.transforms import log_SO3
from coupled_ik.models.transforms import skew as _skew

__all__ = ["PlanarFollower", "SerialChain", "log_SO3_batch", "refine"]


_BLOCK = 4096
"""Frames per block of :meth:`SerialChain.forward` (its arrays stay in the cache)."""

_KERNEL_BLOCK = 65536
"""Frames per call of the compiled chain (a block of poses of 4 MB between it and ``out``)."""


def _kernel():
    """The compiled kernel module where numba is installed (made ready once), else None."""
    from coupled_ik.ik import batched_warm  # lazy: numba, loaded where a batch runs

    if not batched_warm.ensure_ready():  # numba: compiled or loaded once, under a lock
        return None
    from coupled_ik.ik import batched_kernel  # lazy: as batched_warm

    return batched_kernel


def _rodrigues(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Rotations (N, 3, 3) about a unit ``axis`` (3,) by ``angle`` (N,) rad."""
    K = _skew(axis)
    s = np.sin(angle)[:, None, None]
    c = np.cos(angle)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


def log_SO3_batch(R: np.ndarray) -> np.ndarray:
    """Rotation vectors (N, 3) of rotations (N, 3, 3), robust near 0 and pi."""
    cos = np.clip((np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], -1)
    sin = np.sin(angle)
    factor = np.where(angle < 1e-7, 0.5, angle / (2.0 * np.where(sin > 1e-12, sin, 1.0)))
    out = factor[:, None] * w
    for i in np.flatnonzero(np.pi - angle < 1e-4):
        out[i] = log_SO3(R[i])
    return out


class SerialChain:
    """One digit's chain as products of exponentials in ``glove_base`` (batched numpy FK).

    ``T_base_tip(q) = exp(xi_1 q_1) ... exp(xi_n q_n) T_base_tip(0)``, with ``xi_i`` a rotation
    about ``axes[i]`` through ``points[i]`` (both at the zero configuration, base frame).

    Args:
        joints: joint names, base to tip.
        axes: (n, 3) unit axes; points: (n, 3) points on the axes; tip0: 4x4 tip pose at zero.
        lower, upper: joint limits (rad).
    """

    def __init__(self, joints, axes, points, tip0, lower, upper):
        self.joints = tuple(joints)
        self.axes = np.asarray(axes, dtype=float)
        self.points = np.asarray(points, dtype=float)
        self.tip0 = np.asarray(tip0, dtype=float)
        self.lower = np.asarray(lower, dtype=float)
        self.upper = np.asarray(upper, dtype=float)

    @classmethod
    def from_tree(cls, tree: KinematicTree, digit: str) -> SerialChain:
        """Extract the chain of ``digit`` from a reduced Pinocchio model at its zero posture."""
        model, data = tree.model, tree.model.createData()
        tip = naming.glove_tip_frame(digit)
        fid = model.getFrameId(tip)
        support = [j for j in model.supports[model.frames[fid].parentJoint] if j > 0]
        names = [model.names[j] for j in support]
        wanted = {naming.glove_joint(digit, k) for k in naming.glove_joint_kinds(digit)}
        if set(names) != wanted:
            raise ModelError(
                f"{tip} must hang from exactly the joints {', '.join(sorted(wanted))}, "
                f"found {', '.join(names) or 'none'}",
                path=tree.source,
            )
        q = pin.neutral(model)
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        base = data.oMf[model.getFrameId(tree.base_frame)]
        R_base = base.rotation
        axes, points = [], []
        for jid in support:
            J = pin.getJointJacobian(model, data, jid, pin.LOCAL_WORLD_ALIGNED)
            col = J[:, model.idx_vs[jid]]
            axes.append(R_base.T @ col[3:])
            points.append((base.inverse() * data.oMi[jid]).translation)
        tip0 = (base.inverse() * data.oMf[fid]).homogeneous
        index = [tree.joint_names.index(n) for n in names]
        return cls(names, axes, points, tip0, tree.lower[index], tree.upper[index])

    def forward(
        self, q: np.ndarray, T_base: np.ndarray | None = None, out: np.ndarray | None = None
    ) -> np.ndarray:
        """Tip poses (N, 4, 4) for configurations (N, n) in :attr:`joints` order; beyond a
        block of frames compiled where numba is installed (the ``fast`` extra), the same
        arithmetic (:func:`~coupled_ik.ik.batched_kernel.chain_poses`). ``T_base`` (4, 4):
        the poses premultiplied by it (``T_base @ pose`` per frame, block by block: no
        array of the poses in between); ``out``: an (N, 4, 4) array (any strides) to write
        them into."""
        n = q.shape[0]
        out = np.empty((n, 4, 4)) if out is None else out
        kernel = _kernel() if n > _BLOCK and self.joints else None
        step = _KERNEL_BLOCK if kernel is not None else _BLOCK
        direct = T_base is None and out.flags.c_contiguous
        for a in range(0, n, step):
            b = min(n, a + step)
            o = out[a:b] if direct else np.empty((b - a, 4, 4))
            if kernel is not None:
                self._compiled(kernel, q[a:b], o)
            else:
                self._numpy(q[a:b], o)
            if not direct:
                if T_base is None:
                    out[a:b] = o
                else:
                    np.matmul(T_base, o, out=out[a:b])
        return out

    def _compiled(self, kernel, q: np.ndarray, out: np.ndarray) -> None:
        K = np.array([_skew(a) for a in self.axes])
        KK = np.array([k @ k for k in K])  # as the numpy path squares them
        q = np.ascontiguousarray(q, dtype=float)
        P, tip0 = np.ascontiguousarray(self.points), np.ascontiguousarray(self.tip0)
        kernel.chain_poses(K, KK, P, tip0, q, out)

    def _numpy(self, q: np.ndarray, out: np.ndarray) -> None:
        for a in range(0, q.shape[0], _BLOCK):  # blocks that stay in the cache
            T = self._prefix(q[a : a + _BLOCK], len(self.joints))
            o = out[a : a + _BLOCK]
            for i in range(4):  # T @ tip0, written out (see _prefix)
                for j in range(4):
                    o[:, i, j] = (
                        T[:, i, 0] * self.tip0[0, j]
                        + T[:, i, 1] * self.tip0[1, j]
                        + T[:, i, 2] * self.tip0[2, j]
                        + T[:, i, 3] * self.tip0[3, j]
                    )

    def _prefix(self, q: np.ndarray, k: int) -> np.ndarray:
        """The product of the first ``k`` joint transforms (N, 4, 4), element by element over
        frames: per joint a few dozen (N,) array operations instead of small-matrix products
        (numpy's batched 4x4 ``@`` costs about a microsecond per matrix)."""
        n = q.shape[0]
        Rt: list | None = None  # the product so far: rotation rows, translation (N,) arrays
        tt: list = [0.0, 0.0, 0.0]
        for i in range(k):
            K = _skew(self.axes[i])
            KK = K @ K
            s, v = np.sin(q[:, i]), 1.0 - np.cos(q[:, i])
            R = [[(1.0 if a == b else 0.0) + s * K[a, b] + v * KK[a, b] for b in range(3)]
                 for a in range(3)]  # fmt: skip
            pt = self.points[i]
            t = [pt[a] - (R[a][0] * pt[0] + R[a][1] * pt[1] + R[a][2] * pt[2]) for a in range(3)]
            if Rt is None:
                Rt, tt = R, t
                continue
            tt = [Rt[a][0] * t[0] + Rt[a][1] * t[1] + Rt[a][2] * t[2] + tt[a] for a in range(3)]
            Rt = [[Rt[a][0] * R[0][b] + Rt[a][1] * R[1][b] + Rt[a][2] * R[2][b] for b in range(3)]
                  for a in range(3)]  # fmt: skip
        T = np.zeros((n, 4, 4))
        T[:, 3, 3] = 1.0
        for a in range(3):
            for b in range(3):
                T[:, a, b] = (1.0 if a == b else 0.0) if Rt is None else Rt[a][b]
            T[:, a, 3] = tt[a]
        return T

    def forward_jacobian(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Tip poses (N, 4, 4) and Jacobians (N, 6, n): linear (m/rad) over angular (rad/rad)
        velocity of the tip, both in the base frame."""
        n, m = q.shape[0], len(self.joints)
        T = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
        axes, points = [], []
        for i in range(m):
            axes.append(T[:, :3, :3] @ self.axes[i])
            points.append(np.einsum("nij,j->ni", T[:, :3, :3], self.points[i]) + T[:, :3, 3])
            R = _rodrigues(self.axes[i], q[:, i])
            G = np.broadcast_to(np.eye(4), (n, 4, 4)).copy()
            G[:, :3, :3] = R
            G[:, :3, 3] = self.points[i] - R @ self.points[i]
            T = T @ G
        tip = T @ self.tip0
        p = tip[:, :3, 3]
        J = np.empty((n, 6, m))
        for i in range(m):
            J[:, :3, i] = np.cross(axes[i], p - points[i])
            J[:, 3:, i] = axes[i]
        return tip, J


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


class PlanarFollower:
    """Closed-form glove IK of a split joint followed by three parallel flexion joints.

    The split angle puts the flexion plane through the target position; the target's pitch
    about the flexion axis (exact, independent of the yaw mismatch) fixes the T link's
    orientation and so the T joint position; B and F follow from the circle intersection
    with the elbow on the side fixed at construction (the dorsal arch of the default glove).

    Args:
        chain: the digit's chain; ``split`` indexes the S joint, the next three are B, F, T;
            joints before ``split`` (the thumb's R) are held at values given per solve.

    Raises:
        ValueError: the chain does not have this structure (the caller falls back to DLS).
    """

    def __init__(self, chain: SerialChain, split: int):
        self.chain = chain
        self.split = split
        digit = joint_digit(chain.joints[split])
        expected = tuple(naming.glove_joint(digit, k) for k in ("split", "bend", "f", "t"))
        if chain.joints[split:] != expected:
            raise ValueError(f"expected the joints {', '.join(expected)} after the prefix")
        w_s, w_b, w_f, w_t = chain.axes[split : split + 4]
        tol = 1e-6
        if np.linalg.norm(np.cross(w_b, w_f)) > tol or np.linalg.norm(np.cross(w_b, w_t)) > tol:
            raise ValueError("B, F, T axes are not parallel")
        if abs(float(w_s @ w_b)) > tol:
            raise ValueError("the S axis is not perpendicular to the flexion axis")
        self.w_s = w_s / np.linalg.norm(w_s)
        self.n = w_b / np.linalg.norm(w_b)
        self.sig_f = float(np.sign(w_f @ self.n))
        self.sig_t = float(np.sign(w_t @ self.n))
        self.p_s, p_b, p_f, p_t = chain.points[split : split + 4]
        # every point of an axis projects to the same plane point: l1, l2 are axis distances
        self.e2 = np.cross(self.w_s, self.n)  # forward, in the flexion plane
        self.e1 = np.cross(self.e2, self.n)  # e1 x e2 = n: 2-D angles turn like the joints
        self.tip0 = chain.tip0
        self.b = self._plane(p_b)
        f0 = self._plane(p_f)
        self.t0 = self._plane(p_t)
        self.l1 = float(np.linalg.norm(f0 - self.b))
        self.l2 = float(np.linalg.norm(self.t0 - f0))
        self.ang_f0 = math.atan2(*(f0 - self.b)[::-1])
        self.ang_t0 = math.atan2(*(self.t0 - f0)[::-1])
        self.n_tip = float(self.n @ self.tip0[:3, 3])
        self.v_tip = self.tip0[:3, 3] - p_t  # T joint -> tip at zero
        if self.l1 < 1e-6 or self.l2 < 1e-6:
            raise ValueError("degenerate top bar or rod")
        u0 = self.t0 - self.b
        v0 = self.t0 - self._plane(self.tip0[:3, 3])
        cross = u0[0] * v0[1] - u0[1] * v0[0]
        self.elbow = -1.0 if cross < 0 else 1.0
        lo, hi = chain.lower[split + 3], chain.upper[split + 3]
        self.t_mid = 0.5 * (lo + hi)

    def _plane(self, p: np.ndarray) -> np.ndarray:
        return np.stack([p @ self.e1, p @ self.e2], -1)

    def solve(self, T_target: np.ndarray, prefix: np.ndarray) -> np.ndarray:
        """Joint angles (N, n) for targets (N, 4, 4) in the base frame, prefix joints given."""
        n = T_target.shape[0]
        q = np.zeros((n, len(self.chain.joints)))
        q[:, : self.split] = prefix
        T = T_target
        if self.split:
            T = np.linalg.inv(self.chain._prefix(q, self.split)) @ T_target
        p, R = T[:, :3, 3], T[:, :3, :3]
        # S: the flexion plane through the target
        r = p - self.p_s
        A = r @ self.n
        B = r @ self.e2
        rho = np.hypot(A, B)
        e = self.n_tip - float(self.n @ self.p_s)
        c = np.arccos(np.clip(e / np.maximum(rho, 1e-12), -1.0, 1.0))
        base = np.arctan2(B, A)
        s1, s2 = _wrap(base - c), _wrap(base + c)
        s = np.where(np.abs(s1) <= np.abs(s2), s1, s2)
        R_un = _rodrigues(self.w_s, -s)
        q_pos = np.einsum("nij,nj->ni", R_un, r) + self.p_s
        M = R_un @ R @ self.tip0[:3, :3].T
        nw = np.cross(self.n, self.w_s)
        theta = np.arctan2(-np.einsum("i,nij,j->n", self.w_s, M, nw), self.w_s @ M @ self.w_s)
        # T joint position from the tip and the pitch
        v = _rodrigues(self.n, theta) @ self.v_tip
        t = self._plane(q_pos - v)
        u = t - self.b
        D = np.clip(np.linalg.norm(u, axis=1), abs(self.l1 - self.l2) + 1e-9, self.l1 + self.l2)
        cos_a = (self.l1**2 + D**2 - self.l2**2) / (2.0 * self.l1 * D)
        alpha = np.arccos(np.clip(cos_a, -1.0, 1.0))
        ang_u = np.arctan2(u[:, 1], u[:, 0])
        ang_bf = ang_u + self.elbow * alpha
        f = self.b + self.l1 * np.stack([np.cos(ang_bf), np.sin(ang_bf)], -1)
        t_reach = self.b + D[:, None] * np.stack([np.cos(ang_u), np.sin(ang_u)], -1)
        phi1 = _wrap(ang_bf - self.ang_f0)
        ft = t_reach - f
        phi2 = np.arctan2(ft[:, 1], ft[:, 0]) - self.ang_t0
        k = self.split
        q[:, k] = s
        q[:, k + 1] = phi1
        q[:, k + 2] = self.sig_f * _wrap(phi2 - phi1)
        t_angle = self.sig_t * (theta - phi2)
        q[:, k + 3] = self.t_mid + _wrap(t_angle - self.t_mid)
        return q


def refine(
    chain: SerialChain,
    T: np.ndarray,
    q: np.ndarray,
    max_iterations: int,
    damping: float = 1e-4,
    max_step: float = 0.3,
) -> np.ndarray:
    """Batched damped least squares with task priority: tip position, then orientation.

    Args:
        chain: the digit's chain; T: targets (N, 4, 4); q: seeds (N, n), rad.
        damping: damping of the position pseudo-inverse (m) and of the orientation one (rad).
        max_step: largest joint step per iteration (rad).
    """
    m = q.shape[1]
    eye3 = np.eye(3)
    active = np.ones(q.shape[0], dtype=bool)
    for _ in range(max_iterations):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        qa = q[idx]
        tip, J = chain.forward_jacobian(qa)
        e_p = T[idx, :3, 3] - tip[:, :3, 3]
        e_r = log_SO3_batch(T[idx, :3, :3] @ tip[:, :3, :3].transpose(0, 2, 1))
        Jp, Jr = J[:, :3], J[:, 3:]
        Jp_T = Jp.transpose(0, 2, 1)
        Jp_pinv = Jp_T @ np.linalg.inv(Jp @ Jp_T + damping**2 * eye3)
        dq1 = np.einsum("nij,nj->ni", Jp_pinv, e_p)
        P = np.eye(m) - Jp_pinv @ Jp
        JrP = Jr @ P
        JrP_T = JrP.transpose(0, 2, 1)
        rhs = e_r - np.einsum("nij,nj->ni", Jr, dq1)
        dq2 = np.einsum(
            "nij,nj->ni", JrP_T @ np.linalg.inv(JrP @ JrP_T + (10 * damping) ** 2 * eye3), rhs
        )
        dq = dq1 + np.einsum("nij,nj->ni", P, dq2)
        big = np.abs(dq).max(axis=1, keepdims=True)
        dq *= np.minimum(1.0, max_step / np.maximum(big, 1e-12))
        q_new = np.clip(qa + dq, chain.lower, chain.upper)
        q[idx] = q_new
        moved = np.abs(q_new - qa).max(axis=1)
        active[idx[moved < 1e-9]] = False
    return q
