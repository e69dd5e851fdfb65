"""The report of ``benchmarks/batch_speed.py``: tables in Markdown and a plot of frames/s."""

from __future__ import annotations

from pathlib import Path

from benchmarks.meta import machine_line
from coupled_ik.naming import JOINT_TYPES


def _agreement_table(rows: list[dict]) -> list[str]:
    head = " | ".join(f"{jt} p50 / p99 / max" for jt in (*JOINT_TYPES, "all"))
    out = [
        f"| noise (deg) | start | frames (both converged) | {head} | RMSE PlaCo / batched (deg) "
        "| RMSE rel. | same steps | within bound |",
        "|" + "---|" * (len(JOINT_TYPES) + 7),
    ]
    for r in rows:
        cells = " | ".join(
            "{:.1e} / {:.1e} / {:.1e}".format(*r[jt]) for jt in (*JOINT_TYPES, "all")
        )
        out.append(
            f"| {r['noise_deg']:g} | {r['mode']} | {r['frames']} ({r['converged_both']}) | "
            f"{cells} | {r['rmse_placo_deg']:.4f} / {r['rmse_batched_deg']:.4f} | "
            f"{100 * r['rmse_rel']:+.4f} % | {100 * r['same_iterations']:.1f} % | "
            f"{'yes' if r['within'] else 'NO'} |"
        )
    return out


def write_report(result: dict, md_path: Path, png_path: Path) -> None:
    m = result["machine"]
    lines = [
        "# The batched backend against the PlaCo path",
        "",
        f"Made by `{result.get('command', 'python -m benchmarks.batch_speed')}` "
        f"(`benchmarks/batch_speed.py`, its docstring says what is measured) on "
        f"{result.get('date', '?')}. {machine_line(m)}; shared machine, load average "
        f"{result['load_start']} at the start, {result['load_end']} at the end; "
        f"{result['seconds']:.0f} s.",
        "",
    ]
    made = result.get("agreement_made")
    if made:
        lines += [
            f"Part 1 (agreement) is from `{made['command']}` on {made['date']} "
            f"(code: {made['machine']['source']}; load {made['load_start']} -> "
            f"{made['load_end']}; {made['seconds']:.0f} s); parts 2-4 from this run.",
            "",
        ]
    if "agreement" in result:
        rows = result["agreement"]
        ok = all(r["within"] for r in rows)
        lines += [
            "## 1. Agreement with PlaCo (accuracy session)",
            "",
            "|difference| of the joint angles (deg) over the frames both backends converged, "
            "per joint type; bound: p99 <= 0.01 deg, max <= 0.1 deg, RMSE against the truth "
            f"within 1 % of PlaCo's. **Every cell within the bound: {'yes' if ok else 'no'}.**",
            "",
            *_agreement_table(rows),
            "",
        ]
    lines += _targets(result)
    lines += _end_to_end(result["end_to_end"])
    lines += _solve_alone(result["solve_alone"], png_path)
    lines += [
        "## 4. Profile of `coupled-ik solve --backend batched -j 1` (cProfile, in process)",
        "",
        "```",
        *result["profile"].strip().splitlines()[:45],
        "```",
        "",
    ]
    md_path.write_text("\n".join(lines))
    _plot(result["solve_alone"], png_path)


def _end_to_end(rows: list[dict]) -> list[str]:
    e2e = [r for r in rows if "backend" in r]
    agree = next(r for r in rows if "backend" not in r)
    fps = {(r["backend"], r["jobs"]): r["fps"] for r in e2e}
    lines = [
        "## 2. `coupled-ik solve` end to end",
        "",
        f"{e2e[0]['frames']} frames (free motion, 100 Hz, 0.5 deg noise), interpreter start and "
        "I/O included, the median of the interleaved rounds.",
        "",
        "| backend | jobs | wall (s) | frames/s | x PlaCo (same jobs) | CPU (s) | "
        "load at each run |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in e2e:
        ratio = r["fps"] / fps[("placo", r["jobs"])]
        cpu = f"{r['cpu_s']:.2f}" if "cpu_s" in r else "-"
        lines.append(
            f"| {r['backend']} | {r['jobs']} | {r['wall_s']:.2f} | {r['fps']:.0f} | "
            f"{ratio:.1f} | {cpu} | {'; '.join(str(x) for x in r['load'])} |"
        )
    a = agree["agreement_placo_j1_batched_j2_deg"]
    lines += [
        "",
        "CPU: user + system seconds of the command (all its threads and processes).",
        "",
        f"The outputs agree: placo `-j 1` against batched `-j 2`, |difference| p50 {a[0]:.1e}, "
        f"p99 {a[1]:.1e}, max {a[2]:.1e} deg (converged frames).",
        "",
    ]
    return lines


def _solve_alone(rows: list[dict], png_path: Path) -> list[str]:
    lines = [
        "## 3. The solve alone (one process), frames/s against recording length",
        "",
        "| frames | analytic_batch (floor) | batched (numba) | batched (numpy) | placo | "
        "floor / batched | load |",
        "|---|---|---|---|---|---|---|",
    ]
    for r in rows:

        def f(k, r=r):
            return f"{r[k]:.0f}" if k in r else "-"

        ratio = r["analytic_batch"] / r["batched_numba"]
        lines.append(
            f"| {r['frames']} | {f('analytic_batch')} | {f('batched_numba')} | "
            f"{f('batched_numpy')} | {f('placo')} | {ratio:.1f} | {r['load']} |"
        )
    return [*lines, "", f"![frames/s against recording length]({png_path.name})", ""]


def _plot(rows: list[dict], path: Path) -> None:
    # lazy: matplotlib is the bench extra
    import matplotlib

    matplotlib.use("Agg")
    # lazy: pyplot after the Agg backend is chosen
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for key, label in (
        ("analytic_batch", "closed form, vectorized (floor)"),
        ("batched_numba", "batched (numba)"),
        ("batched_numpy", "batched (numpy)"),
        ("placo", "PlaCo"),
    ):
        pts = [(r["frames"], r[key]) for r in rows if key in r]
        if pts:
            ax.plot(*zip(*pts), marker="o", label=label)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("frames in the recording")
    ax.set_ylabel("frames/s (solve alone, one process)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _targets(result: dict) -> list[str]:
    """The issue's speed targets, met or not, from the numbers below."""
    fps = {(r["backend"], r["jobs"]): r["fps"] for r in result["end_to_end"] if "backend" in r}
    alone = result["solve_alone"]
    floor = max(r["analytic_batch"] / r["batched_numba"] for r in alone)
    rates = [r["batched_numba"] for r in alone]
    spread = max(rates) / min(rates) - 1.0
    two = fps[("batched", 2)]
    ratio = two / fps[("placo", 2)]

    def met(ok: bool) -> str:
        return "met" if ok else "NOT met"

    return [
        "## Targets",
        "",
        f"- `coupled-ik solve --jobs 2`: {two:.0f} frames/s ({met(two >= 50000)}: >= 50 000), "
        f"{ratio:.1f}x PlaCo's in the same run ({met(ratio >= 8)}: >= 8x).",
        f"- The solve alone, one process, {alone[0]['frames']}..{alone[-1]['frames']} frames: at "
        f"worst {floor:.1f}x the closed-form "
        f"floor ({met(floor <= 5)}: within 5x).",
        f"- frames/s across {alone[0]['frames']}..{alone[-1]['frames']} frames: spread "
        f"{100 * spread:.0f} % ({met(spread <= 0.2)}: within 20 %).",
        "",
        "Every number was taken on a shared 2-core machine at the load averages given with it.",
        *_startup(result),
        "",
    ]


def _startup(result: dict) -> list[str]:
    s = result.get("startup")
    if not s:
        return []
    ready = s.get("kernel_ready_s")
    tail = (
        f"; with the batched kernel made ready as well (numba and its compile cache, which solve "
        f"loads in a thread while it reads the recording): {ready:.2f} s"
        if ready is not None
        else ""
    )
    return [
        "",
        f"Interpreter start and imports of the command (the CLI, pyarrow; the best of 3): "
        f"{s['imports_s']:.2f} s{tail} (load {s['load']}), part of every end-to-end run.",
    ]
