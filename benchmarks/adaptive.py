"""Adaptive estimation against fixed priors: a grid of motions x noise x start x frame rate.

Per cell (a motion, a noise, warm or cold, a frame rate) the same targets are solved by:

- ``dls``: :class:`~coupled_ik.ik.DLSSolver` (the KDL-style baseline, its defaults);
- ``uncoupled``: CoupledSolver without the coupling (the other defaults);
- ``defaults``: CoupledSolver(hand), the fixed population priors;
- ``oracle``: CoupledSolver told the cell's true noise (the RMS per component of the targets'
  errors at the true postures) and, of a grid of coupling spreads (the default's Cauchy loss,
  sigma 3, 6, 12, 15, 24 deg, and none), the best on this cell's all-joint RMSE;
- ``adaptive``: :func:`coupled_ik.ik.adaptive.adapt` from the defaults (noise and coupling
  learned, the temporal prior's law kept: :mod:`coupled_ik.ik.adaptive`);
- ``adaptive_floor``: the same with the defaults' noise sigmas as floors (``at_least``): the
  noise is learned only where the glove is worse than the population prior says.

Motions (``benchmarks.accuracy_session`` / ``coupled_ik.sim.motion``, with tremor): power
grasps (coupled), pinches with the DIP extended, isolated PIP and DIP bends, decoupled free
motion (``free_motion``: DIP independent of PIP), and a mix of the four. Noise: glove sensor
noise (deg per reading, through the simulated glove) or Gaussian fingertip target noise (mm,
deg per axis). The adaptive method's constants, and the choice between the two adaptive
variants, were made on the development seeds (``--seed 0``: cell ``j`` on seed ``7 j``); the
report is on ``--seed 1000`` (cell ``j`` on ``1000 + 7 j``), never the same.

Run: ``python -m benchmarks.adaptive [--quick] [--out benchmarks/results/adaptive]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks import meta as bench_meta
from benchmarks.accuracy_session import Rig
from benchmarks.adaptive_report import (  # noqa: F401  (COUPLED, the report: the module's API)
    ADAPTIVE,
    COUPLED,
    REPORT_SEED,
    TABLE_ADAPTIVE,
    VARIANTS,
    label,
    log_report,
    targets_met,
    write_report,
)
from coupled_ik import naming
from coupled_ik.eval.scenario import Scenario
from coupled_ik.ik import BatchedSolver, CoupledSolver, DLSSolver, Estimator
from coupled_ik.ik import adaptive as ad
from coupled_ik.ik.batched import unsupported
from coupled_ik.ik.coupling import Coupling
from coupled_ik.io.recordings import Recording
from coupled_ik.models.hand import HandModel, HandProfile
from coupled_ik.naming import LONG_FINGERS
from coupled_ik.sim import motion as synth

MOTIONS = ("grasp", "pinch", "isolated", "free", "mix")
NOISES = {
    "quick": [("sensor", 1.0), ("target", (1.0, 2.0))],
    "full": [
        ("sensor", 0.25),
        ("sensor", 1.0),
        ("sensor", 4.0),
        ("target", (0.5, 1.0)),
        ("target", (3.0, 6.0)),
    ],
}
RATES = {"quick": [100.0], "full": [33.0, 100.0, 400.0]}
COLD_RATES = {"quick": [], "full": [33.0]}
DURATION_S = {"quick": 2.5, "full": 3.0}
ORACLE_SPREADS = (3.0, 6.0, 12.0, 15.0, 24.0, None)


def motion(hand, kind: str, rate: float, duration: float, seed: int) -> synth.Motion:
    """The ground-truth motion of a cell."""
    rng = np.random.default_rng(seed)
    tremor = synth.Tremor()
    if kind == "grasp":
        return synth.power_grasp(
            hand, n_grasps=max(1, round(duration / 2.6)), rate=rate, tremor=tremor, seed=rng
        )
    if kind == "pinch":
        return synth.concatenate(
            [
                synth.precision_pinch(hand, f, rate=rate, tremor=tremor, seed=rng)
                for f in ("index", "middle")
            ][: max(1, round(duration / 2.8))]
        )
    if kind == "isolated":
        parts = [("middle", "index"), ("distal", "middle")]
        return synth.concatenate(
            [
                synth.isolated_bend(
                    hand,
                    k,
                    45 * math.pi / 180,
                    f,
                    hold_time=max(duration / 2 - 1.1, 0.3),
                    rate=rate,
                    tremor=tremor,
                    seed=rng,
                )
                for k, f in parts
            ]
        )
    if kind == "free":
        return synth.free_motion(hand, duration=duration, rate=rate, tremor=tremor, seed=rng)
    parts = [
        motion(hand, k, rate, max(duration / 2, 1.5), int(rng.integers(1 << 30)))
        for k in ("grasp", "pinch", "isolated", "free")
    ]
    return synth.concatenate(parts)


def cell_targets(rig: Rig, m: synth.Motion, noise, seed: int) -> Scenario:
    """The targets of a motion under a noise: sensor (deg, through the glove) or target
    (mm, deg)."""
    family, level = noise
    if family == "sensor":
        cols = synth.simulate_recording(
            rig.hand, rig.glove, rig.T_palm_glove, m, noise=level * math.pi / 180, seed=seed
        )
        t = cols.pop("time")
        sc = Scenario.from_recording("x", Recording(t, cols), rig.pipeline)
        sc.q_true = m.q
        return sc
    return Scenario.from_postures(
        "x",
        rig.hand,
        m.q,
        position_noise_mm=level[0],
        orientation_noise_deg=level[1],
        seed=seed,
        rate_hz=m.rate,
    )


def true_noise(hand, T: dict, q_true: np.ndarray) -> Estimator:
    """The oracle's noise: per component the RMS of the targets' errors at the true postures."""
    pos, ori = [], []
    for i in range(0, len(q_true), max(1, len(q_true) // 400)):
        F = hand.fingertip_frames(q_true[i])
        for d in T:
            R = F[d][:3, :3]
            pos.append(F[d][:3, 3] - T[d][i][:3, 3])
            e = ad._log3(R.T @ T[d][i][:3, :3])
            ori.append(e[list(ad._axis_index(d))])
    sp = float(np.sqrt(np.mean(np.square(pos)))) * 1e3
    so = np.degrees(np.sqrt(np.mean(np.square(ori), axis=0)))
    return Estimator(
        sigma_position_mm=max(sp, 0.05),
        sigma_orientation_deg=max(so[0], 0.2),
        sigma_yaw_deg=max(so[1], 0.2),
        sigma_roll_deg=max(so[2], 0.2),
    )


def errors(hand, q: np.ndarray, q_true: np.ndarray) -> dict[str, float]:
    e = np.degrees(q - q_true)
    dips = [hand.joint_names.index(naming.hand_joint(f, "distal")) for f in LONG_FINGERS]
    thumb_mcp = hand.joint_names.index(naming.hand_joint("thumb", "middle"))
    return {
        "all": float(np.sqrt(np.nanmean(e**2))),
        "dip": float(np.sqrt(np.nanmean(e[:, dips] ** 2))),
        "thumb_mcp": float(np.sqrt(np.nanmean(e[:, thumb_mcp] ** 2))),
    }


def fast_factory(hand: HandModel):
    """``factory(estimator) -> solver``: the batched backend where it solves the estimator
    (the PlaCo path's answers, several times faster), else CoupledSolver (PlaCo)."""

    def make(e: Estimator):
        if unsupported(e) is None:
            return BatchedSolver(hand, estimator=e)
        return CoupledSolver(hand, estimator=e)

    return make


BASELINES = ("dls", "uncoupled", "defaults", "oracle")
"""The variants that do not adapt (``--baselines`` takes them from an earlier run)."""


def run_cell(
    rig: Rig,
    cell: tuple,
    duration: float,
    seed: int,
    *,
    baselines: dict | None = None,
    placo_cost: bool = True,
):
    """Every variant on one cell ``(motion, noise, cold, rate)``: errors (deg) and solve time
    per frame (ms).

    ``baselines``: the :data:`BASELINES` variants of this cell from an earlier run with the
    same seed (not solved again). ``placo_cost``: adaptive_floor is also run on PlaCo, for
    its cost and its agreement with the batched run (max |difference|, deg)."""
    kind, noise, cold, rate = cell
    hand = rig.hand
    m = motion(hand, kind, rate, duration, seed)
    sc = cell_targets(rig, m, noise, seed + 1)
    valid = sc.valid
    T = {
        d: np.stack([f[d] if f is not None else np.eye(4) for f in sc.frames]) for d in hand.digits
    }
    q0 = None if cold else m.q[0]
    out = dict(baselines or {})
    frames = max(1, int(valid.sum()))
    solve = lambda solver: ad._solve(solver, T, valid, q0, cold, rate)  # noqa: E731
    if not baselines:
        for name, solver in (
            ("dls", DLSSolver(hand)),
            ("uncoupled", CoupledSolver(hand, coupling=None)),
            ("defaults", CoupledSolver(hand)),
        ):
            t0 = time.perf_counter()
            q = solve(solver).q
            ms = 1e3 * (time.perf_counter() - t0) / frames
            out[name] = {**errors(hand, q, m.q), "ms_per_frame": ms}
        out["oracle"] = oracle(hand, T, m.q, solve)
    adapt = lambda factory, floor: ad.adapt(  # noqa: E731
        factory, hand, T, valid=valid, q0=q0, cold=cold, rate_hz=rate, at_least=floor
    )
    out.update(adaptive_variants(hand, adapt, m.q, frames, placo_cost))
    return out


def adaptive_variants(hand, adapt, q_true: np.ndarray, frames: int, placo_cost: bool) -> dict:
    """The adaptive variants of a cell on the batched backend (``adapt(factory, floor)``
    runs :func:`~coupled_ik.ik.adaptive.adapt` on the cell): errors (deg), ms per frame, the
    passes and what was learned; with ``placo_cost``, adaptive_floor also on PlaCo: its ms per
    frame, its all-joint RMSE (deg) and the largest joint difference (deg) from the batched
    run."""
    fast = fast_factory(hand)
    out = {}
    for name, floor in (("adaptive", None), ("adaptive_floor", Estimator())):
        t0 = time.perf_counter()
        res = adapt(fast, floor)
        out[name] = {
            **errors(hand, res.trajectory.q, q_true),
            "ms_per_frame": 1e3 * (time.perf_counter() - t0) / frames,
            "passes": res.passes,
            "learned": ad.sigmas_of(res.estimator),
        }
    if placo_cost:
        t0 = time.perf_counter()
        placo = adapt(lambda e: CoupledSolver(hand, estimator=e), Estimator())
        mine = out["adaptive_floor"]
        mine["ms_per_frame_placo"] = 1e3 * (time.perf_counter() - t0) / frames
        batched_q = res.trajectory.q  # adaptive_floor's, the last of the loop
        diff = np.nanmax(np.abs(placo.trajectory.q - batched_q))
        mine["placo_max_diff_deg"] = float(np.degrees(diff))
        mine["placo_all"] = errors(hand, placo.trajectory.q, q_true)["all"]
    return out


def oracle(hand, T: dict, q_true: np.ndarray, solve) -> dict:
    """The oracle: the cell's true noise (:func:`true_noise`) and the best coupling spread of
    :data:`ORACLE_SPREADS` on the all-joint RMSE, solved on the batched backend."""
    noise = true_noise(hand, T, q_true)
    fast = fast_factory(hand)
    best = None
    for s in ORACLE_SPREADS:
        c = None if s is None else Coupling(sigma_deg=s)
        e = errors(hand, solve(fast(noise.replace(coupling=c))).q, q_true)
        if best is None or e["all"] < best[1]["all"]:
            best = (s, e)
    return {
        **best[1],
        "spread_deg": best[0],
        "ms_per_frame": math.nan,
        "noise": ad.sigmas_of(noise),
    }


def thumb_study(rig: Rig, seed: int, path: Path) -> None:
    """The thumb's joint errors (RMSE and mean, deg) with the branch check on and off, the
    temporal prior on and off and the MCP's lower limit widened, on straight thumbs (isolated
    bends, true MCP 0) and on motions that flex the thumb, written to ``path`` (issue 18: the
    thumb MCP's near-straight bias)."""
    hand = rig.hand
    wide = HandModel.from_profile(
        HandProfile.default(hand.side).with_limits({"thumb_middle_joint": (-0.5236, 1.0472)})
    )
    joints = [hand.joint_names.index(j) for j in hand.digit_joints("thumb")]
    lines = [
        "# The thumb's errors (benchmarks/adaptive.py --thumb)",
        "",
        f"Command: `python -m benchmarks.adaptive --thumb --seed {seed}`; 100 frames/s, warm, "
        "CoupledSolver. Per thumb joint (CMC abduction, CMC, MCP, IP) the RMSE and the mean "
        "error (deg). The isolated bends hold the thumb straight (true MCP 0).",
        "",
        "| motion | noise | solver | RMSE abd/CMC/MCP/IP | mean abd/CMC/MCP/IP |",
        "|---|---|---|---|---|",
    ]
    setups = {
        "defaults": (hand, {}, True),
        "branch check off": (hand, {}, False),
        "temporal prior off": (hand, {"sigma_motion_deg": None}, True),
        "MCP limit -30 deg": (wide, {}, True),
    }
    cells = [("isolated", n) for n in (("sensor", 0.0), ("sensor", 0.25), ("sensor", 1.0))]
    cells += [("isolated", ("target", (1.0, 2.0)))]
    cells += [(k, ("sensor", 1.0)) for k in ("grasp", "pinch", "free")]
    for kind, noise in cells:
        m = motion(hand, kind, 100.0, 3.0, seed)
        sc = cell_targets(rig, m, noise, seed + 1)
        T = {d: np.stack([f[d] for f in sc.frames]) for d in hand.digits}
        for name, (h, kw, check) in setups.items():
            if kind != "isolated" and name not in ("defaults", "branch check off"):
                continue
            solver = CoupledSolver(h, **kw)
            if not check:
                solver._mirror_joints = {}  # the branch check off
            q = solver.solve_trajectory(T, q0=m.q[0], rate_hz=100.0).q
            e = np.degrees(q[:, joints] - m.q[:, joints])
            rmse = "/".join(f"{x:.2f}" for x in np.sqrt(np.mean(e**2, axis=0)))
            mean = "/".join(f"{x:+.2f}" for x in e.mean(axis=0))
            lines.append(f"| {kind} | {label(noise)} | {name} | {rmse} | {mean} |")
    Path(path).write_text("\n".join(lines) + "\n")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="a small grid (the test's)")
    p.add_argument("--out", default="benchmarks/results/adaptive", help="output prefix")
    p.add_argument("--seed", type=int, default=REPORT_SEED)
    p.add_argument("--thumb", action="store_true", help="the thumb study instead of the grid")
    p.add_argument("--motions", nargs="+", choices=MOTIONS, default=MOTIONS)
    p.add_argument("--rates", nargs="*", type=float, help="warm rates (default the size's)")
    p.add_argument("--cold-rates", nargs="*", type=float, help="cold rates (default the size's)")
    p.add_argument("--from-log", type=Path, help="the all-joint table of a run's log instead")
    p.add_argument(
        "--baselines",
        type=Path,
        help="an earlier run's .json (same seed and cells): its non-adaptive variants are kept",
    )
    p.add_argument(
        "--no-placo-cost",
        action="store_true",
        help="adaptive_floor on the batched backend only (development runs: no PlaCo cost)",
    )
    return p


def _load_kernel(hand: HandModel) -> None:
    """The batched backend's compiled kernel loaded (numba's cache) before the first timed
    cell, whose cost would otherwise include it."""
    T = {d: F[None] for d, F in hand.fingertip_frames(np.zeros(len(hand.joint_names))).items()}
    BatchedSolver(hand).solve_trajectory(T, rate_hz=100.0)
    BatchedSolver(hand).solve_cold(T)


def _cell_key(row: dict) -> tuple:
    return (row["motion"], row["noise"], row["start"], row["rate_hz"], row.get("seed"))


def run_grid(rig: Rig, cells: list, duration: float, options: argparse.Namespace) -> list[dict]:
    """Every cell (motion, noise, cold, rate) run, a progress line each; the rows.
    ``options``: the parsed command line (its seed, ``--baselines``: an earlier run's results
    file whose non-adaptive variants are kept, ``--no-placo-cost``)."""
    seed, baselines = options.seed, options.baselines
    placo_cost = not options.no_placo_cost
    kept = {}
    if baselines is not None:
        data = json.loads(Path(baselines).read_text())
        kept = {_cell_key(r): {k: r["variants"][k] for k in BASELINES} for r in data["rows"]}
    _load_kernel(rig.hand)
    rows = []
    for j, (kind, noise, cold, rate) in enumerate(cells):
        key = (kind, label(noise), "cold" if cold else "warm", rate, seed + 7 * j)
        r = run_cell(
            rig,
            (kind, noise, cold, rate),
            duration,
            seed + 7 * j,
            baselines=kept.get(key),
            placo_cost=placo_cost,
        )
        rows.append(
            {
                "motion": kind,
                "noise": label(noise),
                "family": noise[0],
                "level": noise[1],
                "start": "cold" if cold else "warm",
                "rate_hz": rate,
                "seed": seed + 7 * j,
                "variants": r,
            }
        )
        print(
            f"{j + 1}/{len(cells)} {kind} {label(noise)} {'cold' if cold else 'warm'} "
            f"{rate:g} Hz: " + ", ".join(f"{v} {r[v]['all']:.2f}" for v in VARIANTS),
            flush=True,
        )
    return rows


def main(argv=None) -> int:
    """``python -m benchmarks.adaptive [options]``; the exit code."""
    a = _parser().parse_args(argv)
    size = "quick" if a.quick else "full"
    if a.from_log:
        log_report(a.from_log, Path(a.out + ".md"))
        return 0
    rig = Rig()
    if a.thumb:
        thumb_study(rig, a.seed, Path(a.out + "_thumb.md"))
        return 0
    rates = RATES[size] if a.rates is None else a.rates
    cold_rates = COLD_RATES[size] if a.cold_rates is None else a.cold_rates
    cells = [(k, n, False, r) for k in a.motions for n in NOISES[size] for r in rates]
    cells += [(k, n, True, r) for k in a.motions for n in NOISES[size] for r in cold_rates]
    t_start = time.time()
    commit = bench_meta.source_state()
    rows = run_grid(rig, cells, DURATION_S[size], a)
    meta = {
        "command": "python -m benchmarks.adaptive "
        + " ".join(argv if argv is not None else sys.argv[1:]),
        "commit": commit,
        "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} cpus, load "
        + " ".join(f"{x:.1f}" for x in os.getloadavg()),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "seconds": round(time.time() - t_start),
        "size": size,
        "seed": a.seed,
    }
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".json.tmp")
    tmp.write_text(json.dumps({"meta": meta, "rows": rows}, indent=1, default=str))
    os.replace(tmp, out.with_suffix(".json"))
    write_report(out.with_suffix(".json"))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
