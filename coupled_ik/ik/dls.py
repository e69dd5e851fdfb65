"""The KDL-style baseline: damped least squares on the 6-D fingertip pose, no coupling.

What the paper used through MoveIt: per digit chain, Newton-Raphson iterations with a
(damped) pseudo-inverse of the 6 x 4 fingertip Jacobian, position (m) and orientation (rad)
errors weighted equally, joint limits ignored (``limits="ignore"``, KDL's ``ChainIkSolverPos_NR``)
or clamped after every step (``limits="clamp"``, like ``ChainIkSolverPos_NR_JL``).
"""

from __future__ import annotations

import time
from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from coupled_ik.errors import CoupledIKError
from coupled_ik.ik.base import Solution, Solver, Targets, seed_configuration
from coupled_ik.models.hand import HandModel
from coupled_ik.models.naming import DIGITS


class DLSSolver(Solver):
    """Unconstrained damped least squares on the fingertip pose (a KDL-style baseline).

    Args:
        hand: the hand model.
        damping: Levenberg damping lambda (m or rad); KDL's NR solver uses an undamped
            pseudo-inverse, a small lambda keeps straight fingers from blowing up.
        limits: ``"clamp"`` (clip to the limits after every step) or ``"ignore"``.
        max_iterations: Newton steps at most (KDL's default is 100).
        eps: stop when the 6-D error norm of every digit is below this (KDL's 1e-6 default).
        reach_tolerance_mm: fingertip error (mm) above which a solve is not ``converged``.
    """

    name = "dls"

    def __init__(
        self,
        hand: HandModel,
        *,
        damping: float = 1e-3,
        limits: str = "clamp",
        max_iterations: int = 100,
        eps: float = 1e-6,
        reach_tolerance_mm: float = 3.0,
    ):
        super().__init__(hand, reach_tolerance_mm)
        if limits not in ("clamp", "ignore"):
            raise CoupledIKError(f"DLSSolver: limits must be 'clamp' or 'ignore', got {limits!r}")
        if damping < 0 or max_iterations < 1 or not eps > 0:
            raise CoupledIKError("DLSSolver: damping >= 0, max_iterations >= 1, eps > 0 required")
        self.damping = float(damping)
        self.limits = limits
        self.max_iterations = int(max_iterations)
        self.eps = float(eps)
        self._seed = seed_configuration(hand)

    def solve(
        self, targets: Targets, q0: Mapping[str, float] | np.ndarray | None = None
    ) -> Solution:
        t0 = time.perf_counter()
        targets = self._check_targets(targets)
        hand = self.hand
        q = self._seed.copy() if q0 is None else hand.vector(q0).astype(float).copy()
        digits = [d for d in DIGITS if d in targets]
        frame_index = {d: i for i, d in enumerate(DIGITS)}
        lam2 = self.damping**2
        iterations = 0
        done = not digits
        while not done and iterations < self.max_iterations:
            iterations += 1
            poses, jacs = hand.tree.frame_jacobians(q)
            worst = 0.0
            for d in digits:
                T, Tg = poses[frame_index[d]], targets[d]
                e = np.concatenate([Tg[:3, 3] - T[:3, 3], pin.log3(Tg[:3, :3] @ T[:3, :3].T)])
                worst = max(worst, float(np.linalg.norm(e)))
                idx = self._digit_index[d]
                J = jacs[frame_index[d]][:, idx]
                dq = J.T @ np.linalg.solve(J @ J.T + lam2 * np.eye(6), e)
                q[idx] += dq
            if self.limits == "clamp":
                q = hand.clip(q)
            done = worst < self.eps
        pos, rot, lim = self._quality(q, targets)
        converged = max(pos.values(), default=0.0) <= self.reach_tolerance
        return Solution(
            q_array=q,
            joint_names=hand.joint_names,
            converged=bool(converged),
            iterations=iterations,
            tip_position_error=pos,
            tip_orientation_error=rot,
            at_limits=lim,
            solve_time=time.perf_counter() - t0,
        )
