"""Peak memory of ``coupled-ik batch`` against a recording's length: CSV and Parquet inputs,
``--jobs 1`` (the recording solved in the command's process, in blocks) and ``--jobs 2``
(chunks of it in forked workers, joined by the parent).

Run from the repository root (``nice``: it takes a while)::

    nice -n 10 .venv/bin/python -m benchmarks.batch_memory            # results/batch_memory.*
    nice -n 10 .venv/bin/python -m benchmarks.batch_memory --quick    # results/batch_memory_quick.*

Each recording is a simulated 100 001-frame recording repeated with shifted times, written a
repetition at a time (Parquet row groups of 100 001 frames; CSV through pyarrow's writer),
and deleted after its runs. Each run is the real command in a fresh Python
(``benchmarks.batch.run_measured``), after one unmeasured run that fills numba's kernel cache
(a fresh install's first run compiles it); its peak RSS (``ru_maxrss``) is that of the
command's process, and with ``--jobs 2`` also that of its largest worker. The target: the peak flat
within 20 % from 10^5 frames up (the spread of the peaks from 10^5 up, against the peak at
10^5).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import pyarrow as pa
import pyarrow.csv as pacsv
import pyarrow.parquet as pq

from benchmarks import meta
from benchmarks.batch import RESULTS, run_measured, simulate, tile

SIZES = (10_000, 100_000, 1_000_000, 2_000_000)


def tile_csv(base: Path, out: Path, frames: int) -> None:
    """A CSV recording of ``frames`` frames: ``base`` repeated with shifted times."""

    table = pq.read_table(base)
    t = table.column("time").to_numpy()
    period = t[-1] - t[0] + (t[1] - t[0])
    with pacsv.CSVWriter(out, table.schema) as w:
        done, k = 0, 0
        while done < frames:
            part = table.slice(0, min(table.num_rows, frames - done))
            times = pa.array(t[: part.num_rows] + k * period)
            w.write_table(part.set_column(part.schema.get_field_index("time"), "time", times))
            done += part.num_rows
            k += 1


def measure(work: Path, sizes, formats, jobs, backend: str) -> list[dict]:
    base = work / "base.parquet"
    simulate(base, 1000.0, 7)  # 100 001 frames
    warm = work / "warm.parquet"
    tile(base, warm, 10_000)
    # numba compiles the batched kernel on an install's first run (its peak is the compiler's):
    # once here, unmeasured, so that every row loads it from the cache as a user's run does
    run_measured(["batch", str(warm), "-o", str(work / "warm"), "--backend", backend])
    rows = []
    for fmt in formats:
        for n in sizes:
            rec = work / f"long_{n}.{fmt}"
            (tile if fmt == "parquet" else tile_csv)(base, rec, n)
            for j in jobs:
                out = work / f"out_{fmt}_{n}_{j}"
                argv = ["batch", str(rec), "-o", str(out), "--jobs", str(j), "--no-progress"]
                load = meta.load_average()
                m = run_measured([*argv, "--force", "--backend", backend])
                row = {
                    "format": fmt,
                    "frames": n,
                    "jobs": j,
                    "input_mb": rec.stat().st_size / 2**20,
                    "peak_rss_mb": m["maxrss_kb"] / 1024,
                    "worker_peak_rss_mb": m["children_maxrss_kb"] / 1024 if j > 1 else None,
                    "wall_s": m["wall_s"],
                    "load_average": load,
                }
                rows.append(row)
                print(row, flush=True)
                for f in sorted(out.rglob("*"), reverse=True):
                    f.unlink() if f.is_file() else f.rmdir()
            rec.unlink()
    return rows


def spread(rows: list[dict], key: str) -> float | None:
    """(max - min) / the value at 10^5 of ``key`` over the rows from 10^5 frames up."""
    big = [r for r in rows if r["frames"] >= 100_000 and r[key] is not None]
    ref = [r[key] for r in big if r["frames"] == 100_000]
    if len(big) < 2 or not ref:
        return None
    values = [r[key] for r in big]
    return (max(values) - min(values)) / ref[0]


def report(d: dict) -> str:
    rows = d["rows"]
    lines = [
        "# Batch peak memory against recording length",
        "",
        f"`python -m benchmarks.batch_memory {' '.join(d['argv'])}` ({d['wall_s']:.0f} s). "
        f"{meta.machine_line(d['machine'])}. Backend `{d['backend']}`.",
        f"Load average (1, 5, 15 min) before {d['load_average_before']}, after "
        f"{d['load_average_after']} (the machine is shared; memory does not depend on it, "
        "times do).",
        "",
        meta.table(
            ["format", "jobs", "frames", "input [MB]", "peak RSS [MB]", "largest worker [MB]"]
            + ["wall [s]", "load (1 min)"],
            [
                [
                    r["format"],
                    r["jobs"],
                    r["frames"],
                    f"{r['input_mb']:.0f}",
                    f"{r['peak_rss_mb']:.0f}",
                    "-" if r["worker_peak_rss_mb"] is None else f"{r['worker_peak_rss_mb']:.0f}",
                    f"{r['wall_s']:.0f}",
                    r["load_average"][0],
                ]
                for r in rows
            ],
        ),
        "Spread of the peak from 10^5 frames up, against its value at 10^5 (target: within 20 %):",
        "",
    ]
    for fmt in sorted({r["format"] for r in rows}):
        for j in sorted({r["jobs"] for r in rows}):
            sel = [r for r in rows if r["format"] == fmt and r["jobs"] == j]
            for key, what in [("peak_rss_mb", "command"), ("worker_peak_rss_mb", "worker")]:
                s = spread(sel, key)
                if s is not None:
                    top = max(r["frames"] for r in sel)
                    verdict = "within" if s <= 0.20 else "NOT within"
                    lines.append(
                        f"- {fmt}, --jobs {j}, {what}: {100 * s:.0f} % up to {top} frames "
                        f"({verdict} 20 %)"
                    )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--quick", action="store_true", help="10^4 and 10^5 frames (a smoke run)")
    p.add_argument("--sizes", type=int, nargs="+", default=list(SIZES))
    p.add_argument("--formats", nargs="+", default=["parquet", "csv"])
    p.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    p.add_argument("--backend", default="placo", choices=("placo", "batched"))
    p.add_argument("--name", default=None, help="results file name (default batch_memory)")
    args = p.parse_args(argv)
    sizes = [10_000, 100_000] if args.quick else args.sizes
    t0 = time.perf_counter()
    load_before = meta.load_average()
    with tempfile.TemporaryDirectory(prefix="coupled_ik_batch_memory.") as tmp:
        rows = measure(Path(tmp), sizes, args.formats, args.jobs, args.backend)
    data = {
        "argv": sys.argv[1:] if argv is None else list(argv),
        "machine": meta.machine_info(with_kdl=False),
        "backend": args.backend,
        "load_average_before": load_before,
        "load_average_after": meta.load_average(),
        "wall_s": time.perf_counter() - t0,
        "rows": rows,
    }
    name = args.name or ("batch_memory_quick" if args.quick else "batch_memory")
    meta.write_report(RESULTS, name, data, report(data))
    return 0


if __name__ == "__main__":
    sys.exit(main())
