"""The batched backend: its kinematics, its QP and its answers against the PlaCo path."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from benchmarks.accuracy import SIZES
from benchmarks.accuracy_session import session_scenarios
from coupled_ik.errors import CoupledIKError
from coupled_ik.ik import CoupledSolver, Estimator
from coupled_ik.ik.base import Trajectory
from coupled_ik.ik.batched import BatchedSolver, batch_backend, unsupported
from coupled_ik.ik.batched_kinematics import DigitChains, forward, log3
from coupled_ik.ik.batched_qp import box_qp
from coupled_ik.ik.coupled import DEFAULT_TOLERANCE
from coupled_ik.ik.coupling import Coupling
from coupled_ik.ik.sequence import solve_sequence
from coupled_ik.models.glove import GloveModel, default_alignment
from coupled_ik.models.hand import HandModel
from coupled_ik.naming import DIGITS
from coupled_ik.pipeline.batch import Pipeline


@pytest.fixture(scope="module")
def hand() -> HandModel:
    return HandModel.default("right")


@pytest.fixture(scope="module")
def scenarios():
    """The accuracy benchmark's quick session (every 10th frame): clean and 2 deg noise."""
    size = SIZES["quick"]
    _, _, scs = session_scenarios(size, [size["step"]], [0.0, 2.0])
    return list(scs.values())


def _arrays(scenario):
    frames = scenario.frames
    valid = np.array([f is not None for f in frames])
    digits = list(next(f for f in frames if f is not None))
    eye = np.eye(4)
    targets = {d: np.stack([eye if f is None else f[d] for f in frames]) for d in digits}
    return targets, valid, digits


def _check_agreement(a: Trajectory, b: Trajectory, p99_deg: float, max_deg: float):
    both = a.converged & b.converged
    assert both.sum() >= 0.95 * max(a.converged.sum(), 1)
    diff = np.degrees(np.abs(a.q - b.q))[both]
    assert np.percentile(diff, 99) <= p99_deg
    assert diff.max() <= max_deg


def test_fk_and_jacobians_match_the_hand_model_and_finite_differences(hand):
    chains = DigitChains(hand)
    rng = np.random.default_rng(1)
    q = rng.uniform(hand.lower, hand.upper, size=(20, len(hand.joint_names)))
    for k in range(len(DIGITS)):
        qd = q[:, chains.index[k]]
        P = np.broadcast_to(chains.placements[k], (20, 5, 4, 4))
        U = np.broadcast_to(chains.axes[k], (20, 4, 3))
        p, R, Jv, Jw = forward(P, U, qd)
        for i in range(20):
            poses, jacs = hand.tree.frame_jacobians(q[i])
            T, J = poses[k], jacs[k][:, chains.index[k]]
            np.testing.assert_allclose(p[i], T[:3, 3], atol=1e-12)
            np.testing.assert_allclose(R[i], T[:3, :3], atol=1e-12)
            np.testing.assert_allclose(Jv[i], J[:3], atol=1e-12)
            np.testing.assert_allclose(Jw[i], J[3:], atol=1e-12)
        h = 1e-6
        for j in range(4):
            dq = np.zeros(4)
            dq[j] = h
            p1, R1, _, _ = forward(P, U, qd + dq, jacobian=False)
            p0, R0, _, _ = forward(P, U, qd - dq, jacobian=False)
            np.testing.assert_allclose((p1 - p0) / (2 * h), Jv[:, :, j], atol=1e-8)
            w = log3(R1 @ np.transpose(R0, (0, 2, 1))) / (2 * h)  # world-frame rate
            np.testing.assert_allclose(w, Jw[:, :, j], atol=1e-7)


def test_log3_inverts_rotations_up_to_pi():
    from coupled_ik.ik.batched_kinematics import rotations

    rng = np.random.default_rng(2)
    axes = rng.normal(size=(200, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = np.concatenate([rng.uniform(0, np.pi, 190), np.pi - np.logspace(-9, -3, 10)])
    v = log3(rotations(axes, angles))
    np.testing.assert_allclose(v, axes * angles[:, None], atol=1e-6)


def test_box_qp_is_the_exact_minimizer():
    rng = np.random.default_rng(3)
    m, n = 300, 4
    B = rng.normal(size=(m, n, n))
    H = B @ np.transpose(B, (0, 2, 1)) + 1e-3 * np.eye(n)
    g = rng.normal(size=(m, n)) * 3.0
    lo = -rng.uniform(0, 1, size=(m, n))
    hi = rng.uniform(0, 1, size=(m, n))
    lo[:20, 0] = 0.0  # a posture at a limit
    x = box_qp(H, g, lo, hi)
    assert np.all(x >= lo) and np.all(x <= hi)

    def f(i, y):
        return 0.5 * y @ H[i] @ y - g[i] @ y

    for i in range(m):  # brute force: every pattern of free / at lower / at upper
        best = np.inf
        for pattern in itertools.product((0, 1, 2), repeat=n):
            free = np.array([p == 0 for p in pattern])
            y = np.where(np.array(pattern) == 1, lo[i], hi[i])
            if free.any():
                F = np.flatnonzero(free)
                rhs = g[i][F] - H[i][np.ix_(F, ~free)] @ y[~free]
                y[F] = np.linalg.solve(H[i][np.ix_(F, F)], rhs)
            if np.all(y >= lo[i] - 1e-12) and np.all(y <= hi[i] + 1e-12):
                best = min(best, f(i, y))
        assert f(i, x[i]) <= best + 1e-9 * (1 + abs(best))


def test_warm_and_cold_answers_are_placos(hand, scenarios):
    placo, batched = CoupledSolver(hand), BatchedSolver(hand, chunk_frames=10**6)
    for sc in scenarios:
        targets, valid, digits = _arrays(sc)
        a = placo.solve_trajectory(targets, valid, q0=sc.q0, rate_hz=sc.rate_hz)
        b = batched.solve_trajectory(targets, valid, q0=sc.q0, rate_hz=sc.rate_hz)
        _check_agreement(a, b, 1e-6, 1e-4)
        assert np.mean(a.iterations == b.iterations) > 0.99
        assert np.mean(a.converged == b.converged) > 0.99
        cold = Trajectory.empty(len(valid), hand.joint_names, digits)
        for i in np.flatnonzero(valid):
            cold.record(i, placo.solve({d: targets[d][i] for d in digits}))
        _check_agreement(cold, batched.solve_cold(targets, valid), 1e-6, 1e-4)


def test_chunks_with_lead_ins_agree_with_one_stream(hand, scenarios):
    sc = scenarios[1]  # the noisy one
    targets, valid, _ = _arrays(sc)
    one = BatchedSolver(hand, chunk_frames=10**6).solve_trajectory(targets, valid, q0=sc.q0)
    # lead-ins from the first frame start where the stream does: the same numbers
    chunked = BatchedSolver(hand, chunk_frames=40).solve_trajectory(targets, valid, q0=sc.q0)
    _check_agreement(one, chunked, 1e-9, 1e-6)
    # a cold-started lead-in: the chunk starts near where the stream is, not at it (the
    # temporal prior remembers); 30 frames at 10 Hz here
    short = BatchedSolver(hand, chunk_frames=50, lead_in=30)
    split = short.solve_trajectory(targets, valid, q0=sc.q0)
    assert np.array_equal(split.q[:50], one.q[:50])
    _check_agreement(one, split, 0.5, 5.0)


def test_one_frame_is_placos(hand, scenarios):
    sc = scenarios[1]
    placo, batched = CoupledSolver(hand), BatchedSolver(hand)
    q = sc.q0
    for frame in sc.frames[:30]:
        if frame is None:
            continue
        a, b = placo.solve(frame, q), batched.solve(frame, q)
        np.testing.assert_allclose(a.q_array, b.q_array, atol=1e-9)
        assert a.converged == b.converged and a.iterations == b.iterations
        for d in frame:
            assert b.tip_position_error[d] == pytest.approx(a.tip_position_error[d], abs=1e-9)
        q = a.q_array


def test_estimator_settings_are_followed(hand, scenarios):
    sc = scenarios[1]
    targets, valid, _ = _arrays(sc)
    valid[50:53] = False  # a gap: the prior widens across it
    est = Estimator(
        coupling=Coupling(ratio=0.7, sigma_deg=20.0, robust="huber", scale=1.0),
        sigma_position_mm=2.0,
        position_huber=None,
        sigma_roll_deg=float("inf"),
        sigma_motion_deg=3.0,
    )
    for e in (est, dataclasses.replace(est, coupling=None, sigma_motion_deg=None)):
        a = CoupledSolver(hand, estimator=e).solve_trajectory(targets, valid, q0=sc.q0)
        b = BatchedSolver(hand, estimator=e).solve_trajectory(targets, valid, q0=sc.q0)
        _check_agreement(a, b, 1e-6, 1e-4)


def test_what_it_does_not_support_is_refused(hand):
    @dataclasses.dataclass(frozen=True)
    class Adaptive(Estimator):
        noise_from_residuals: bool = False

    assert unsupported(Adaptive()) is None  # an unknown field at its default changes nothing
    assert "noise_from_residuals" in unsupported(Adaptive(noise_from_residuals=True))
    with pytest.raises(CoupledIKError, match="does not support the estimator setting"):
        BatchedSolver(hand, estimator=Adaptive(noise_from_residuals=True))
    with pytest.raises(CoupledIKError, match="predict"):
        BatchedSolver(hand).solve_trajectory({"index": np.tile(np.eye(4), (3, 1, 1))}, predict=True)
    with pytest.raises(CoupledIKError, match="profile"):
        BatchedSolver(HandModel(hand.urdf))
    from coupled_ik.ik import DLSSolver

    with pytest.raises(CoupledIKError, match="not 'dls'"):
        batch_backend(DLSSolver(hand), "batched")
    with pytest.raises(CoupledIKError, match="unknown backend"):
        batch_backend(CoupledSolver(hand), "fast")


def test_pipeline_backend(hand, tmp_path):
    from coupled_ik.io.recordings import Recording
    from coupled_ik.sim import motion as synth
    from coupled_ik.sim.motion import simulate_recording

    glove = GloveModel.default("right")
    m = synth.power_grasp(hand, n_grasps=1, seed=0)
    cols = simulate_recording(hand, glove, default_alignment("right"), m, noise=0.01, seed=1)
    t = cols.pop("time")
    rec = Recording(t, cols)
    solver = CoupledSolver(hand)
    ref, _ = Pipeline(hand, glove, solver, backend="placo").solve_recording(rec)
    pipe = Pipeline(hand, glove, solver, backend="batched")
    out, summary = pipe.solve_recording(rec)
    assert summary.valid == len(rec)
    for name in hand.joint_names:
        np.testing.assert_allclose(out[name], ref[name], atol=1e-8)
    pipe.alignment_tracker = True
    with pytest.raises(CoupledIKError, match="alignment tracking"):
        pipe.solve_recording(rec)
    auto = Pipeline(hand, glove, solver)  # the default: batched where it is exact
    assert auto.backend == "auto" and isinstance(auto.batch_solver, BatchedSolver)
    assert auto.backend_for() == "batched" and auto.backend_for(tracking=True) == "placo"
    got, _ = auto.solve_recording(rec)
    for name in hand.joint_names:
        assert np.array_equal(got[name], out[name]), name  # the batched numbers exactly
    auto.alignment_tracker = True  # tracking: PlaCo frame by frame, not refused
    tracked, _ = auto.solve_recording(rec)
    assert auto.backend_for() == "placo" and np.isfinite(tracked[hand.joint_names[0]]).all()


def test_auto_backend_is_batched_only_where_it_is_exact(hand, monkeypatch):
    """``auto`` batches the coupled solver with what BatchedSolver solves, on a hand from a
    profile, with the compiled kernel; anything else is solved by the solver as given (never
    approximated; without numba PlaCo's loop is faster than the numpy lockstep)."""
    from coupled_ik.ik import DLSSolver
    from coupled_ik.ik import batched as batched_module

    pytest.importorskip("numba", reason="numba: pip install -e '.[test]' (the fast extra)")
    placo = CoupledSolver(hand)
    assert isinstance(batch_backend(placo), BatchedSolver)  # the default: auto
    with monkeypatch.context() as m:
        m.setattr(batched_module, "_compiled_kernel", lambda: False)
        assert batch_backend(placo) is placo
        assert batch_backend(placo, "batched").kernel == "numpy"  # asked for: the numpy path
    dls = DLSSolver(hand)
    assert batch_backend(dls, "auto") is dls
    foreign = CoupledSolver(HandModel(hand.urdf))  # no profile: no closed-form seed
    assert batch_backend(foreign, "auto") is foreign
    with pytest.raises(CoupledIKError, match="profile"):
        batch_backend(foreign, "batched")

    @dataclasses.dataclass(frozen=True)
    class Adaptive(Estimator):
        noise_from_residuals: bool = False

    adaptive = CoupledSolver(hand, estimator=Adaptive(noise_from_residuals=True))
    assert batch_backend(adaptive, "auto") is adaptive


def test_compiled_kernel_is_the_numpy_path(hand, scenarios):
    """The numba kernel (the fast extra, installed by the test extra) gives the numpy
    lockstep's numbers: warm with a gap and chunks, and cold (converged frames)."""
    pytest.importorskip("numba", reason="numba: pip install -e '.[test]' (the fast extra)")
    for sc in scenarios:
        targets, valid, _ = _arrays(sc)
        valid[50:53] = False
        kw = dict(chunk_frames=50, lead_in=30)
        a = BatchedSolver(hand, kernel="numpy", **kw)
        b = BatchedSolver(hand, kernel="numba", **kw)
        ta = a.solve_trajectory(targets, valid, q0=sc.q0, rate_hz=sc.rate_hz)
        tb = b.solve_trajectory(targets, valid, q0=sc.q0, rate_hz=sc.rate_hz)
        np.testing.assert_allclose(ta.q, tb.q, atol=1e-9)
        assert np.array_equal(ta.iterations, tb.iterations)
        assert np.array_equal(ta.converged, tb.converged)
        for d in ta.tip_position_error:
            np.testing.assert_allclose(
                ta.tip_position_error[d], tb.tip_position_error[d], atol=1e-12
            )
        ca, cb = a.solve_cold(targets, valid), b.solve_cold(targets, valid)
        assert np.array_equal(ca.converged, cb.converged)
        both = ca.converged & cb.converged
        np.testing.assert_allclose(ca.q[both], cb.q[both], atol=1e-9)


def test_solve_command_backend(tmp_path):
    """``coupled-ik solve --backend batched`` writes PlaCo's angles; a solver it cannot batch
    is a one-line error with exit code 2."""
    import subprocess
    import sys

    from coupled_ik.io.recordings import read_table

    def cli(*args):
        cmd = [sys.executable, "-m", "coupled_ik.cli", *args]
        return subprocess.run(cmd, capture_output=True, text=True, timeout=600)

    rec = tmp_path / "rec.csv"
    made = cli("simulate", "-o", str(rec), "--motion", "free", "--duration", "3", "--seed", "2")
    assert made.returncode == 0, made.stderr
    outs = {}
    for backend in ("placo", "batched", "auto"):
        outs[backend] = tmp_path / f"{backend}.csv"
        run = cli("solve", str(rec), "-o", str(outs[backend]), "--no-progress", "-j", "1",
                  "--backend", backend)  # fmt: skip
        assert run.returncode == 0, run.stderr
        ran = "placo" if backend == "placo" else "batched"  # auto: batched, the defaults
        assert f"; {ran} backend)" in run.stdout, run.stdout
    a, b = read_table(outs["placo"]), read_table(outs["batched"])
    assert a.names == b.names
    for name in a.names:
        np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-7, err_msg=name)
    assert outs["auto"].read_bytes() == outs["batched"].read_bytes()
    tracked = cli("solve", str(rec), "-o", str(tmp_path / "t.csv"), "--no-progress",
                  "--track-alignment")  # fmt: skip
    assert tracked.returncode == 0 and "; placo backend)" in tracked.stdout, tracked.stderr
    bad = cli("solve", str(rec), "-o", str(tmp_path / "x.csv"), "--solver", "dls",
              "--backend", "batched")  # fmt: skip
    assert bad.returncode == 2
    assert "batched backend" in bad.stderr and "Traceback" not in bad.stderr


def test_solve_sequence_backend_is_placos(hand, scenarios):
    """solve_sequence(..., backend="batched") gives the Solutions of PlaCo's solve_sequence."""
    sc = scenarios[1]  # the noisy one, three frames invalid, then the clean one
    frames = [None if 50 <= i < 53 else f for i, f in enumerate(sc.frames)] + scenarios[0].frames
    assert len(frames) >= 300 and None in frames
    placo = CoupledSolver(hand)
    a = list(solve_sequence(placo, frames, q0=sc.q0, rate_hz=sc.rate_hz))
    b = list(solve_sequence(placo, iter(frames), q0=sc.q0, rate_hz=sc.rate_hz, backend="batched"))
    assert [s is None for s in a] == [f is None for f in frames] == [s is None for s in b]
    pairs = [(x, y) for x, y in zip(a, b) if x is not None and x.converged and y.converged]
    assert len(pairs) >= 0.95 * sum(x is not None and x.converged for x in a)
    diff = np.degrees([np.abs(x.q_array - y.q_array).max() for x, y in pairs])
    assert np.percentile(diff, 99) <= 1e-6 and diff.max() <= 1e-4
    assert np.mean([x.iterations == y.iterations for x, y in pairs]) > 0.99
    x, y = pairs[0]
    assert set(y.tip_position_error) == set(x.tip_position_error) == set(DIGITS)
    for d in x.tip_position_error:
        assert abs(x.tip_position_error[d] - y.tip_position_error[d]) < 1e-9
    assert set(y.coupling_residual) == set(x.coupling_residual) and y.solve_time > 0
    with pytest.raises(CoupledIKError, match="unknown backend"):
        solve_sequence(placo, frames, backend="gpu")
    with pytest.raises(CoupledIKError, match="predict"):
        solve_sequence(placo, frames, predict=True, backend="batched")
    mixed = [frames[0], {d: T for d, T in frames[0].items() if d != "thumb"}]
    with pytest.raises(CoupledIKError, match="same digits"):
        solve_sequence(placo, mixed, backend="batched")


def test_pipeline_jobs_run_in_threads_with_the_processes_numbers(hand, monkeypatch):
    """``jobs=2`` with the compiled kernel solves the chunks in threads: the numbers of the
    forked workers' chunks (the same lead-ins), and of one stream up to the solver tolerance."""
    pytest.importorskip("numba", reason="numba: pip install -e '.[test]' (the fast extra)")
    from coupled_ik.io.recordings import Recording
    from coupled_ik.pipeline import batch as batch_module
    from coupled_ik.sim import motion as synth
    from coupled_ik.sim.motion import simulate_recording

    glove = GloveModel.default("right")
    m = synth.power_grasp(hand, n_grasps=1, seed=0)
    cols = simulate_recording(hand, glove, default_alignment("right"), m, noise=0.01, seed=1)
    rec = Recording(cols.pop("time"), cols)
    monkeypatch.setattr(batch_module, "MIN_FRAMES_PER_JOB", 50)
    monkeypatch.setattr(batch_module, "CHUNK_LEAD_IN", 40)
    pipe = Pipeline(hand, glove, CoupledSolver(hand), backend="batched")
    assert pipe.batch_solver.releases_gil
    threads, _ = pipe.solve_recording(rec, jobs=2)
    monkeypatch.setattr(BatchedSolver, "releases_gil", property(lambda self: False))
    forked, _ = pipe.solve_recording(rec, jobs=2)
    one, _ = pipe.solve_recording(rec, jobs=1)
    assert list(threads) == list(forked)
    for name, values in threads.items():
        np.testing.assert_array_equal(values, forked[name], err_msg=name)
    for name in hand.joint_names:
        np.testing.assert_allclose(threads[name], one[name], atol=DEFAULT_TOLERANCE, err_msg=name)


def test_the_kernel_made_ready_is_the_one_a_solve_calls(hand, scenarios):
    """batched_warm's first calls have the types a solve and the glove chain pass: the solve
    after it compiles nothing more (one signature per entry point), and it runs in a thread."""
    pytest.importorskip("numba", reason="numba: pip install -e '.[test]' (the fast extra)")
    from coupled_ik.ik import batched_kernel, batched_warm

    batched_warm.start().join()
    assert batched_warm.ensure_ready()
    kernels = (batched_kernel.run_chunks, batched_kernel.tip_errors, batched_kernel.chain_poses)
    targets, valid, _ = _arrays(scenarios[0])
    BatchedSolver(hand).solve_trajectory(targets, valid)
    glove = GloveModel.default("right")
    glove.fingertip_frames_batch(np.zeros((5000, len(glove.joint_names))))
    assert [len(k.signatures) for k in kernels] == [1, 1, 1]


def test_the_pipelines_targets_are_read_without_a_copy(hand, scenarios):
    """Targets of every digit as slices of one (N, 5, 4, 4) block (the pipeline's) are solved
    from that block as it is, with the numbers of separate arrays."""
    targets, valid, _ = _arrays(scenarios[0])
    block = np.stack([targets[d] for d in DIGITS], axis=1)
    views = {d: block[:, k] for k, d in enumerate(DIGITS)}
    solver = BatchedSolver(hand)
    assert solver._checked_arrays(views, valid)[0] is block
    assert solver._checked_arrays(targets, valid)[0] is not block  # separate arrays: a copy
    a, b = solver.solve_trajectory(views, valid), solver.solve_trajectory(targets, valid)
    assert np.array_equal(a.q, b.q, equal_nan=True)
    pipe = Pipeline(hand, GloveModel.default("right"), CoupledSolver(hand))
    angles = np.zeros((4, len(pipe.glove.joint_names)))
    got, _ = pipe._chunk_targets(angles, pipe.glove.joint_names, np.ones(4, bool), DIGITS, 0, 4)
    assert solver._checked_arrays(got, np.ones(4, bool))[0] is got[DIGITS[0]].base


@pytest.mark.parametrize("frames", [50, 5000])  # the numpy blocks, the compiled chain
def test_glove_targets_written_into_a_block_are_the_products(frames):
    """fingertip_frames_batch(T_base=, out=) writes T_base @ T_glove_tip into the given views:
    the numbers of the product of the plain frames, bit for bit."""
    glove = GloveModel.default("right")
    rng = np.random.default_rng(0)
    lo, hi = np.array([glove.joint_limits()[n] for n in glove.joint_names]).T
    Q = rng.uniform(lo, hi, size=(frames, len(glove.joint_names)))
    X = default_alignment("right")
    block = np.empty((frames, 5, 4, 4))
    views = {d: block[:, k] for k, d in enumerate(DIGITS)}
    got = glove.fingertip_frames_batch(Q, X, views)
    plain = glove.fingertip_frames_batch(Q)
    for k, d in enumerate(DIGITS):
        assert got[d].base is block
        assert np.array_equal(block[:, k], X @ plain[d])
