"""The report of benchmarks/adaptive.py: the per-cell table with the issue's targets, the plot
of error against noise per variant, and the table of a stopped run's log."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

COUPLED = ("grasp",)
"""The motions whose DIP follows the PIP (the DIP target applies there)."""
VARIANTS = ("dls", "uncoupled", "defaults", "oracle", "adaptive", "adaptive_floor")
REPORT_SEED = 1000
"""The first seed of the report runs (the development runs use --seed 0)."""


def label(noise) -> str:
    family, level = noise
    if family == "sensor":
        return f"sensor {level:g} deg"
    return f"target {level[0]:g} mm {level[1]:g} deg"


ADAPTIVE = ("adaptive", "adaptive_floor")
"""The adaptive variants the targets are judged on (the table's target columns: those of
:data:`TABLE_ADAPTIVE`; the counts: each)."""
TABLE_ADAPTIVE = "adaptive_floor"


def targets_met(row: dict, variant: str = TABLE_ADAPTIVE) -> dict[str, bool | None]:
    """The issue's targets for an adaptive variant on one cell (None where a target does not
    apply)."""
    v = row["variants"]
    a = v[variant]
    return {
        "within 5 % of oracle": a["all"] <= 1.05 * v["oracle"]["all"],
        "<= 2 % worse than uncoupled": a["all"] <= 1.02 * v["uncoupled"]["all"],
        "DIP >= 30 % below DLS": (a["dip"] <= 0.7 * v["dls"]["dip"])
        if row["motion"] in COUPLED
        else None,
        "cost <= 1.3x defaults": a["ms_per_frame"] <= 1.3 * v["defaults"]["ms_per_frame"],
    }


def write_report(path: Path) -> None:
    """The markdown table (``<path>.md``) and the plot (``<path>.png``) of a results file."""
    data = json.loads(Path(path).read_text())
    meta, rows = data["meta"], data["rows"]
    yes = {True: "met", False: "NOT met", None: "-"}
    lines = [
        "# Adaptive estimation against fixed priors (benchmarks/adaptive.py)",
        "",
        f"Command: `{meta['command']}`; commit {meta['commit']}; {meta['date']}; "
        f"{meta['machine']}; {meta['seconds']} s. Seeds from {meta.get('seed', REPORT_SEED)} "
        "(the adaptive constants and variant were chosen on --seed 0). All-joint RMSE and "
        "long-finger DIP RMSE "
        "(deg) per variant; ms: solve time per frame (the oracle's is its grid's, left out); "
        f"the target columns are {TABLE_ADAPTIVE}'s.",
        "",
        "| motion | noise | start | Hz | "
        + " | ".join(f"{v} all/DIP" for v in VARIANTS)
        + f" | oracle spread | passes | ms defaults / {TABLE_ADAPTIVE} PlaCo / batched | "
        + " | ".join(TARGETS)
        + " |",
        "|" + "---|" * (4 + len(VARIANTS) + 3 + len(TARGETS)),
    ]
    counts = {(a, t): [0, 0] for a in ADAPTIVE for t in TARGETS}
    for r in rows:
        v = r["variants"]
        met = targets_met(r)
        for a in ADAPTIVE:
            for t, ok in targets_met(r, a).items():
                if ok is not None:
                    counts[a, t][0] += bool(ok)
                    counts[a, t][1] += 1
        spread = v["oracle"]["spread_deg"]
        lines.append(
            f"| {r['motion']} | {r['noise']} | {r['start']} | {r['rate_hz']:g} | "
            + " | ".join(f"{v[k]['all']:.2f} / {v[k]['dip']:.2f}" for k in VARIANTS)
            + f" | {'none' if spread is None else f'{spread:g}'} | "
            f"{v[TABLE_ADAPTIVE]['passes']} | "
            f"{_cost(v)} | " + " | ".join(yes[met[t]] for t in TARGETS) + " |"
        )
    lines += ["", "Targets met (cells where the target applies):", ""]
    lines += [f"- {a}, {t}: {k} of {n}" for (a, t), (k, n) in counts.items()]
    lines += ["", *_agreement(rows)]
    lines += ["", f"Plot: `{Path(path).with_suffix('.png').name}`.", "", *NOTES, ""]
    Path(path).with_suffix(".md").write_text("\n".join(lines))
    plot(rows, Path(path).with_suffix(".png"))


def _cost(v: dict) -> str:
    """The cost cell: ms per frame of the defaults (PlaCo) and of the table's adaptive variant
    on PlaCo (where the run measured it) and on the batched backend."""
    a = v[TABLE_ADAPTIVE]
    placo = a.get("ms_per_frame_placo")
    mid = "-" if placo is None else f"{placo:.2f}"
    return f"{v['defaults']['ms_per_frame']:.2f} / {mid} / {a['ms_per_frame']:.2f}"


def _agreement(rows: list[dict]) -> list[str]:
    """The sentence on how far the table's adaptive variant on PlaCo and on the batched backend
    differ (the largest joint difference over the cells that ran both)."""
    both = [r["variants"][TABLE_ADAPTIVE] for r in rows]
    both = [a for a in both if a.get("placo_max_diff_deg") is not None]
    if not both:
        return ["The adaptive variants ran on the batched backend only (no PlaCo run)."]
    d = [a["placo_max_diff_deg"] for a in both]
    close = sum(x <= 1e-9 for x in d)
    text = (
        f"{TABLE_ADAPTIVE} on PlaCo and on the batched backend: the largest joint difference "
        f"is at most 1e-9 deg in {close} of {len(d)} cells (median {float(np.median(d)):.1e} "
        f"deg, largest {max(d):.1e} deg; batched.md compares the backends frame by frame, "
        "on the frames both converged"
    )
    rmse = [abs(a["all"] - a["placo_all"]) for a in both if "placo_all" in a]
    if rmse:
        text += f"; the all-joint RMSE differs by at most {max(rmse):.3f} deg"
    return [text + ")."]


NOTES = (
    "Notes. The grid is smaller than the issue's: five noise levels (sensor 0.25, 1, 4 deg; "
    "targets 0.5 mm / 1 deg and 3 mm / 6 deg), streams of 3 s (the mix 6 s), cold starts at 33 "
    "frames/s only, one seed per cell: a cell's numbers carry the noise of one draw. The "
    "adaptive variants learn the noise and the coupling (not the temporal prior, "
    "coupled_ik.ik.adaptive's docstring says why) in up to 4 solves of the recording (on "
    "PlaCo several times the defaults' cost; the cost column is load-dependent, since the "
    "cells are short). The adaptive variants and the "
    "oracle's grid are solved on the batched backend (BatchedSolver: PlaCo's problem and "
    "iteration as array code); the baselines (DLS, uncoupled, defaults) on their own solvers. "
    "The cost column gives ms per frame of the defaults on PlaCo and of adaptive_floor on PlaCo "
    "and on the batched backend; the cost target compares the batched adaptive_floor with the "
    "PlaCo defaults. The adaptive method's constants and the choice of adaptive_floor over "
    "adaptive were made on the development seeds (--seed 0: adaptive_dev_*.md), before this "
    "run.",
)

TARGETS = (
    "within 5 % of oracle",
    "<= 2 % worse than uncoupled",
    "DIP >= 30 % below DLS",
    "cost <= 1.3x defaults",
)


def plot(rows: list[dict], path: Path) -> None:
    """All-joint RMSE against noise per variant, one panel per noise family (warm starts, the
    cells' mean over motions and rates)."""
    # lazy: matplotlib is the bench extra
    import matplotlib

    matplotlib.use("Agg")
    # lazy: pyplot after the Agg backend is chosen
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 4))
    for ax, family in zip(axes, ("sensor", "target")):
        sel = [r for r in rows if r["family"] == family and r["start"] == "warm"]
        levels = sorted(
            {json.dumps(r["level"]) for r in sel},
            key=lambda x: json.loads(x) if family == "sensor" else json.loads(x)[0],
        )
        xs = [json.loads(x) if family == "sensor" else json.loads(x)[0] for x in levels]
        for var in VARIANTS:
            ys = [
                np.mean([r["variants"][var]["all"] for r in sel if json.dumps(r["level"]) == lev])
                for lev in levels
            ]
            ax.plot(xs, ys, marker="o", label=var)
        ax.set_xlabel(
            "sensor noise (deg)"
            if family == "sensor"
            else "target position noise (mm; orientation 2x in deg)"
        )
        ax.set_ylabel("all-joint RMSE (deg), mean over motions and rates")
        ax.set_title(f"{family} noise, warm starts")
        ax.grid(alpha=0.3)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def log_report(log: Path, path: Path) -> None:
    """The all-joint RMSE table of a run's progress log (one line per cell) with the two
    all-joint targets per cell, for a run that stopped before writing its results."""
    lines = [
        f"# Adaptive estimation, all-joint RMSE (deg) per cell, from `{log.name}`",
        "",
        f"Command: `python -m benchmarks.adaptive --from-log {log}`. The cells as the run "
        "printed them to its log (a run that stopped before its report); the DIP errors and "
        "the timings are only in a finished run's report.",
        "",
        "| cell | " + " | ".join(VARIANTS) + " | floor within 5 % of oracle | floor <= 2 % worse "
        "than uncoupled | floor vs defaults |",
        "|" + "---|" * (len(VARIANTS) + 4),
    ]
    met = {"oracle": 0, "uncoupled": 0, "defaults": 0}
    n, rows = 0, []
    for text in Path(log).read_text().splitlines():
        if ": dls " not in text:
            continue
        cell, values = text.split(": dls ", 1)
        v = dict(zip(VARIANTS, (float(x.split()[-1]) for x in ("dls " + values).split(", "))))
        words = cell.split()
        level = float(words[3]) if words[2] == "sensor" else [float(words[3]), float(words[5])]
        rows.append(
            {
                "family": words[2],
                "level": level,
                "start": "warm",
                "variants": {k: {"all": x} for k, x in v.items()},
            }
        )
        a = v["adaptive_floor"]
        ok_o, ok_u = a <= 1.05 * v["oracle"], a <= 1.02 * v["uncoupled"]
        met["oracle"] += ok_o
        met["uncoupled"] += ok_u
        met["defaults"] += a < v["defaults"]
        n += 1
        lines.append(
            f"| {cell.split(' ', 1)[1]} | "
            + " | ".join(f"{v[k]:.2f}" for k in VARIANTS)
            + f" | {'met' if ok_o else 'NOT met'} | {'met' if ok_u else 'NOT met'} | "
            f"{(a / v['defaults'] - 1) * 100:+.0f} % |"
        )
    lines += [
        "",
        f"Cells: {n}. adaptive_floor within 5 % of the oracle in {met['oracle']}, at most 2 % "
        f"worse than uncoupled in {met['uncoupled']}, better than the fixed defaults in "
        f"{met['defaults']}.",
        "",
        f"Plot: `{Path(path).with_suffix('.png').name}` (all-joint RMSE against noise per "
        "variant, the mean over motions and rates).",
        "",
    ]
    Path(path).write_text("\n".join(lines))
    plot(rows, Path(path).with_suffix(".png"))
