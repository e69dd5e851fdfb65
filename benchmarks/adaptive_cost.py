"""The adaptive estimator's cost per frame against today's defaults, on both backends.

The issue's target reads "its cost per frame no more than 1.3x today's defaults": today's
defaults are ``CoupledSolver(hand)`` on PlaCo, the baseline here (cost 1). Every variant runs on
the PlaCo backend (:class:`~coupled_ik.ik.coupled.CoupledSolver`) and on the batched backend
(:class:`~coupled_ik.ik.batched.BatchedSolver`, the same answers), so each gets two costs:
against the PlaCo defaults (the target's) and against the defaults on the same batched backend
(what adapting adds where the solve itself is cheap).

Variants (``at_least`` the defaults' sigmas, the temporal prior's law kept: what ``coupled-ik
solve --noise auto --coupling auto`` runs, :func:`~coupled_ik.ik.adaptive_use.fit_pipeline`):

- ``defaults``: the population priors, one solve of every frame;
- ``adaptive``: :func:`~coupled_ik.ik.adaptive.adapt` learning from at most
  :data:`~coupled_ik.ik.adaptive.LEARN_FRAMES` frames (solve's budget), then one solve of every
  frame;
- ``adaptive_all``: learning from every frame (what ``benchmarks/adaptive.py`` scores);
- ``adaptive_<N>``: learning from at most N frames (the long recording's budgets).

Three parts. A long recording (the grid's ``mix`` motion, ``--seconds`` at ``--rate``), where a
learning budget is a small part of the frames. Short cells, the grid's motions
(``benchmarks/adaptive.py``: grasp, pinch, isolated, free, mix; 3 s) at 33, 100 and 400
frames/s, warm, one noise: there solve's budget covers every frame up to 200 frames/s, and
learning costs its passes. Each time is the fastest of ``--repeat`` runs, the variants
interleaved (a shared machine: compare the variants of one run, not runs). Every time includes
the solver builds, the residuals and the last solve of every frame. And the command:
``coupled-ik solve`` on the long recording written as a file, with and without ``--noise auto
--coupling auto``, each backend, a process per run (its wall time).

Run: ``python -m benchmarks.adaptive_cost [--quick] [--out benchmarks/results/adaptive_cost]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.accuracy_session import Rig
from benchmarks.adaptive import MOTIONS, cell_targets, errors, label, motion
from coupled_ik.ik import BatchedSolver, CoupledSolver, Estimator
from coupled_ik.ik import adaptive as ad
from coupled_ik.io.table_write import write_table
from coupled_ik.sim import motion as synth

BACKENDS = ("placo", "batched")
AUTO = ["--noise", "auto", "--coupling", "auto"]
"""What ``coupled-ik solve`` is told to learn in part three."""
TARGET_X = 1.3
"""The issue's target: the adaptive cost per frame at most this times today's defaults'."""
SIZES = {
    "full": {"seconds": 60.0, "cell_seconds": 3.0, "rates": (33.0, 100.0, 400.0), "repeat": 3},
    "quick": {"seconds": 4.0, "cell_seconds": 1.5, "rates": (100.0,), "repeat": 1},
}
QUICK_MOTIONS = ("grasp", "free")


class Split:
    """Where a run's time goes (s): building solvers and their solves; the rest of a run is
    learning (the residuals, the estimates)."""

    def __init__(self) -> None:
        self.build = self.solve = 0.0


def factory(hand, backend: str, split: Split | None = None):
    """``factory(estimator) -> solver`` of a backend; ``split`` adds up its build and solve
    times."""
    kind = CoupledSolver if backend == "placo" else BatchedSolver
    if split is None:
        return lambda e: kind(hand, estimator=e)

    def make(e):
        t0 = time.perf_counter()
        solver = kind(hand, estimator=e)
        split.build += time.perf_counter() - t0
        solve = solver.solve_trajectory

        def timed(*args, **kwargs):
            t1 = time.perf_counter()
            out = solve(*args, **kwargs)
            split.solve += time.perf_counter() - t1
            return out

        solver.solve_trajectory = timed
        return solver

    return make


def targets(rig: Rig, kind: str, rate: float, seconds: float, noise, seed: int):
    """The fingertip targets (N, 4, 4) per digit, the valid frames and the true postures of a
    motion under a noise (the grid's, :func:`benchmarks.adaptive.cell_targets`)."""
    hand = rig.hand
    # the mix is four parts of half the duration each
    m = motion(hand, kind, rate, seconds / 2 if kind == "mix" else seconds, seed)
    sc = cell_targets(rig, m, noise, seed + 1)
    T = {
        d: np.stack([f[d] if f is not None else np.eye(4) for f in sc.frames]) for d in hand.digits
    }
    return T, sc.valid, m.q


def run(hand, backend: str, learn, T, valid, q0, rate: float):
    """One variant: ``learn`` is ``"defaults"``, None (every frame) or a frame budget. The
    solution (N, joints), the solves, the estimator solved with and the :class:`Split`."""
    split = Split()
    make = factory(hand, backend, split)
    if learn == "defaults":
        q = make(Estimator()).solve_trajectory(T, valid, q0=q0, rate_hz=rate).q
        return q, 1, Estimator(), split
    res = ad.adapt(
        make, hand, T, valid=valid, q0=q0, rate_hz=rate, at_least=Estimator(), learn_frames=learn
    )
    return res.trajectory.q, res.passes, res.estimator, split


def measure(hand, variants: dict, T, valid, q_true, rate: float, repeat: int) -> dict:
    """Every variant on both backends, the fastest of ``repeat`` interleaved runs: per
    (variant, backend) seconds, solves, errors (deg), and for the batched runs the largest
    difference from the PlaCo run (joint angles, deg; learned sigmas, relative)."""
    out: dict = {}
    q0 = q_true[0]
    for _ in range(repeat):
        for name, learn in variants.items():
            for backend in BACKENDS:
                t0 = time.perf_counter()
                q, passes, est, split = run(hand, backend, learn, T, valid, q0, rate)
                dt = time.perf_counter() - t0
                key = f"{name}/{backend}"
                if key not in out or dt < out[key]["seconds"]:
                    out[key] = {"seconds": dt, "passes": passes, "_q": q, "_est": est}
                    out[key].update(build_s=split.build, solve_s=split.solve)
    frames = int(valid.sum())
    for name in variants:
        placo, batched = out[f"{name}/placo"], out[f"{name}/batched"]
        batched["max_diff_deg"] = float(np.degrees(np.nanmax(np.abs(batched["_q"] - placo["_q"]))))
        a, b = ad.sigmas_of(placo["_est"]), ad.sigmas_of(batched["_est"])
        batched["sigma_rel_diff"] = max(
            (abs(a[k] - b[k]) / abs(a[k]) for k in a if np.isfinite(a[k]) and a[k]), default=0.0
        )
    for r in out.values():
        r.update(errors(hand, r.pop("_q"), q_true), ms_per_frame=1e3 * r["seconds"] / frames)
        r.pop("_est")
    base = out["defaults/placo"]["ms_per_frame"]
    for key, r in out.items():
        same = out[f"defaults/{key.split('/')[1]}"]["ms_per_frame"]
        r["x_placo_defaults"] = r["ms_per_frame"] / base
        r["x_own_defaults"] = r["ms_per_frame"] / same
    return out


def long_recording(rig: Rig, a, noise, repeat: int) -> dict:
    """Part one: the ``mix`` motion for ``a.seconds``; the variants with the budgets."""
    T, valid, q_true = targets(rig, "mix", a.rate, a.seconds, noise, a.seed)
    variants = {"defaults": "defaults", "adaptive": ad.LEARN_FRAMES, "adaptive_all": None}
    variants.update({f"adaptive_{n}": n for n in a.budgets if n != ad.LEARN_FRAMES})
    res = measure(rig.hand, variants, T, valid, q_true, a.rate, repeat)
    return {"frames": int(valid.sum()), "variants": res}


def cells(rig: Rig, a, noise, size: dict) -> list[dict]:
    """Part two: the grid's motions at each rate, 3 s, warm; defaults and adaptive."""
    motions = QUICK_MOTIONS if a.quick else MOTIONS
    rows = []
    j = 0
    for kind in motions:
        for rate in size["rates"]:
            T, valid, q_true = targets(rig, kind, rate, size["cell_seconds"], noise, a.seed + 7 * j)
            variants = {"defaults": "defaults", "adaptive": ad.LEARN_FRAMES}
            res = measure(rig.hand, variants, T, valid, q_true, rate, size["repeat"])
            rows.append({"motion": kind, "rate_hz": rate, "frames": int(valid.sum()), **res})
            print(
                f"{kind} {rate:g} Hz: adaptive batched "
                f"{res['adaptive/batched']['x_placo_defaults']:.2f}x PlaCo defaults",
                flush=True,
            )
            j += 1
    return rows


def command(rig: Rig, a, noise, repeat: int) -> dict:
    """Part three: ``coupled-ik solve`` on the long recording as a file, a process per run
    (start-up, reading, glove FK, the solve, writing): the defaults and ``--noise auto
    --coupling auto`` with ``--backend placo`` and ``batched``, ``-j 1``; the wall time, the
    fastest of ``repeat``."""
    hand = rig.hand
    m = motion(hand, "mix", a.rate, a.seconds / 2, a.seed)
    level = noise[1] if noise[0] == "sensor" else 0.0
    cols = synth.simulate_recording(
        hand, rig.glove, rig.T_palm_glove, m, noise=np.radians(level), seed=a.seed + 1
    )
    out: dict = {}
    with tempfile.TemporaryDirectory() as tmp:
        rec = Path(tmp) / "mix.csv"
        write_table(rec, cols)
        for _ in range(repeat):
            for name, extra in (("defaults", []), ("adaptive", AUTO)):
                for backend in BACKENDS:
                    args = [sys.executable, "-m", "coupled_ik.cli", "solve", str(rec), "-o"]
                    args += [str(Path(tmp) / "out.csv"), "--no-progress", "-j", "1"]
                    args += ["--backend", backend, *extra]
                    t0 = time.perf_counter()
                    subprocess.run(args, check=True, capture_output=True)
                    dt = time.perf_counter() - t0
                    key = f"{name}/{backend}"
                    out[key] = min(out.get(key, dt), dt)
    return {"frames": len(cols["time"]), "seconds": out}


def load_kernel(hand) -> None:
    """The batched backend's compiled kernel loaded (numba's cache) before anything is timed."""
    T = {d: F[None] for d, F in hand.fingertip_frames(np.zeros(len(hand.joint_names))).items()}
    BatchedSolver(hand).solve_trajectory(T, rate_hz=100.0)


def _split(r: dict) -> str:
    rest = r["seconds"] - r["build_s"] - r["solve_s"]
    return f"{1e3 * r['build_s']:.1f} / {1e3 * r['solve_s']:.1f} / {1e3 * rest:.1f}"


def _verdict(x: float) -> str:
    return "met" if x <= TARGET_X else "NOT met"


def long_table(part: dict) -> list[str]:
    lines = [
        "| variant | backend | frames/s | ms/frame | x PlaCo defaults | x own backend's "
        "defaults | solves | all-joint RMSE deg | DIP RMSE deg | vs PlaCo: max deg / sigmas |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for key, r in part["variants"].items():
        name, backend = key.split("/")
        agree = "-"
        if backend == "batched":
            agree = f"{r['max_diff_deg']:.1e} / {r['sigma_rel_diff']:.1e}"
        lines.append(
            f"| {name} | {backend} | {1e3 / r['ms_per_frame']:.0f} | {r['ms_per_frame']:.3f} | "
            f"{r['x_placo_defaults']:.2f} | {r['x_own_defaults']:.2f} | {r['passes']} | "
            f"{r['all']:.3f} | {r['dip']:.3f} | {agree} |"
        )
    return lines


def cell_table(rows: list[dict]) -> list[str]:
    lines = [
        "| motion | Hz | frames | ms/frame defaults PlaCo / batched | ms/frame adaptive PlaCo "
        "/ batched | solves | adaptive x PlaCo defaults: PlaCo / batched | adaptive batched x "
        "batched defaults | batched adaptive ms: builds / solves / learning | all-joint RMSE "
        f"defaults / adaptive deg | batched adaptive <= {TARGET_X}x PlaCo defaults |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for row in rows:
        dp, db = row["defaults/placo"], row["defaults/batched"]
        ap, ab = row["adaptive/placo"], row["adaptive/batched"]
        lines.append(
            f"| {row['motion']} | {row['rate_hz']:g} | {row['frames']} | "
            f"{dp['ms_per_frame']:.3f} / {db['ms_per_frame']:.3f} | "
            f"{ap['ms_per_frame']:.3f} / {ab['ms_per_frame']:.3f} | {ab['passes']} | "
            f"{ap['x_placo_defaults']:.2f} / {ab['x_placo_defaults']:.2f} | "
            f"{ab['x_own_defaults']:.2f} | {_split(ab)} | {dp['all']:.2f} / {ab['all']:.2f} | "
            f"{_verdict(ab['x_placo_defaults'])} |"
        )
    return lines


def command_table(cli: dict) -> list[str]:
    """Part three's section."""
    t = cli["seconds"]
    lines = [
        f"## The command: `coupled-ik solve` on the long recording ({cli['frames']} frames, "
        "CSV in and out, `-j 1`)",
        "",
        "Wall time of the whole process (start-up, reading, glove FK, learning, the solve, "
        "writing), the fastest of the runs.",
        "",
        "| options | backend | wall s | x PlaCo defaults' command | x own backend's defaults |",
        "|---|---|---|---|---|",
    ]
    for key, dt in t.items():
        name, backend = key.split("/")
        options = "defaults" if name == "defaults" else " ".join(AUTO)
        lines.append(
            f"| {options} | {backend} | {dt:.2f} | {dt / t['defaults/placo']:.2f} | "
            f"{dt / t[f'defaults/{backend}']:.2f} |"
        )
    return lines


def report(meta: dict, part: dict, rows: list[dict], a) -> str:
    """The markdown report."""
    met = sum(r["adaptive/batched"]["x_placo_defaults"] <= TARGET_X for r in rows)
    met_placo = sum(r["adaptive/placo"]["x_placo_defaults"] <= TARGET_X for r in rows)
    lr = part["variants"]
    worst = max(r["adaptive/batched"]["max_diff_deg"] for r in rows)
    lines = [
        "# Adaptive estimation: its cost per frame against today's defaults "
        "(benchmarks/adaptive_cost.py)",
        "",
        f"Command: `{meta['command']}`; {meta['date']}, commit {meta['commit']}, "
        f"{meta['machine']}, load {meta['load_before']} before, {meta['load_after']} after, "
        f"{meta['seconds']} s. Times are the fastest of {meta['repeat']} interleaved runs on a "
        "shared machine: compare the variants of one run (the x columns), not runs.",
        "",
        f"Noise: {meta['noise']}, warm starts. Cost 1 = today's defaults, `CoupledSolver(hand)` "
        "on PlaCo (the issue's target: adaptive at most "
        f"{TARGET_X}x); the batched backend's columns also against its own defaults. `adaptive`"
        f" learns from at most {ad.LEARN_FRAMES} frames (solve's budget), then solves every "
        "frame once; `adaptive_all` learns from every frame.",
        "",
        f"## A long recording: the `mix` motion, {part['frames']} frames at {a.rate:g} frames/s",
        "",
        *long_table(part),
        "",
        f"Solve's adaptive on the batched backend: {lr['adaptive/batched']['x_placo_defaults']:.2f}"
        f"x PlaCo's defaults ({_verdict(lr['adaptive/batched']['x_placo_defaults'])}), "
        f"{lr['adaptive/batched']['x_own_defaults']:.2f}x the batched defaults; on PlaCo "
        f"{lr['adaptive/placo']['x_placo_defaults']:.2f}x.",
        "",
        f"## Short cells: the grid's motions, {meta['cell_seconds']:g} s (the mix four parts "
        "of at least 1.5 s, as in the grid), warm",
        "",
        *cell_table(rows),
        "",
        f"Adaptive within {TARGET_X}x PlaCo's defaults: {met}/{len(rows)} cells on the batched "
        f"backend, {met_placo}/{len(rows)} on PlaCo. The batched runs give the PlaCo runs' "
        f"answers: joint angles within {worst:.1e} deg in every cell.",
    ]
    return "\n".join(lines) + "\n"


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true", help="a few seconds (the test's)")
    p.add_argument("--seconds", type=float, help="the long recording (default 60; quick 4)")
    p.add_argument("--rate", type=float, default=100.0, help="the long recording's rate (Hz)")
    p.add_argument("--budgets", type=int, nargs="*", default=[300], help="learning budgets")
    p.add_argument(
        "--noise",
        nargs="+",
        default=["sensor", "1"],
        metavar="X",
        help="sensor DEG, or target MM DEG (default sensor 1)",
    )
    p.add_argument("--seed", type=int, default=1000)
    p.add_argument("--out", type=Path, default=Path("benchmarks/results/adaptive_cost"))
    return p


def _noise(words: list[str]):
    if words[0] == "sensor" and len(words) == 2:
        return ("sensor", float(words[1]))
    if words[0] == "target" and len(words) == 3:
        return ("target", (float(words[1]), float(words[2])))
    raise SystemExit(f"--noise: expected sensor DEG or target MM DEG, got {' '.join(words)}")


def main(argv=None) -> int:
    """``python -m benchmarks.adaptive_cost [options]``; writes ``OUT.md`` and ``OUT.json``."""
    a = _parser().parse_args(argv)
    size = SIZES["quick" if a.quick else "full"]
    a.seconds = size["seconds"] if a.seconds is None else a.seconds
    noise = _noise(a.noise)
    load0, t0 = os.getloadavg(), time.time()
    rig = Rig()
    load_kernel(rig.hand)
    part = long_recording(rig, a, noise, size["repeat"])
    rows = cells(rig, a, noise, size)
    cli = command(rig, a, noise, size["repeat"])
    commit = subprocess.run(
        ["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True
    ).stdout.strip()
    meta = {
        "command": "python -m benchmarks.adaptive_cost "
        + " ".join(sys.argv[1:] if argv is None else argv),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "commit": os.environ.get("COUPLED_IK_SOURCE", commit),
        "machine": f"{platform.node()} {platform.machine()} {os.cpu_count()} cpus",
        "load_before": " ".join(f"{x:.1f}" for x in load0),
        "load_after": " ".join(f"{x:.1f}" for x in os.getloadavg()),
        "seconds": round(time.time() - t0),
        "repeat": size["repeat"],
        "noise": label(noise),
        "cell_seconds": size["cell_seconds"],
    }
    a.out.parent.mkdir(parents=True, exist_ok=True)
    a.out.with_suffix(".json").write_text(
        json.dumps({"meta": meta, "long": part, "cells": rows, "command": cli}, indent=1) + "\n"
    )
    text = report(meta, part, rows, a) + "\n".join(["", *command_table(cli)]) + "\n"
    a.out.with_suffix(".md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
