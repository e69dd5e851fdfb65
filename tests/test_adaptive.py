"""Adaptive estimation (coupled_ik.ik.adaptive): the noise, coupling and live estimates on the
real PlaCo solver, and the per-finger coupling sigmas they need."""

from __future__ import annotations

import math

import numpy as np
import pytest

from benchmarks.accuracy_session import natural_free_motion
from coupled_ik.errors import CoupledIKError
from coupled_ik.eval.scenario import Scenario
from coupled_ik.ik import BatchedSolver, CoupledSolver, Estimator
from coupled_ik.ik import adaptive as ad
from coupled_ik.ik.adaptive_residuals import resolution
from coupled_ik.ik.adaptive_use import RunningNoise
from coupled_ik.ik.coupling import Coupling
from coupled_ik.models.hand import HandModel
from coupled_ik.sim import motion as synth

RATE = 100.0


@pytest.fixture(scope="module")
def hand() -> HandModel:
    return HandModel.default("right")


def _targets(hand, q, pos_mm, ori_deg, seed=3):
    sc = Scenario.from_postures(
        "t", hand, q, position_noise_mm=pos_mm, orientation_noise_deg=ori_deg, seed=seed
    )
    return {d: np.stack([f[d] for f in sc.frames]) for d in hand.digits}


@pytest.fixture(scope="module")
def free(hand):
    return natural_free_motion(hand, duration=3.0, rate=RATE, seed=1).q


def test_per_finger_sigmas_reach_the_solver(hand, free):
    """A coupling stiff on the index only pulls the index's DIP to its ratio line, not the
    middle finger's."""
    T = _targets(hand, free[:60], 3.0, 8.0)
    stiff = Coupling(sigma_deg={"index": 0.5}, robust=None)
    assert stiff.sigmas()["middle"] == 15.0 and stiff.per_finger
    q = CoupledSolver(hand, coupling=stiff).solve_trajectory(T, q0=free[0], rate_hz=RATE).q
    names = hand.joint_names
    e = {
        f: np.abs(
            q[:, names.index(f"{f}_distal_joint")] - 2 / 3 * q[:, names.index(f"{f}_middle_joint")]
        ).max()
        for f in ("index", "middle")
    }
    assert e["index"] < math.radians(1.5) < e["middle"]
    with pytest.raises(CoupledIKError, match="per finger"):
        _ = stiff.weight
    with pytest.raises(CoupledIKError, match="sigma_deg for ring"):
        Coupling(sigma_deg={"ring": 0.0})


def test_noise_estimate_orders_noise_levels(hand, free):
    """The estimate from residuals follows the true noise: 4x the noise, a larger estimate of
    each sigma, and within a factor 2 of the truth."""
    found = {}
    for pos_mm, ori_deg in ((0.5, 1.0), (2.0, 4.0)):
        T = _targets(hand, free, pos_mm, ori_deg)
        est = Estimator()
        q = CoupledSolver(hand, estimator=est).solve_trajectory(T, q0=free[0], rate_hz=RATE).q
        found[pos_mm] = ad.estimate_noise(ad.residuals(hand, T, q, est, rate_hz=RATE), est)
    lo, hi = found[0.5], found[2.0]
    assert 0.25 < lo.sigma_position_mm < 1.0 and 1.0 < hi.sigma_position_mm < 4.0
    assert 2.0 < hi.sigma_yaw_deg < 8.0 and lo.sigma_yaw_deg < 2.0
    assert hi.sigma_orientation_deg > 2 * lo.sigma_orientation_deg


def test_noise_estimate_is_robust_to_bad_frames(hand, free):
    """A tenth of the frames with a fingertip 15 mm off moves the position sigma by < 30 %."""
    T = _targets(hand, free, 1.0, 2.0)
    bad = {d: T[d].copy() for d in T}
    for d in bad:
        bad[d][::10, :3, 3] += 0.015
    out = []
    for targets in (T, bad):
        q = CoupledSolver(hand).solve_trajectory(targets, q0=free[0], rate_hz=RATE).q
        res = ad.residuals(hand, targets, q, Estimator(), rate_hz=RATE)
        out.append(ad.estimate_noise(res, Estimator()).sigma_position_mm)
    assert out[1] < 1.3 * out[0]


def test_coupling_spread_tightens_on_coupled_and_widens_on_decoupled(hand):
    """Grasps (DIP = r PIP) give a tighter learned spread than free motion with independent
    DIP and PIP, finger by finger on average."""
    spreads = {}
    motions = {
        "coupled": synth.power_grasp(hand, n_grasps=2, rate=RATE, seed=4).q,
        "decoupled": synth.free_motion(hand, duration=5.0, rate=RATE, seed=4).q,
    }
    for name, q_true in motions.items():
        T = _targets(hand, q_true, 0.5, 1.0)
        q = CoupledSolver(hand).solve_trajectory(T, q0=q_true[0], rate_hz=RATE).q
        c = ad.estimate_coupling(ad.residuals(hand, T, q, Estimator(), rate_hz=RATE))
        spreads[name] = np.mean(list(c.sigmas().values()))
    assert spreads["coupled"] < 10.0 < spreads["decoupled"]


def test_adapt_holds_fixed_values_and_reports_passes(hand, free):
    T = _targets(hand, free[:120], 2.0, 4.0)
    out = ad.adapt(
        lambda e: CoupledSolver(hand, estimator=e),
        hand,
        T,
        q0=free[0],
        rate_hz=RATE,
        fixed=("coupling", "motion"),
    )
    assert out.estimator.coupling == Estimator().coupling
    assert out.estimator.sigma_motion_deg == "auto"
    assert out.estimator.sigma_position_mm > 1.0  # noisier than the prior's 1 mm
    assert 2 <= out.passes <= 4 and len(out.history) == out.passes
    assert np.isfinite(out.trajectory.q).all()
    with pytest.raises(CoupledIKError, match="fixed must name"):
        ad.adapt(lambda e: CoupledSolver(hand, estimator=e), hand, T, fixed=("sigma",))


def test_running_noise_warms_up_and_floors(hand, free):
    T = _targets(hand, free[:80], 2.0, 4.0)
    live = RunningNoise(hand, warm_up=40, floor=0.5)
    solver = CoupledSolver(hand)
    q = free[0]
    for i in range(80):
        frame = {d: T[d][i] for d in T}
        q = solver.solve(frame, q, rate_hz=RATE).q_array
        live.update(frame, q)
        if i == 20:
            assert live.estimator() == Estimator()  # still the prior during the warm-up
    est = live.estimator()
    assert est.sigma_position_mm > 1.0 and est.sigma_yaw_deg < 30.0
    exact = RunningNoise(hand, warm_up=10, floor=0.5)
    for i in range(20):
        T_exact = hand.fingertip_frames(free[i])
        exact.update(T_exact, free[i])
    assert exact.estimator().sigma_position_mm == pytest.approx(0.5)  # the floor: 0.5 x 1 mm


def test_solve_learns_noise_and_coupling_and_says_what(tmp_path, capsys):
    from coupled_ik.cli.app import main

    rec = tmp_path / "grasp.csv"
    assert main(["simulate", "-o", str(rec), "--motion", "grasp", "--noise-deg", "2"]) == 0
    capsys.readouterr()
    out = tmp_path / "out.csv"
    args = ["solve", str(rec), "-o", str(out), "--no-progress"]
    assert main([*args, "--noise", "auto", "--coupling", "auto"]) == 0
    text = capsys.readouterr().out
    assert "learned from the recording: noise: fingertip position" in text
    assert "coupling DIP = r PIP" in text and "index 0." in text and out.exists()
    assert main([*args, "--noise", "1.5,3", "--coupling", "8"]) == 0
    assert "learned" not in capsys.readouterr().out
    assert main([*args, "--noise", "1.5"]) == 2
    assert "--noise: expected auto or MM,DEG" in capsys.readouterr().err
    assert main([*args, "--coupling", "8", "--coupling-sigma", "9"]) == 2
    assert main([*args, "--solver", "dls", "--noise", "auto"]) == 2


def test_commands_without_a_recording_refuse_auto(hand):
    import argparse

    from coupled_ik.cli import common

    p = argparse.ArgumentParser()
    common.add_solver_arguments(p)
    args = p.parse_args(["--noise", "auto"])
    with pytest.raises(CoupledIKError, match="--noise auto: only solve learns it"):
        common.make_solver(args, hand)
    assert common.make_solver(args, hand, adaptive=True).estimator == Estimator()
    args = p.parse_args(["--noise", "2,3", "--coupling", "6"])
    est = common.make_solver(args, hand).estimator
    assert (est.sigma_position_mm, est.sigma_orientation_deg) == (2.0, 3.0)
    assert est.coupling.sigma_deg == 6.0


def test_residuals_are_the_fingertips_own(hand, free):
    """The residuals (every frame and digit at once, with the closed-form chains) are FK of
    the solution minus the target, frame by frame, and the leverages lie in [0, 1]."""
    T = _targets(hand, free[:40], 1.0, 2.0)
    q = CoupledSolver(hand).solve_trajectory(T, q0=free[0], rate_hz=RATE).q
    res = ad.residuals(hand, T, q, Estimator(), rate_hz=RATE)
    digits = hand.digits
    for i in (0, 17, 39):
        F = hand.fingertip_frames(q[i])
        for k, d in enumerate(digits):
            got = res.position[i * len(digits) + k]
            np.testing.assert_allclose(got, F[d][:3, 3] - T[d][i][:3, 3], atol=1e-12)
    assert (res.position_leverage >= 0).all() and (res.orientation_leverage <= 1).all()


def test_adapt_learns_on_windows_then_solves_every_frame_once(hand, free):
    """With ``learn_frames`` the learning passes solve windows of consecutive frames (the
    first at frame 0, about the budget in all) and one last pass solves every frame."""
    valid = np.ones(len(free), dtype=bool)
    mask = ad.learning_frames(valid, 100, RATE)
    assert mask[0] and 90 <= mask.sum() <= 110 and not mask.all()
    assert ad.learning_frames(valid, 10**6, RATE) is valid
    T = _targets(hand, free, 2.0, 4.0)
    solved = []

    class Counting(CoupledSolver):
        def solve_trajectory(self, targets, valid=None, **kw):
            solved.append(len(targets["index"]) if valid is None else int(np.sum(valid)))
            return super().solve_trajectory(targets, valid, **kw)

    out = ad.adapt(
        lambda e: Counting(hand, estimator=e), hand, T, q0=free[0], rate_hz=RATE, learn_frames=100
    )
    assert solved[-1] == len(free) and all(n == mask.sum() for n in solved[:-1])
    assert out.passes == len(solved) and np.isfinite(out.trajectory.q).all()
    assert out.estimator.sigma_position_mm > 1.0  # noisier than the prior's 1 mm


def test_a_finger_the_coupling_does_not_explain_is_left_uncoupled(hand):
    """Free motion (DIP independent of PIP): fingers whose learned coupling explains less than
    half of their DIP's variance get no coupling (an infinite spread); grasps keep theirs."""
    for q_true, off in (
        (synth.free_motion(hand, duration=5.0, rate=RATE, seed=4).q, True),
        (synth.power_grasp(hand, n_grasps=2, rate=RATE, seed=4).q, False),
    ):
        T = _targets(hand, q_true, 0.5, 1.0)
        q = CoupledSolver(hand).solve_trajectory(T, q0=q_true[0], rate_hz=RATE).q
        c = ad.estimate_coupling(ad.residuals(hand, T, q, Estimator(), rate_hz=RATE))
        assert any(math.isinf(s) for s in c.sigmas().values()) == off


def test_resolution_sees_white_target_noise_and_floors_a_cold_adapt(hand, free):
    exact = _targets(hand, free, 0.0, 0.0)
    assert resolution(exact)[0] < 0.1  # smooth motion at 100 frames/s: no noise seen
    noisy = _targets(hand, free, 1.0, 2.0)
    sp, so = resolution(noisy)
    assert sp == pytest.approx(1.0, rel=0.15) and so[0] == pytest.approx(2.0, rel=0.15)
    # a cold solve's fit absorbs the position noise: the learned sigma is at least the
    # data's resolution, and near the truth
    res = ad.adapt(lambda e: BatchedSolver(hand, estimator=e), hand, noisy, cold=True, rate_hz=RATE)
    assert sp <= res.estimator.sigma_position_mm < 1.3
    # so does a warm solve without a temporal prior: nothing ties a frame to the others
    free_est = Estimator(sigma_motion_deg=None)
    res = ad.adapt(
        lambda e: BatchedSolver(hand, estimator=e),
        hand,
        noisy,
        estimator=free_est,
        q0=free[0],
        rate_hz=RATE,
    )
    assert sp <= res.estimator.sigma_position_mm < 1.3


def test_noise_scale_leaves_out_the_residuals_the_fit_absorbed():
    rng = np.random.default_rng(0)
    h = np.r_[np.full(2000, 0.5), np.full(8000, 0.97)]  # most residuals nearly absorbed
    r = rng.normal(size=h.size) * np.sqrt(1.0 - h) * 2.0  # sigma 2: E[r^2] = sigma^2 (1 - h)
    assert ad.robust_scale(r, h) == pytest.approx(2.0, rel=0.05)
    # with too few left below the cap, all of them, capped: an underestimate
    assert ad.robust_scale(r[1995:], h[1995:]) < 1.5


def test_coupling_weights_as_arrays_are_the_couplings_own():
    """The IRLS weights of an array of residuals (the adaptive residuals' every frame at
    once) are ``Coupling.irls_weight`` of each residual: Cauchy, Huber, Gaussian, a finger
    without."""
    e = np.radians(np.r_[-40.0, -3.0, 0.0, 0.5, 2.0, 7.5, 60.0])
    sigmas = {"index": 6.0, "middle": 15.0, "ring": 30.0, "little": math.inf}
    for robust in ("cauchy", "huber", None):
        c = Coupling(ratio=0.7, sigma_deg=sigmas, robust=robust)
        for f in sigmas:
            want = [c.irls_weight(float(x), f) for x in e]
            assert c.irls_weight(e, f).tolist() == want


def test_residuals_of_one_digit_are_its_rows_of_all(hand, free):
    """The digits' residuals, computed together, are each digit's own: a recording of the
    index alone gives the index's rows of the five digits' residuals and leverages."""
    T = _targets(hand, free[:30], 1.0, 2.0)
    q = CoupledSolver(hand).solve_trajectory(T, q0=free[0], rate_hz=RATE).q
    every = ad.residuals(hand, T, q, Estimator(), rate_hz=RATE)
    alone = ad.residuals(hand, {"index": T["index"]}, q, Estimator(), rate_hz=RATE)
    k, n = hand.digits.index("index"), len(hand.digits)
    np.testing.assert_allclose(alone.position, every.position[k::n], rtol=1e-12, atol=1e-15)
    for a, b in (
        (alone.orientation_leverage, every.orientation_leverage[k::n]),
        (alone.dip_sd["index"], every.dip_sd["index"]),
        (alone.coupling_var["index"], every.coupling_var["index"]),
    ):
        np.testing.assert_allclose(a, b, rtol=1e-12)
