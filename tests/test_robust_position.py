"""The Huber loss on the fingertip position (CoupledSolver's position_huber, and QPSolver's)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from coupled_ik.errors import CoupledIKError
from coupled_ik.ik import DEFAULT_POSITION_HUBER, CoupledSolver
from coupled_ik.ik.qp import QPSolver
from coupled_ik.models.transforms import make_T


def _dip_bend(hand, shift):
    """The index with the DIP at 45 deg, its fingertip target moved by ``shift`` (m, palm)."""
    q = np.zeros(len(hand.joint_names))
    q[hand.joint_names.index("index_distal_joint")] = math.radians(45)
    T = hand.fingertip_frames(q)["index"]
    return q, {"index": make_T(T[:3, :3], T[:3, 3] + np.asarray(shift))}


@pytest.mark.parametrize("shift", [[0.0, 0.006, 0.0], [0.0, 0.0, 0.006], [0.0, 0.0, -0.006]])
def test_an_unreachable_fingertip_keeps_the_orientation_s_say(right_hand, shift):
    # 6 mm off where the straight-PIP finger can reach (the MCP and PIP at their 0 limits):
    # the Gaussian position trades the DIP for the distance, the Huber one much less
    q, targets = _dip_bend(right_hand, shift)
    i_dip = right_hand.joint_names.index("index_distal_joint")
    err = {}
    for ph in (None, DEFAULT_POSITION_HUBER):
        for solver in (CoupledSolver, QPSolver):
            sol = solver(right_hand, position_huber=ph, sigma_motion_deg=None).solve(targets, q)
            err[(ph, solver)] = abs(math.degrees(sol.q_array[i_dip] - q[i_dip]))
        # the two backends minimize the same objective
        assert err[(ph, CoupledSolver)] == pytest.approx(err[(ph, QPSolver)], abs=0.05)
    assert err[(DEFAULT_POSITION_HUBER, CoupledSolver)] < 0.7 * err[(None, CoupledSolver)]


def test_a_reachable_fingertip_is_not_affected(right_hand):
    # 6 mm palmar: reachable by flexing the PIP, the residual vanishes, so does the difference
    q, targets = _dip_bend(right_hand, [0.0, -0.006, 0.0])
    a = CoupledSolver(right_hand, sigma_motion_deg=None).solve(targets, q)
    b = CoupledSolver(right_hand, sigma_motion_deg=None, position_huber=None).solve(targets, q)
    assert a.tip_position_error["index"] < 1e-3  # below the knee (1.3 mm)
    np.testing.assert_allclose(a.q_array, b.q_array, atol=1e-5)


def test_the_cost_is_huber_beyond_the_knee(right_hand):
    _, targets = _dip_bend(right_hand, [0.0, 0.0, 0.01])
    q = np.zeros(len(right_hand.joint_names))
    qp = QPSolver(right_hand, coupling=None, sigma_motion_deg=None, regularization=0.0)
    gauss = QPSolver(
        right_hand, coupling=None, sigma_motion_deg=None, regularization=0.0, position_huber=None
    )
    c_h, c_g = qp.cost(targets, q), gauss.cost(targets, q)
    e = np.linalg.norm(right_hand.fingertip_frames(q)["index"][:3, 3] - targets["index"][:3, 3])
    k, w = 1.345e-3, 1e6
    assert c_g - c_h == pytest.approx(w * e**2 - w * (2 * k * e - k * k), rel=1e-9)


@pytest.mark.parametrize("bad", [0.0, -1.0, math.inf, math.nan])
def test_bad_knees_are_refused(right_hand, bad):
    for solver in (CoupledSolver, QPSolver):
        with pytest.raises(CoupledIKError, match="position_huber must be > 0 and finite"):
            solver(right_hand, position_huber=bad)
