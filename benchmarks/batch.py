"""``coupled-ik batch`` at scale: peak memory against recording length, throughput of local
and Dask workers, and the time to resume an interrupted batch.

Run from the repository root::

    .venv/bin/python -m benchmarks.batch              # writes results/batch.{json,md}
    .venv/bin/python -m benchmarks.batch --quick      # results/batch_quick.*

Measured, each in a fresh process (the real command, ``python -m coupled_ik.cli``):

- *memory* (``--memory-sizes N ...``, off by default: ``benchmarks/batch_memory.py`` measures
  it for CSV and Parquet, 1 and 2 workers): peak RSS (``ru_maxrss``) of ``batch --jobs 1``
  on one Parquet recording of N frames against ``solve --jobs 1`` (the recording held
  whole) up to 3x10^5 frames.
- *throughput*: frames/s of ``batch`` over ``--recordings`` simulated recordings of
  ``--minutes`` minutes (lengths spread evenly) with ``--jobs 1``, then ``--rounds`` rounds
  of ``--jobs 2``, a 2-worker Dask LocalCluster (``--dask-local 2``: its start-up inside the
  timing) and a cluster started beforehand (``--scheduler``), interleaved so that the Dask
  overhead is a ratio under the same load; with the peak RSS of the largest worker, and the
  parts of the overhead measured apart (the cluster's start, a fresh worker's import and
  pipeline build, a task's round trip).
- *resume*: the batch (``--jobs 2``) interrupted (SIGINT) once the outputs done (their
  manifests written) hold half of the frames, then rerun: the rerun's time against the
  uninterrupted run's share of the frames left (target: that share only).

The recordings are solved by the solve's default backend (``--backend auto``); the report
names the one that ran, from the outputs' manifests.

The machine is shared with other work: the load average before and after is recorded, and
the numbers move with it.
"""

from __future__ import annotations

import argparse
import json
import resource
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from benchmarks import meta

RESULTS = Path(__file__).resolve().parent / "results"
QUICK = {"memory_sizes": [10_000], "recordings": 4, "minutes": (0.1, 0.3)}
"""The sizes of ``--quick`` (a smoke run)."""
PY = sys.executable
RSS_CHILD = """
import json, resource, sys
from coupled_ik.cli import main
code = main(sys.argv[1:])
print(json.dumps({"code": code, "maxrss_kb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss,
    "children_maxrss_kb": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}))
"""


def run_measured(argv: list[str]) -> dict:
    """Run ``coupled-ik argv`` in a fresh Python; its exit code, wall time and peak RSS."""
    t0 = time.perf_counter()
    r = subprocess.run([PY, "-c", RSS_CHILD, *argv], capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"{argv} failed: {r.stderr[-2000:]}")
    out = json.loads(r.stdout.strip().splitlines()[-1])
    out["wall_s"] = wall
    return out


def simulate(path: Path, seconds: float, seed: int) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    args = ["-m", "coupled_ik.cli", "simulate", "-o", str(path), "--motion", "free"]
    subprocess.run(
        [PY, *args, "--duration", str(seconds), "--seed", str(seed)],
        check=True,
        capture_output=True,
    )


def tile(base: Path, out: Path, frames: int) -> None:
    """A recording of ``frames`` frames: ``base`` repeated with shifted times."""

    table = pq.read_table(base)
    n = table.num_rows
    t = table.column("time").to_numpy()
    period = t[-1] - t[0] + (t[1] - t[0])
    with pq.ParquetWriter(out, table.schema) as w:
        done, k = 0, 0
        while done < frames:
            part = table.slice(0, min(n, frames - done))
            times = pa.array(t[: part.num_rows] + k * period)
            w.write_table(part.set_column(part.schema.get_field_index("time"), "time", times))
            done += part.num_rows
            k += 1


def memory(work: Path, sizes: list[int], whole_sizes: list[int]) -> list[dict]:
    base = work / "base.parquet"
    simulate(base, 1000.0, 7)  # 100 001 frames
    rows = []
    for n in sizes:
        rec = work / f"long_{n}.parquet"
        tile(base, rec, n)
        out = work / f"mem_out_{n}"
        m = run_measured(["batch", str(rec), "-o", str(out), "--jobs", "1", "--no-progress"])
        row = {"frames": n, "batch_peak_rss_mb": m["maxrss_kb"] / 1024, "batch_s": m["wall_s"]}
        if n in whole_sizes:
            w = run_measured(
                [
                    "solve",
                    str(rec),
                    "-o",
                    str(work / "whole.parquet"),
                    "--jobs",
                    "1",
                    "--no-progress",
                ]
            )
            row.update(solve_peak_rss_mb=w["maxrss_kb"] / 1024, solve_s=w["wall_s"])
        rows.append(row)
        print(row, flush=True)
        rec.unlink()
    return rows


def make_lab(lab: Path, count: int, minutes: tuple[float, float]) -> tuple[Path, int]:
    """``count`` simulated recordings of ``minutes`` (spread evenly) in ``lab``, five
    participant folders; each one already there (a lab kept from an earlier run:
    ``--lab``) is reused. Returns the folder and the total frames (from the files)."""
    total = 0
    for i, m in enumerate(np.linspace(minutes[0], minutes[1], count)):
        path = lab / f"p{i % 5}" / f"rec{i:03d}.parquet"
        if not path.exists():
            simulate(path, 60.0 * m, 100 + i)
        total += pq.ParquetFile(path).metadata.num_rows
    return lab, total


def _run_row(label: str, work: Path, lab: Path, frames: int, extra: list[str]) -> dict:
    out = work / f"tp_{time.monotonic_ns()}"
    load = meta.load_average()
    m = run_measured(["batch", str(lab), "-o", str(out), "--no-progress", *extra])
    return {
        "backend": label,
        "solver_backend": solver_backend(out),
        "wall_s": m["wall_s"],
        "frames_per_s": frames / m["wall_s"],
        "worker_peak_rss_mb": max(m["maxrss_kb"], m["children_maxrss_kb"]) / 1024,
        "load_average": load,
    }


def solver_backend(out: Path) -> str:
    """What solved the outputs in ``out`` (placo or batched), as their manifests record it."""
    for path in out.rglob("*.manifest.json"):
        settings = json.loads(path.read_text())["settings"]
        return settings.get("estimator", {}).get("backend") or settings.get("backend", "?")
    return "?"


def throughput(work: Path, lab: Path, frames: int, rounds: int) -> tuple[list[dict], dict]:
    """Rows of 1 and 2 local workers and a 2-worker Dask LocalCluster, the last three
    interleaved over ``rounds`` (so that the ratios see the same load), and the Dask
    overhead's parts (:func:`dask_parts`)."""
    # lazy: distributed is the dask extra
    import distributed

    # numba compiles the batched kernel on an install's first run: once here, unmeasured
    first = min(lab.rglob("*.parquet"))
    run_measured(["batch", str(first), "-o", str(work / "warm"), "--no-progress"])
    rows = [_run_row("local, 1 worker", work, lab, frames, ["--jobs", "1"])]
    print(rows[-1], flush=True)
    parts = dask_parts()
    for _ in range(rounds):
        rows.append(_run_row("local, 2 workers", work, lab, frames, ["--jobs", "2"]))
        print(rows[-1], flush=True)
        label = "Dask LocalCluster, 2 workers (start-up included)"
        rows.append(_run_row(label, work, lab, frames, ["--dask-local", "2"]))
        print(rows[-1], flush=True)
        with (
            distributed.LocalCluster(
                n_workers=2, threads_per_worker=1, host="127.0.0.1", dashboard_address=None
            ) as cluster,
            distributed.Client(cluster) as client,
        ):
            label = "Dask LocalCluster, 2 workers (running before)"
            extra = ["--scheduler", cluster.scheduler_address]
            rows.append(_run_row(label, work, lab, frames, extra))
            rss = client.run(lambda: resource.getrusage(resource.RUSAGE_SELF).ru_maxrss)
            rows[-1]["worker_peak_rss_mb"] = max(rss.values()) / 1024
            print(rows[-1], flush=True)
    return rows, parts


def dask_parts() -> dict:
    """What a ``--dask-local 2`` run pays that the forked local workers do not: starting the
    LocalCluster (scheduler, 2 spawned worker processes), a worker's first import of
    coupled_ik and its pipeline build (the local workers inherit both), and the round trip of
    a task that does nothing (s)."""
    # lazy: the dask extra's backend, only for the Dask part of the run
    from coupled_ik.pipeline import dask_backend

    t0 = time.perf_counter()
    with dask_backend.client_for(None, 2) as client:
        started = time.perf_counter() - t0
        t1 = time.perf_counter()
        client.run(_warm_worker)
        warmed = time.perf_counter() - t1
        t2 = time.perf_counter()
        for k in range(20):
            client.submit(int, k, pure=False).result()
        trip = (time.perf_counter() - t2) / 20
    return {"cluster_start_s": started, "worker_import_and_build_s": warmed, "task_trip_s": trip}


def _warm_worker() -> None:
    # lazy: run in a fresh Dask worker, whose first import of the pipeline is what is timed
    from coupled_ik.pipeline import many

    many.pipeline_for(many.solve_args())


def resume(work: Path, lab: Path, count: int, frames: int) -> dict:
    """The batch (``--jobs 2``) uninterrupted, then interrupted (SIGINT) once the outputs done
    hold half of the ``frames``, then rerun: the rerun's time against the full run's share of
    the frames left (target: that share only)."""
    out = work / "resume"
    cmd = [PY, "-m", "coupled_ik.cli", "batch", str(lab), "-o", str(out), "-j", "2"]
    cmd.append("--no-progress")
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True)
    full = time.perf_counter() - t0
    out2 = work / "resume2"
    cmd[cmd.index(str(out))] = str(out2)
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        # Ctrl-C's default back: a command started in the background inherits SIGINT ignored
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    while _frames_done(out2) < frames / 2 and proc.poll() is None:
        time.sleep(0.05)
    proc.send_signal(signal.SIGINT)
    proc.wait()
    done, done_frames = len(list(out2.rglob("*.manifest.json"))), _frames_done(out2)
    t0 = time.perf_counter()
    r = subprocess.run(cmd, check=True, capture_output=True, text=True)
    rerun = time.perf_counter() - t0
    left = 1.0 - done_frames / frames
    return {
        "full_s": full,
        "interrupted_with_done": done,
        "interrupted_with_frames": done_frames,
        "of": count,
        "frames": frames,
        "rerun_s": rerun,
        "rerun_over_full": rerun / full,
        "rerun_over_left": rerun / (full * left) if left > 0 else None,
        "rerun_summary": r.stdout.strip(),
    }


def _frames_done(out: Path) -> int:
    """The frames of the outputs in ``out`` whose manifests are written."""
    total = 0
    for path in out.rglob("*.manifest.json"):
        try:
            total += json.loads(path.read_text())["frames"]
        except (OSError, ValueError, KeyError):  # being written: counted at the next look
            pass
    return total


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="small sizes (a smoke run)")
    p.add_argument(
        "--memory-sizes",
        type=int,
        nargs="*",
        default=[],
        help="frames of the memory part (none: skipped; benchmarks/batch_memory.py measures it)",
    )
    p.add_argument("--recordings", type=int, default=50)
    p.add_argument("--minutes", type=float, nargs=2, default=(1.0, 10.0))
    p.add_argument("--rounds", type=int, default=1, help="interleaved local/Dask rounds")
    p.add_argument(
        "--lab",
        type=Path,
        help="keep the simulated recordings in this folder and reuse those already there "
        "(simulating the full size takes many minutes; default: a temporary folder)",
    )
    args = p.parse_args(argv)
    if args.quick:
        sizes, count, minutes = QUICK["memory_sizes"], QUICK["recordings"], QUICK["minutes"]
        whole = sizes
    else:
        sizes, whole = args.memory_sizes, [n for n in args.memory_sizes if n <= 300_000]
        count, minutes = args.recordings, args.minutes
    load_before = meta.load_average()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="coupled_ik_batch.") as tmp:
        work = Path(tmp)
        mem = memory(work, sizes, whole) if sizes else []
        lab, frames = make_lab(args.lab or work / "lab", count, tuple(minutes))
        tp, parts = throughput(work, lab, frames, args.rounds)
        res = resume(work, lab, count, frames)
    data = {
        "argv": sys.argv[1:] if argv is None else list(argv),
        "machine": meta.machine_info(with_kdl=False),
        "load_average_before": load_before,
        "load_average_after": meta.load_average(),
        "wall_s": time.perf_counter() - t0,
        "memory": mem,
        "throughput": {
            "recordings": count,
            "minutes": list(minutes),
            "frames": frames,
            "solver_backend": tp[0]["solver_backend"],
            "rows": tp,
        },
        "dask_parts": parts,
        "resume": res,
    }
    name = "batch_quick" if args.quick else "batch"
    meta.write_report(RESULTS, name, data, report(data))
    return 0


def report(d: dict) -> str:
    tp, res, parts = d["throughput"], d["resume"], d["dask_parts"]
    lines = [
        "# Batch: local and Dask throughput, the Dask overhead, resume",
        "",
        f"`python -m benchmarks.batch {' '.join(d['argv'])}` ({d['wall_s']:.0f} s). "
        f"{meta.machine_line(d['machine'])}.",
        f"Load average (1, 5, 15 min) before {d['load_average_before']}, after "
        f"{d['load_average_after']}: the machine is shared with other work (2 cores), so the "
        "times are indicative; the ratios come from interleaved runs.",
        "",
        *_memory_lines(d["memory"]),
        f"## Throughput: {tp['recordings']} recordings of {tp['minutes'][0]}-{tp['minutes'][1]} "
        f"min, {tp['frames']} frames",
        "",
        f"Solved by the `{tp.get('solver_backend', '?')}` backend (the solve's default "
        "`--backend auto`, as the outputs' manifests record it).",
        "",
        meta.table(
            ["backend", "wall [s]", "frames/s", "peak RSS of a worker [MB]", "load (1 min)"],
            [
                [
                    r["backend"],
                    f"{r['wall_s']:.1f}",
                    f"{r['frames_per_s']:.0f}",
                    f"{r['worker_peak_rss_mb']:.0f}",
                    r["load_average"][0] if r.get("load_average") else "",
                ]
                for r in tp["rows"]
            ],
        ),
        "Wall times include the command's start (imports, models) and, for `--dask-local`, "
        "the cluster's.",
        "",
        *_overhead_lines(tp["rows"], parts),
        "## Resume after an interrupt at 50 %",
        "",
        *_resume_lines(res),
    ]
    return "\n".join(lines)


def _resume_lines(res: dict) -> list[str]:
    left = 1.0 - res["interrupted_with_frames"] / res["frames"]
    ratio = res["rerun_over_left"]
    verdict = "" if ratio is None else (" (met)" if ratio <= 1.15 else " (NOT met)")
    return [
        f"Uninterrupted (--jobs 2): {res['full_s']:.1f} s. Interrupted (SIGINT) once half the "
        f"frames were done: {res['interrupted_with_done']} of {res['of']} outputs, "
        f"{res['interrupted_with_frames']} of {res['frames']} frames ({100 * left:.0f} % left). "
        f"The rerun took {res['rerun_s']:.1f} s, {100 * res['rerun_over_full']:.0f} % of the "
        f"full run: {'-' if ratio is None else f'{ratio:.2f}'}x the full run's share of the "
        f"frames left (target: that share only, within 15 %{verdict}). "
        f"It said: {res['rerun_summary']}",
        "",
    ]


def _overhead_lines(rows: list[dict], parts: dict) -> list[str]:
    local = [r["wall_s"] for r in rows if r["backend"] == "local, 2 workers"]
    out = ["## Dask against local (2 workers each, interleaved)", ""]
    for label in (
        "Dask LocalCluster, 2 workers (start-up included)",
        "Dask LocalCluster, 2 workers (running before)",
    ):
        dask = [r["wall_s"] for r in rows if r["backend"] == label]
        ratios = [dk / lo - 1 for dk, lo in zip(dask, local)]
        text = ", ".join(f"{100 * x:+.1f} %" for x in ratios)
        verdict = "within" if max(ratios) <= 0.15 else "NOT within"
        out.append(f"- {label}: wall time {text} against local ({verdict} 15 %)")
    out += [
        "",
        "Where it goes (measured apart): the LocalCluster's start "
        f"{parts['cluster_start_s']:.1f} s; a fresh worker's import of coupled_ik and its "
        f"pipeline build {parts['worker_import_and_build_s']:.1f} s (both workers at once; "
        "the forked local workers inherit them); a task's round trip "
        f"{1e3 * parts['task_trip_s']:.1f} ms.",
        "",
    ]
    return out


def _memory_lines(mem: list[dict]) -> list[str]:
    if not mem:
        return [
            "Memory against length: `benchmarks/batch_memory.py` (results/batch_memory.md).",
            "",
        ]
    head = ["frames", "batch peak RSS [MB]", "batch wall [s]", "solve peak RSS [MB]"]
    rows = [
        [
            r["frames"],
            f"{r['batch_peak_rss_mb']:.0f}",
            f"{r['batch_s']:.1f}",
            f"{r.get('solve_peak_rss_mb', float('nan')):.0f}",
        ]
        for r in mem
    ]
    return ["## Peak RSS against frames (one recording, --jobs 1)", "", meta.table(head, rows)]


if __name__ == "__main__":
    sys.exit(main())
