"""The batched backend against the PlaCo path: the same answers, and how much faster.

Run from the repository root::

    .venv/bin/python -m benchmarks.batch_speed            # writes results/batched.{json,md,png}
    .venv/bin/python -m benchmarks.batch_speed --quick    # small (results/batched_quick.*)
    .venv/bin/python -m benchmarks.batch_speed --agreement-only      # part 1 alone, then
    .venv/bin/python -m benchmarks.batch_speed --agreement-from results/batched_agreement.json

(the last two: the agreement, which does not depend on the machine's load, made apart from
the timings, which do).

1. Agreement, on the accuracy benchmark's session (``benchmarks/accuracy_session.py``, its
   scenarios at every noise level): each scenario solved warm (a stream from the true first
   posture, at the scenario's rate) and cold (every frame from scratch) by CoupledSolver
   (PlaCo) and by BatchedSolver (its default kernel). Per cell the p50 / p99 / max of
   |difference| (deg) per joint type over the frames both converged, and the all-joint RMSE
   against the truth of each (deg). The bound: p99 <= 0.01 deg, max <= 0.1 deg, RMSE within
   1 % of PlaCo's, in every cell.
2. ``coupled-ik solve`` end to end on a simulated recording (free motion at 100 Hz, 0.5 deg
   sensor noise, the speed benchmark's): a subprocess, interpreter start and I/O included,
   frames / wall time and its CPU time, both backends with ``--jobs 1`` and ``--jobs 2``,
   interleaved (every configuration once per round), the median of the rounds; and the
   interpreter start with the command's imports alone (the best of 3).
3. The solve alone, in one process: BatchedSolver's ``solve_trajectory`` (numba kernel and
   numpy lockstep) against the closed form vectorized over all frames (``analytic_batch``,
   the floor) and PlaCo's ``solve_trajectory``, on recordings of 10^3 to 10^6 frames (the
   100 000 frames tiled beyond their length; PlaCo and numpy up to 10^5), frames/s; the
   fast ones the best of :data:`BEST_OF` rounds up to 10^4 frames.
4. A profile (cProfile) of one in-process solve of the recording through the pipeline.

The machine is shared: the load average is recorded with every number.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import json
import math
import pstats
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks.accuracy import SIZES
from benchmarks.accuracy_session import session_scenarios
from benchmarks.batch_speed_report import write_report
from benchmarks.meta import load_average, machine_info
from coupled_ik.ik import CoupledSolver
from coupled_ik.ik.analytic import AnalyticFingerSolver
from coupled_ik.ik.base import Trajectory
from coupled_ik.ik.batched import BatchedSolver
from coupled_ik.io.recordings import read_recording, read_table
from coupled_ik.models.glove import GloveModel
from coupled_ik.models.hand import HandModel
from coupled_ik.naming import DIGITS, JOINT_TYPES, joint_type
from coupled_ik.pipeline.batch import Pipeline

RESULTS = Path(__file__).resolve().parent / "results"
ROOT = Path(__file__).resolve().parents[1]
P99_DEG, MAX_DEG, RMSE_REL = 0.01, 0.1, 0.01

QUICK = {"e2e_frames": 20000, "repeats": 1, "lengths": (1000, 10000), "placo_max": 10000}
FULL = {"e2e_frames": 100000, "repeats": 2, "lengths": (1000, 10000, 100000, 1000000),
        "placo_max": 100000}  # fmt: skip
NUMPY_MAX = 100000
"""Longest recording the numpy lockstep is timed on (about 2 000 frames/s)."""
BEST_OF = 5
"""Rounds of the fast solves (closed form, numba) on recordings up to 10^4 frames, the best
kept (a 1 000-frame solve takes milliseconds: one round is mostly the machine's noise)."""


# -- 1. agreement -------------------------------------------------------------------------------
def _arrays(scenario):
    frames = scenario.frames
    valid = np.array([f is not None for f in frames])
    digits = list(next(f for f in frames if f is not None))
    eye = np.eye(4)
    return {d: np.stack([eye if f is None else f[d] for f in frames]) for d in digits}, valid


def _placo_cold(solver, targets, valid) -> Trajectory:
    out = Trajectory.empty(len(valid), solver.hand.joint_names, list(targets))
    for i in np.flatnonzero(valid):
        out.record(i, solver.solve({d: T[i] for d, T in targets.items()}))
    return out


def agreement(size_name: str) -> list[dict]:
    size = SIZES[size_name]
    rig, _, scenarios = session_scenarios(size, [size["step"]], size["noise"])
    hand = rig.hand
    placo, batched = CoupledSolver(hand), BatchedSolver(hand)
    types = np.array([joint_type(n) for n in hand.joint_names])
    rows = []
    for (_, noise), sc in scenarios.items():
        targets, valid = _arrays(sc)
        for mode in ("warm", "cold"):
            t0 = time.perf_counter()
            if mode == "warm":
                a = placo.solve_trajectory(targets, valid, q0=sc.q0, rate_hz=sc.rate_hz)
            else:
                a = _placo_cold(placo, targets, valid)
            t1 = time.perf_counter()
            if mode == "warm":
                b = batched.solve_trajectory(targets, valid, q0=sc.q0, rate_hz=sc.rate_hz)
            else:
                b = batched.solve_cold(targets, valid)
            t2 = time.perf_counter()
            both = a.converged & b.converged
            diff = np.degrees(np.abs(a.q - b.q))[both]
            row = {
                "noise_deg": noise, "mode": mode, "frames": int(valid.sum()),
                "converged_placo": int(a.converged.sum()),
                "converged_batched": int(b.converged.sum()),
                "converged_both": int(both.sum()),
                "same_iterations": float(np.mean(a.iterations[valid] == b.iterations[valid])),
                "placo_s": t1 - t0, "batched_s": t2 - t1,
            }  # fmt: skip
            for jt in (*JOINT_TYPES, "all"):
                d = diff if jt == "all" else diff[:, types == jt]
                d = d.ravel()
                row[jt] = [float(np.percentile(d, 50)), float(np.percentile(d, 99)), float(d.max())]
            ok = valid & np.all(np.isfinite(sc.q_true), axis=1)
            for name, t in (("placo", a), ("batched", b)):
                err = np.degrees(t.q[ok] - sc.q_true[ok])
                row[f"rmse_{name}_deg"] = float(np.sqrt(np.nanmean(err**2)))
            row["rmse_rel"] = row["rmse_batched_deg"] / row["rmse_placo_deg"] - 1.0
            p99, mx = row["all"][1], row["all"][2]
            row["within"] = bool(
                p99 <= P99_DEG and mx <= MAX_DEG and abs(row["rmse_rel"]) <= RMSE_REL
            )
            rows.append(row)
            print(f"agreement noise {noise} {mode}: p99 {p99:.2e} max {mx:.2e} deg", flush=True)
    return rows


# -- 2. end to end -------------------------------------------------------------------------------
def _cli(args: list[str]) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "coupled_ik.cli", *args]
    return subprocess.run(cmd, capture_output=True, text=True, check=True, cwd=ROOT)


def end_to_end(n: int, repeats: int, workdir: Path) -> list[dict]:
    rec = workdir / f"free_{n}.csv"
    _cli(["simulate", "-o", str(rec), "--motion", "free", "--noise-deg", "0.5", "--seed", "0",
          "--duration", f"{(n - 1) / 100.0:.2f}"])  # fmt: skip
    configs = [(b, j) for j in (1, 2) for b in ("placo", "batched")]
    runs: dict[tuple, list] = {c: [] for c in configs}
    _cli(
        [
            "solve",
            str(rec),
            "-o",
            str(workdir / "warm.csv"),
            "--no-progress",
            "-j",
            "1",
            "--backend",
            "batched",
        ]
    )  # fmt: skip  (the kernel's compile cache, not timed)
    for _ in range(repeats):
        for backend, jobs in configs:
            out = workdir / f"solved_{backend}_{jobs}.csv"
            load = load_average()
            cpu0 = _children_cpu()
            t0 = time.perf_counter()
            _cli(["solve", str(rec), "-o", str(out), "--no-progress", "-j", str(jobs),
                  "--backend", backend])  # fmt: skip
            wall, cpu = time.perf_counter() - t0, _children_cpu() - cpu0
            runs[(backend, jobs)].append((wall, load, cpu))
            print(f"e2e {backend} -j {jobs}: {wall:.1f} s (CPU {cpu:.1f} s)", flush=True)
    rows = []
    for (backend, jobs), measured in runs.items():
        wall = float(np.median([m[0] for m in measured]))
        rows.append({"backend": backend, "jobs": jobs, "frames": n, "wall_s": wall,
                     "fps": n / wall, "load": [m[1] for m in measured],
                     "cpu_s": float(np.median([m[2] for m in measured]))})  # fmt: skip
    a, b = read_table(workdir / "solved_placo_1.csv"), read_table(workdir / "solved_batched_2.csv")
    names = [c for c in a.names if c.endswith("_joint")]
    both = (a["converged"] == 1) & (b["converged"] == 1)
    d = np.degrees(np.abs(np.column_stack([a[c] - b[c] for c in names])))[both]
    rows.append({"agreement_placo_j1_batched_j2_deg": [float(np.percentile(d, 50)),
                 float(np.percentile(d, 99)), float(d.max())]})  # fmt: skip
    return rows, rec


def _children_cpu() -> float:
    """User + system CPU seconds of this process's finished children."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def startup(rounds: int = 3) -> dict:
    """Interpreter start and the imports of ``coupled-ik solve`` (the CLI and pyarrow), then
    with the batched kernel made ready too (numba and the kernel's compile cache loaded, in
    the foreground; solve loads it in a thread while it reads): the best of ``rounds`` runs
    of each, wall seconds."""
    cli = "import coupled_ik.cli.app, pyarrow.csv; coupled_ik.cli.app.build_parser()"
    ready = "from coupled_ik.ik import batched_warm; batched_warm.ensure_ready()"
    out = {}
    for key, code in (("imports_s", cli), ("kernel_ready_s", f"{cli}; {ready}")):
        walls = []
        for _ in range(rounds):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)
            walls.append(time.perf_counter() - t0)
        out[key] = min(walls)
    return {**out, "load": load_average()}


# -- 3. solve alone --------------------------------------------------------------------------------
def _targets(rec_path: Path):

    hand = HandModel.default("right")
    pipe = Pipeline(hand, GloveModel.default("right"), CoupledSolver(hand))
    rec = read_recording(rec_path)
    angles, ok, _ = pipe.glove_angles(rec)
    names = list(angles)
    mat = np.column_stack([angles[k] for k in names])
    targets, valid = pipe._chunk_targets(mat, names, ok, DIGITS, 0, len(ok))
    return hand, targets, valid, rec.frame_rate


def solve_alone(rec_path: Path, lengths, placo_max: int) -> list[dict]:
    hand, targets, valid, rate = _targets(rec_path)
    analytic = AnalyticFingerSolver(hand)
    solvers = {
        "batched_numba": BatchedSolver(hand, kernel="numba"),
        "batched_numpy": BatchedSolver(hand, kernel="numpy"),
        "placo": CoupledSolver(hand),
    }
    rows = []
    for n in lengths:
        reps = -(-n // len(valid))
        T = {d: np.concatenate([v] * reps)[:n] for d, v in targets.items()}
        ok = np.concatenate([valid] * reps)[:n]
        rounds = BEST_OF if n <= 10000 else 1
        row = {"frames": n, "load": load_average()}
        row["analytic_batch"] = n / _best(
            rounds, lambda T=T: [analytic.solve_digit(d, T[d]) for d in DIGITS]
        )
        for name, s in solvers.items():
            if (name == "placo" and n > placo_max) or (name == "batched_numpy" and n > NUMPY_MAX):
                continue
            fast = name == "batched_numba"
            row[name] = n / _best(
                rounds if fast else 1,
                lambda s=s, T=T, ok=ok: s.solve_trajectory(T, ok, rate_hz=rate),
            )
        rows.append(row)
        print(f"solve alone {n}: " + ", ".join(f"{k} {v:.0f}" for k, v in row.items()
                                                if isinstance(v, float)), flush=True)  # fmt: skip
    return rows


def _best(rounds: int, run) -> float:
    """The shortest wall time (s) of ``rounds`` calls of ``run()``."""
    best = math.inf
    for _ in range(rounds):
        t0 = time.perf_counter()
        run()
        best = min(best, time.perf_counter() - t0)
    return best


# -- 4. profile ------------------------------------------------------------------------------------
def profile(rec_path: Path, out_path: Path) -> str:
    code = (
        "from coupled_ik.cli import main; import sys; "
        f"main(['solve', {str(rec_path)!r}, '-o', {str(out_path)!r}, '--no-progress', "
        "'-j', '1', '--backend', 'batched'])"
    )
    prof = cProfile.Profile()
    prof.runctx(code, {}, {})
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).sort_stats("cumulative").print_stats(25)
    return buf.getvalue()


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--quick", action="store_true")
    p.add_argument("--skip-agreement", action="store_true")
    p.add_argument("--agreement-only", action="store_true",
                   help="only part 1, into results/<stem>_agreement.json")  # fmt: skip
    p.add_argument("--agreement-from", type=Path, metavar="JSON",
                   help="part 1 from an --agreement-only run (its code, date named)")  # fmt: skip
    p.add_argument("--out", type=Path, default=RESULTS,
                   help="folder of the results (default benchmarks/results)")  # fmt: skip
    args = p.parse_args(argv)
    size = QUICK if args.quick else FULL
    stem = "batched_quick" if args.quick else "batched"
    result = {
        "command": " ".join(["python -m benchmarks.batch_speed", *(argv or sys.argv[1:])]),
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": machine_info(with_kdl=False),
        "load_start": load_average(),
    }
    t0 = time.perf_counter()
    if args.agreement_from is not None:
        made = json.loads(args.agreement_from.read_text())
        result["agreement"] = made["agreement"]
        result["agreement_made"] = {k: made[k] for k in ("command", "date", "machine", "load_start",
                                                          "load_end", "seconds")}  # fmt: skip
    elif not args.skip_agreement:
        result["agreement"] = agreement("quick" if args.quick else "full")
    if args.agreement_only:
        result["load_end"], result["seconds"] = load_average(), time.perf_counter() - t0
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / f"{stem}_agreement.json").write_text(json.dumps(result, indent=1))
        return 0
    result["startup"] = startup()
    with tempfile.TemporaryDirectory() as tmp:
        work = Path(tmp)
        result["end_to_end"], rec = end_to_end(size["e2e_frames"], size["repeats"], work)
        result["solve_alone"] = solve_alone(rec, size["lengths"], size["placo_max"])
        result["profile"] = profile(rec, work / "profiled.csv")
    result["load_end"] = load_average()
    result["seconds"] = time.perf_counter() - t0
    args.out.mkdir(parents=True, exist_ok=True)
    (args.out / f"{stem}.json").write_text(json.dumps(result, indent=1))
    write_report(result, args.out / f"{stem}.md", args.out / f"{stem}.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
