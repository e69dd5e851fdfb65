"""``coupled-ik demo``: the main job on built-in defaults.

Simulates a glove recording of the default demo motion (with sensor noise), solves it with
every solver (coupled QP, KDL-style DLS, closed form, the vendor's regression calibrated on a
simulated flat hand and fist) and prints joint-angle errors against the ground truth.
"""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path

import numpy as np

from coupled_ik.eval.metrics import joint_errors
from coupled_ik.ik import AnalyticFingerSolver, CoupledSolver, DLSSolver
from coupled_ik.ik.regression import RegressionCalibration, RegressionSolver, default_fist
from coupled_ik.io.recordings import read_recording, write_table
from coupled_ik.models.glove import GloveModel, default_alignment
from coupled_ik.models.hand import HandModel
from coupled_ik.pipeline.batch import Pipeline

METHODS = ("coupled", "dls", "analytic", "regression")


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--out",
        type=Path,
        default=Path("demo_output"),
        metavar="DIR",
        help="folder for the recording and the solved outputs (default demo_output)",
    )
    p.add_argument(
        "--noise-deg",
        type=float,
        default=0.5,
        metavar="DEG",
        help="glove sensor noise, degrees (default 0.5)",
    )
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--no-progress", action="store_true", help="no progress bars")


def _regression(hand, glove, T_palm_glove, seed):
    """The vendor's calibration: a flat hand and a fist, recorded through the glove."""
    # lazy: the simulator (scipy, the glove follower), kept off coupled-ik's start-up
    from coupled_ik.sim import motion as synth

    def hold(q, n=50):
        t = np.arange(n) / 100.0
        m = synth.Motion(
            time=t, q=np.repeat(q[None], n, axis=0), joint_names=hand.joint_names, rate=100.0
        )
        return synth.simulate_recording(hand, glove, T_palm_glove, m, seed=seed)

    # the user's natural fist: MCP 80, PIP 95, DIP 60 deg, the thumb folded over it
    fist_q = np.zeros(len(hand.joint_names))
    for i, n in enumerate(hand.joint_names):
        kind = n.split("_")[1]
        deg = {"proximal": 80, "middle": 95, "distal": 60}.get(kind, 0)
        if n.startswith("thumb"):
            deg = {"abduction": 30, "proximal": 10, "middle": 40, "distal": 30}[kind]
        fist_q[i] = math.radians(deg)
    fist_q = hand.clip(fist_q)
    flat = hold(np.zeros(len(hand.joint_names)))
    fist = hold(fist_q)
    cal = RegressionCalibration.fit(flat, fist, default_fist(hand))
    return RegressionSolver(hand, cal)


JOINT_TYPES = (
    "MCP abduction",
    "MCP",
    "PIP",
    "DIP",
    "thumb CMC abduction",
    "thumb CMC",
    "thumb MCP",
    "thumb IP",
)
PROBE_FRAMES = 40
"""Frames each of the slower solvers solves first, timed, to say how long the rest takes."""


def _solve(name, solver, ctx, rec, path, jobs=1):
    """Solve the recording with one solver, write ``solved_<name>.csv``, print a line;
    returns (errors by joint type, seconds)."""
    hand, glove, T_palm_glove, rec_path, progress = ctx
    t0 = time.perf_counter()
    # each solver's own loop (placo: PlaCo's; the batched backend's first run compiles it)
    pipeline = Pipeline(hand, glove, solver, T_palm_glove, backend="placo")
    solved, summary = pipeline.solve_recording(rec, progress=progress, label=name, jobs=jobs)
    if path is not None:
        write_table(path, solved, inputs=[rec_path])
    seconds = time.perf_counter() - t0
    if path is not None:
        print(
            f"  {name:<10} {summary.frames_per_second:8.0f} frames/s, converged "
            f"{summary.converged}/{summary.valid}, mean fingertip error "
            f"{summary.mean_tip_error * 1e3:.2f} mm ({seconds:.1f} s) -> {path}",
            flush=True,
        )
    return joint_errors(solved), seconds


def _table(results: dict) -> None:
    types = [t for t in JOINT_TYPES if t in next(iter(results.values()))]
    print("\njoint-angle RMSE against ground truth (degrees)")
    print(f"{'joint type':<22}" + "".join(f"{m:>12}" for m in results))
    for t in types:
        row = "".join(f"{math.degrees(results[m][t]['rmse']):12.2f}" for m in results)
        print(f"{t:<22}{row}")
    print(flush=True)


def _estimate(solvers: dict, ctx, cols: dict, frames: int, out: Path) -> float:
    """Seconds the solvers would take on the whole recording, from a timed probe of their
    first :data:`PROBE_FRAMES` frames (one job)."""
    probe = out / "probe.csv"
    write_table(probe, {k: v[:PROBE_FRAMES] for k, v in cols.items()})
    rec = read_recording(probe)
    quiet = (*ctx[:4], False)
    total = sum(_solve(n, s, quiet, rec, None)[1] for n, s in solvers.items())
    probe.unlink()
    return total * frames / PROBE_FRAMES


def run(args: argparse.Namespace) -> int:
    t_start = time.perf_counter()
    # lazy: the simulator (scipy, the glove follower), kept off coupled-ik's start-up
    from coupled_ik.sim import motion as synth

    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    hand = HandModel.default("right")
    glove = GloveModel.default("right")
    T_palm_glove = default_alignment("right")
    print("coupled-ik demo: default hand (190 mm), Augmented Dexmo glove, nominal alignment")
    motion = synth.default_demo_motion(hand, seed=args.seed)
    rec_path = out / "recording.csv"
    cols = synth.simulate_recording(
        hand, glove, T_palm_glove, motion, noise=math.radians(args.noise_deg), seed=args.seed
    )
    write_table(rec_path, cols)
    print(
        f"simulated {len(motion)} frames ({motion.duration:.1f} s at 100 Hz, sensor noise "
        f"{args.noise_deg:g} deg) -> {rec_path}",
        flush=True,
    )
    rec = read_recording(rec_path)
    ctx = (hand, glove, T_palm_glove, rec_path, None if not args.no_progress else False)
    errors = {
        "coupled": _solve("coupled", CoupledSolver(hand), ctx, rec, out / "solved_coupled.csv")[0]
    }
    _table(errors)
    first = time.perf_counter() - t_start
    rest = {
        "dls": DLSSolver(hand),
        "analytic": AnalyticFingerSolver(hand),
        "regression": _regression(hand, glove, T_palm_glove, args.seed),
    }
    eta = _estimate(rest, ctx, cols, len(motion), out)
    print(
        f"first results after {first:.0f} s; the other solvers "
        f"({', '.join(rest)}: the KDL baseline, the closed form, the vendor's regression) "
        f"take about {eta:.0f} s more",
        flush=True,
    )
    for name, solver in rest.items():
        errors[name] = _solve(name, solver, ctx, rec, out / f"solved_{name}.csv")[0]
    _table({m: errors[m] for m in METHODS})
    try:  # figures of each solve (coupled-ik plot), with the viz extra
        # lazy: matplotlib (the viz extra), optional
        from coupled_ik.viz.plots import write_figures
    except ImportError:
        print("figures: install the viz extra (pip install 'coupled_ik[viz]')")
    else:
        figures = write_figures([out / f"solved_{m}.csv" for m in METHODS])
        print("figures (angles, coupling, residuals, errors): " + ", ".join(map(str, figures)))
    print(f"outputs in {out.resolve()} (demo run time {time.perf_counter() - t_start:.0f} s)")
    return 0
