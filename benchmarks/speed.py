"""Speed benchmark: per-frame latency and throughput of every solver, side by side.

Run from the repository root::

    .venv/bin/python -m benchmarks.speed            # full size (writes results/speed.*)
    .venv/bin/python -m benchmarks.speed --quick    # small (writes results/speed_quick.*)

What it measures, all through the public API (``solver.solve`` per frame, timed from outside):

1. The full hand (5 digits) on three scenarios: ``stream`` (a smooth free motion at 100 Hz,
   each frame warm-started from the previous solution), ``stream_noisy`` (the same with 1 mm
   and 2 deg of target noise per axis) and ``cold`` (independent random postures, every frame
   from scratch). Variants: CoupledSolver (defaults, and with the coupling off), QPSolver,
   DLSSolver, real KDL (``ChainIkSolverPos_NR_JL`` and ``_LMA``, one chain per digit, in a
   worker process with Debian's numpy 1), pink (FrameTask + JointCouplingTask) and the
   closed-form AnalyticFingerSolver, per frame and vectorized over the whole batch (the floor).
   Ratios to the floor and to KDL NR_JL, and the joint error against the ground truth next to
   the speed.
2. Cost against the number of digits (1..5, streaming).
3. Cost against the number of frames (streaming batches of growing size; wall time included,
   which for KDL contains the worker process start and the file exchange).
4. Where CoupledSolver's time goes: PlaCo's QP steps against the Python around them, and two
   measured what-ifs (the step tolerance; tasks of absent digits).

The machine is shared with other work: every timing is a median over ``--repeats`` runs of each
frame, and the load average is recorded before and after.
"""

from __future__ import annotations

import argparse
import contextlib
import datetime as _dt
import importlib.metadata
import json
import math
import os
import platform
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

if __package__ in (None, ""):  # run as a script: make the repository importable
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from benchmarks.peers.kdl import KDLPeer, kdl_available  # noqa: E402
from benchmarks.peers.pink_peer import PinkSolver, pink_available  # noqa: E402
from benchmarks.scenarios import random_postures, stream_postures  # noqa: E402
from coupled_ik.compare import AnalyticBatchRunner, Comparison, Scenario, compare  # noqa: E402
from coupled_ik.ik import AnalyticFingerSolver, CoupledSolver, DLSSolver  # noqa: E402
from coupled_ik.ik.qp import QPSolver  # noqa: E402
from coupled_ik.models.hand import HandModel  # noqa: E402

RESULTS = Path(__file__).resolve().parent / "results"

SIZES = {
    "full": {
        "stream": 2000,
        "cold": 300,
        "repeats": 3,
        "digits_frames": 500,
        "frames": (100, 1000, 10000),
    },
    "quick": {"stream": 40, "cold": 10, "repeats": 1, "digits_frames": 20, "frames": (10, 100)},
}

DIGIT_ORDER = ("index", "middle", "ring", "little", "thumb")
FLOOR, KDL_REF = "analytic_batch", "kdl_nr_jl"


def variants(hand: HandModel, with_kdl: bool, with_pink: bool) -> dict[str, Callable | object]:
    """The solvers compared, by name (factories: each ``compare`` call builds fresh ones)."""
    v: dict[str, Callable | object] = {
        "analytic_batch": AnalyticBatchRunner,
        "analytic": AnalyticFingerSolver,
        "coupled": CoupledSolver,
        "coupled_nocoupling": lambda h: CoupledSolver(h, coupling=None),
        "qp": QPSolver,
        "dls": DLSSolver,
    }
    if with_kdl:
        v["kdl_nr_jl"] = lambda h: KDLPeer(h, "nr_jl")
        v["kdl_lma"] = lambda h: KDLPeer(h, "lma")
    if with_pink:
        v["pink"] = PinkSolver
    return v


# -- machine and versions -----------------------------------------------------------------------
def machine_info() -> dict:
    cpu = platform.processor() or "unknown"
    with contextlib.suppress(OSError):
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    versions = {}
    for pkg in ("numpy", "pin", "placo", "proxsuite", "qpsolvers", "pin-pink", "scipy"):
        try:
            versions[pkg] = importlib.metadata.version(pkg)
        except importlib.metadata.PackageNotFoundError:
            versions[pkg] = None
    ok, kdl = kdl_available()
    versions["kdl (worker)"] = kdl if ok else f"missing: {kdl}"
    commit = None
    with contextlib.suppress(OSError, subprocess.CalledProcessError):
        commit = subprocess.run(
            ["git", "rev-parse", "--short", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
            cwd=Path(__file__).resolve().parents[1],
        ).stdout.strip()
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "platform": platform.platform(),
        "versions": versions,
        "git_commit": commit,
    }


def load_average() -> list[float] | None:
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except OSError:
        return None


# -- the parts ----------------------------------------------------------------------------------
def main_tables(hand, vs, size, seed) -> Comparison:
    q_stream = stream_postures(hand, size["stream"], seed=seed)
    q_cold = random_postures(hand, size["cold"], seed=seed + 1)
    scenarios = [
        Scenario.from_postures("stream", hand, q_stream, mode="stream"),
        Scenario.from_postures(
            "stream_noisy",
            hand,
            q_stream,
            mode="stream",
            position_noise_mm=1.0,
            orientation_noise_deg=2.0,
            seed=seed + 2,
        ),
        Scenario.from_postures("cold", hand, q_cold, mode="cold", q0=None),
    ]
    table = compare(hand, vs, scenarios, repeats=size["repeats"])
    for sc in scenarios:
        rows = [r for r in table.rows if r["scenario"] == sc.name]
        ref = {r["variant"]: r["latency_p50_us"] for r in rows}
        for r in rows:
            for key, name in (("x_floor", FLOOR), ("x_kdl", KDL_REF)):
                base = ref.get(name)
                r[key] = r["latency_p50_us"] / base if base else math.nan
    return table


def digits_table(hand, vs, size, seed) -> Comparison:
    q = stream_postures(hand, size["digits_frames"], seed=seed + 3)
    full = Scenario.from_postures("stream", hand, q, mode="stream")
    scenarios = [
        full.subset(DIGIT_ORDER[:k], name=f"{k} digit{'s' if k > 1 else ''}") for k in range(1, 6)
    ]
    return compare(hand, vs, scenarios, repeats=size["repeats"])


def frames_table(hand, vs, size, seed) -> Comparison:
    picked = {
        k: vs[k] for k in ("analytic_batch", "analytic", "coupled", "dls", KDL_REF) if k in vs
    }
    rows, results = [], {}
    q_all = stream_postures(hand, max(size["frames"]), seed=seed + 4)
    for n in size["frames"]:
        sc = Scenario.from_postures(f"{n} frames", hand, q_all[:n], mode="stream")
        t = compare(hand, picked, [sc], repeats=1)
        for r in t.rows:
            r["frames_per_s_wall"] = n / r["wall_s"] if r.get("wall_s") else math.nan
        rows += t.rows
        results.update(t.results)
    return Comparison(rows, results)


class _Timed:
    """Delegates to an object, accumulating the time spent in some of its methods."""

    def __init__(self, inner, methods, clock=time.perf_counter):
        object.__setattr__(self, "_inner", inner)
        object.__setattr__(self, "_acc", dict.fromkeys(methods, 0.0))
        object.__setattr__(self, "_calls", dict.fromkeys(methods, 0))
        object.__setattr__(self, "_clock", clock)

    def __getattr__(self, name):
        attr = getattr(self._inner, name)
        if name not in self._acc:
            return attr

        def timed(*args, **kwargs):
            t0 = self._clock()
            try:
                return attr(*args, **kwargs)
            finally:
                self._acc[name] += self._clock() - t0
                self._calls[name] += 1

        return timed

    def __setattr__(self, name, value):
        setattr(self._inner, name, value)


def profile_coupled(hand, size, seed) -> dict:
    """Where one streaming CoupledSolver frame spends its time (us per frame, medians)."""
    q = stream_postures(hand, size["stream"], seed=seed)
    frames = [hand.fingertip_frames(x) for x in q]
    per_repeat = []
    for _ in range(size["repeats"]):
        solver = CoupledSolver(hand)
        ik = _Timed(solver.ik, ("solve",))
        robot = _Timed(solver.robot, ("update_kinematics",))
        solver.ik, solver.robot = ik, robot
        parts = {}
        for name in ("_check_targets", "_quality_from_robot", "_configure", "_set_q"):
            timed = _Timed(solver, (name,))
            parts[name] = timed
            object.__setattr__(solver, name, timed.__getattr__(name))
        prev = q[0]
        iters = 0
        t0 = time.perf_counter()
        for f in frames:
            sol = solver.solve(f, prev)
            prev = sol.q_array
            iters += sol.iterations
        total = time.perf_counter() - t0
        n = len(frames)
        rec = {
            "total": total / n,
            "qp_steps (PlaCo ik.solve)": ik._acc["solve"] / n,
            "update_kinematics": robot._acc["update_kinematics"] / n,
        }
        for name, t in parts.items():
            rec[name] = t._acc[name] / n
        rec["rest of solve (targets into tasks, Solution, numpy glue)"] = rec["total"] - sum(
            v for k, v in rec.items() if k != "total"
        )
        rec["iterations_per_frame"] = iters / n
        rec["us_per_qp_step"] = ik._acc["solve"] / max(ik._calls["solve"], 1)
        per_repeat.append(rec)
    keys = per_repeat[0].keys()
    out = {k: float(np.median([r[k] for r in per_repeat])) for k in keys}
    # A bare QP step with the same task set, repeated in place (no Python in between).
    solver = CoupledSolver(hand)
    solver.solve(frames[0], q[0])
    reps = 2000 if size is SIZES["full"] else 200
    t0 = time.perf_counter()
    for _ in range(reps):
        solver.ik.solve(False)
    out["bare_ik_solve_us"] = (time.perf_counter() - t0) / reps * 1e6
    return out


def coupled_what_if(hand, size, seed) -> tuple[Comparison, list[dict]]:
    """Measured what-ifs for CoupledSolver's speed, without changing it.

    1. The step tolerance (default 1e-7 rad on the largest joint step) against iterations,
       latency and joint error, streaming clean and noisy targets.
    2. The cost of one bare PlaCo QP step against the digits whose tasks exist: CoupledSolver
       keeps every digit's tasks and zeroes the weights of absent digits; here the absent
       digits' tasks are removed from a solver instance.
    """
    q = stream_postures(hand, size["digits_frames"], seed=seed)
    clean = Scenario.from_postures("stream", hand, q, mode="stream")
    noisy = Scenario.from_postures(
        "stream_noisy", hand, q, position_noise_mm=1.0, orientation_noise_deg=2.0, seed=seed + 2
    )
    vs = {
        f"tolerance {tol:g} rad": (lambda h, tol=tol: CoupledSolver(h, tolerance=tol))
        for tol in (1e-7, 1e-6, 1e-5, 1e-4)
    }
    table = compare(hand, vs, [clean, noisy], repeats=size["repeats"])
    frames = [hand.fingertip_frames(x) for x in q[:20]]
    reps = 2000 if size is SIZES["full"] else 200
    steps = []
    for k in range(1, 6):
        solver = CoupledSolver(hand)
        solver.solve(frames[10], q[10])
        keep = DIGIT_ORDER[:k]
        for d in DIGIT_ORDER[k:]:
            solver.ik.remove_task(solver._pos_tasks[d])
            for task in solver._ori_tasks[d]:
                solver.ik.remove_task(task)
            if d in solver._gear_tasks:
                solver.ik.remove_task(solver._gear_tasks[d])
        times = []
        for _ in range(size["repeats"]):
            t0 = time.perf_counter()
            for _ in range(reps):
                solver.ik.solve(False)
            times.append((time.perf_counter() - t0) / reps)
        steps.append(
            {
                "digits_with_tasks": ", ".join(keep),
                "tasks": solver.ik.tasks_count(),
                "bare_step_us": float(np.median(times) * 1e6),
            }
        )
    return table, steps


# -- report -------------------------------------------------------------------------------------
MAIN_COLUMNS = (
    "variant",
    "latency_p50_us",
    "latency_p99_us",
    "throughput_fps",
    "x_floor",
    "x_kdl",
    "converged_pct",
    "iterations_mean",
    "rmse_all_deg",
    "max_joint_error_deg",
    "tip_error_mean_mm",
    "timing",
)


def pivot(table: Comparison, value: str, fmt: str = "{:,.0f}") -> str:
    """Variants as rows, scenarios as columns."""
    scen = list(dict.fromkeys(r["scenario"] for r in table.rows))
    var = list(dict.fromkeys(r["variant"] for r in table.rows))
    lines = ["| variant | " + " | ".join(scen) + " |", "|---" * (len(scen) + 1) + "|"]
    for v in var:
        cells = []
        for s in scen:
            x = table.row(v, s).get(value, math.nan)
            cells.append("-" if x is None or not math.isfinite(x) else fmt.format(x))
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def write_report(
    path_md: Path, meta: dict, main: Comparison, digits, frames, prof, what_if, steps
) -> None:
    out = []
    w = out.append
    w("# Speed benchmark\n\n")
    w(f"Command: `{meta['command']}` ({meta['size']} size), {meta['date']}.\n\n")
    m = meta["machine"]
    w(
        f"Machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, {m['platform']}; "
        f"git {m['git_commit']}. Load average (1, 5, 15 min) before {meta['load_before']}, "
        f"after {meta['load_after']}. Run time {meta['elapsed_s']:.0f} s.\n\n"
    )
    w(
        "Versions: "
        + ", ".join(f"{k} {v}" for k, v in m["versions"].items() if v is not None)
        + ".\n\n"
    )
    w(
        f"The machine is shared with other engineers running tests: every per-frame time is "
        f"the median over {meta['repeats']} runs of that frame, and tables report the median "
        f"(p50) and 99th percentile (p99) over frames. Latencies in microseconds (us), "
        f"throughput in frames per second of summed frame time, joint errors in degrees, "
        f"fingertip errors in millimetres.\n\n"
    )
    w(
        "Timing is through each variant's public API, from outside: `solver.solve(targets, q0)` "
        "per frame for the in-process solvers. KDL runs in a worker process (Debian's "
        "python3-pykdl is built for numpy 1); its per-frame time is measured inside the "
        "worker around the KDL calls of all five chains, numpy-to-KDL conversions included, "
        "process start and file exchange excluded (they are in `wall_s` of the frames table). "
        "`analytic_batch` solves all frames of a scenario in one vectorized call per digit; "
        "its per-frame time is the batch time divided by the frames (the floor).\n\n"
    )
    for sc, title in (
        ("stream", "Full hand, streaming (warm starts), clean targets"),
        ("stream_noisy", "Full hand, streaming, targets with 1 mm and 2 deg noise per axis"),
        ("cold", "Full hand, cold starts (independent random postures)"),
    ):
        frames_n = main.select(scenario=sc).rows[0]["frames"]
        w(f"\n## {title} ({frames_n} frames)\n\n")
        w(
            "`x_floor`, `x_kdl`: p50 latency relative to `analytic_batch` and to `kdl_nr_jl`. "
            "`rmse_all_deg`: joint RMSE over all 20 joints against the ground truth.\n\n"
        )
        w(main.select(scenario=sc).to_markdown(columns=MAIN_COLUMNS))
    w("\n## Cost against the number of digits (streaming, p50 us per frame)\n\n")
    w("Digits added in the order index, middle, ring, little, thumb.\n\n")
    w(pivot(digits, "latency_p50_us"))
    w("\nJoint RMSE (deg) in the same runs:\n\n")
    w(pivot(digits, "rmse_all_deg", "{:.3f}"))
    w("\n## Cost against the number of frames (streaming, full hand)\n\n")
    w(
        "`latency_p50_us`: per frame (in-worker for KDL); `frames_per_s_wall`: frames divided "
        "by the wall time of the whole run, overheads included (for KDL: the worker start, "
        "the .npy exchange).\n\n"
    )
    w(
        frames.to_markdown(
            columns=(
                "variant",
                "scenario",
                "latency_p50_us",
                "latency_p99_us",
                "throughput_fps",
                "wall_s",
                "frames_per_s_wall",
            )
        )
    )
    w("\n## Where CoupledSolver's time goes (streaming, full hand, us per frame)\n\n")
    w("| part | us per frame |\n|---|---|\n")
    for k, v in prof.items():
        if k in ("iterations_per_frame", "us_per_qp_step", "bare_ik_solve_us"):
            continue
        w(f"| {k} | {v * 1e6:.1f} |\n")
    w(
        f"\n{prof['iterations_per_frame']:.2f} QP steps per frame, "
        f"{prof['us_per_qp_step'] * 1e6:.1f} us per `ik.solve(True)` call in the stream; a bare "
        f"`ik.solve(False)` repeated in place takes {prof['bare_ik_solve_us']:.1f} us.\n"
    )
    w("\nWhat-if 1, the step tolerance (streaming, full hand):\n\n")
    w(
        what_if.to_markdown(
            columns=(
                "variant",
                "scenario",
                "latency_p50_us",
                "latency_p99_us",
                "iterations_mean",
                "converged_pct",
                "rmse_all_deg",
                "max_joint_error_deg",
            )
        )
    )
    w(
        "\nWhat-if 2, one bare PlaCo QP step against the digits whose tasks exist "
        "(CoupledSolver keeps all five digits' tasks, absent digits at weight 0):\n\n"
    )
    w("| digits with tasks | tasks | us per bare step |\n|---|---|---|\n")
    for r in steps:
        w(f"| {r['digits_with_tasks']} | {r['tasks']} | {r['bare_step_us']:.1f} |\n")
    notes = meta.get("kdl_notes") or {}
    if notes:
        w("\n## KDL return codes (0 = success, -5 = E_MAX_ITERATIONS_EXCEEDED, ...)\n\n")
        for key, v in notes.items():
            w(f"- {key}: {json.dumps(v)}\n")
    path_md.write_text("".join(out))


def run(argv: list[str] | None = None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="small sizes (a smoke run)")
    parser.add_argument("--repeats", type=int, default=None, help="timed runs per frame")
    parser.add_argument("--out", type=Path, default=None, help="output directory")
    parser.add_argument("--no-kdl", action="store_true", help="leave out real KDL")
    parser.add_argument("--no-pink", action="store_true", help="leave out pink")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    size_name = "quick" if args.quick else "full"
    size = dict(SIZES[size_name])
    if args.repeats:
        size["repeats"] = args.repeats
    out_dir = args.out or RESULTS
    out_dir.mkdir(parents=True, exist_ok=True)
    stem = "speed_quick" if args.quick else "speed"

    with_kdl = not args.no_kdl and kdl_available()[0]
    with_pink = not args.no_pink and pink_available()[0]
    hand = HandModel.default("right")
    vs = variants(hand, with_kdl, with_pink)
    load_before = load_average()
    t0 = time.perf_counter()
    main = main_tables(hand, vs, size, args.seed)
    digits = digits_table(hand, vs, size, args.seed)
    frames = frames_table(hand, vs, size, args.seed)
    prof = profile_coupled(hand, size, args.seed)
    what_if, steps = coupled_what_if(hand, size, args.seed)
    elapsed = time.perf_counter() - t0
    meta = {
        "command": "python -m benchmarks.speed" + (" " + " ".join(argv) if argv else ""),
        "size": size_name,
        "sizes": {k: list(v) if isinstance(v, tuple) else v for k, v in size.items()},
        "repeats": size["repeats"],
        "date": _dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        "machine": machine_info(),
        "load_before": load_before,
        "load_after": load_average(),
        "elapsed_s": elapsed,
        "peers": {"kdl": with_kdl, "pink": with_pink},
        "kdl_notes": {
            f"{name} on {sc}": {
                k: v for k, v in res.notes.items() if k in ("return_codes", "failed", "crashed")
            }
            for (name, sc), res in main.results.items()
            if name.startswith("kdl")
        },
    }
    data = {
        "meta": meta,
        "main": json.loads(main.to_json())["rows"],
        "digits": json.loads(digits.to_json())["rows"],
        "frames": json.loads(frames.to_json())["rows"],
        "coupled_profile_s_per_frame": prof,
        "coupled_what_if_tolerance": json.loads(what_if.to_json())["rows"],
        "coupled_what_if_bare_step": steps,
    }
    (out_dir / f"{stem}.json").write_text(json.dumps(data, indent=2) + "\n")
    write_report(out_dir / f"{stem}.md", meta, main, digits, frames, prof, what_if, steps)
    return data


def main(argv: list[str] | None = None) -> int:
    run(sys.argv[1:] if argv is None else argv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
