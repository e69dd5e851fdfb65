"""Options shared by the sub-commands: models, alignment, solver settings.

The solver options build an :class:`~coupled_ik.ik.estimator.Estimator`
(:meth:`~coupled_ik.ik.estimator.Estimator.from_args`); the other solvers refuse them.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from coupled_ik.ik.coupling import DEFAULT_COUPLING
from coupled_ik.ik.estimator import (
    DEFAULT_FRAME_RATE_HZ,
    Estimator,
    motion_sigma_deg,
)
from coupled_ik.ik.estimator import number_or_none as number_or_none  # for the commands
from coupled_ik.pipeline.options import (  # noqa: F401  (the commands use them from here)
    SOLVERS,
    estimator_options_given,
    load_alignment,
    load_glove,
    load_hand,
    load_sensors,
    make_solver,
    make_tracker,
)

SENSORS_HELP = "sensor calibration (.yaml) for raw sensor columns"


def number(
    lo: float = -math.inf,
    hi: float = math.inf,
    *,
    low_open: bool = False,
    integer: bool = False,
    unit: str = "",
):
    """An argparse ``type``: a finite number in ``[lo, hi]`` (``(lo, hi]`` with
    ``low_open``), an integer with ``integer``; anything else (nan, inf, 1e309, out of the
    range) is refused by argparse in one line stating the range.

    Every numeric option states its range this way: finite always, positive where a zero
    divides, an upper bound where memory or time follows from the value.
    """
    left = "(" if low_open else "["
    what = "an integer" if integer else "a finite number"
    suffix = f" {unit}" if unit else ""
    expected = f"{what} in {left}{lo:g}, {hi:g}]{suffix}"

    def convert(text: str):
        try:
            value = int(text) if integer else float(text)
        except (TypeError, ValueError):
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text[:40]!r}") from None
        inside = (value > lo if low_open else value >= lo) and value <= hi
        if not (inside and math.isfinite(value)):  # a 400-digit integer is not inside
            raise argparse.ArgumentTypeError(f"expected {expected}, got {text[:40]!r}")
        return value

    convert.__name__ = "integer" if integer else "number"  # argparse's "invalid <name> value"
    return convert


POSITIVE_COUNT = number(1, 10**9, integer=True)
"""An option counting frames, samples or iterations: 1 to 10^9."""
DEFAULTS = Estimator()
"""The estimator the solver options start from; their help states its defaults."""


Option = tuple[tuple[str, ...], dict[str, Any]]
"""One row of an option table: the flags and the keywords of ``add_argument``."""


def option(*flags: str, **keywords: Any) -> Option:
    """A row of an option table (:func:`add_options`): ``add_argument``'s arguments."""
    return flags, keywords


def add_options(g: argparse.ArgumentParser | argparse._ArgumentGroup, table: Sequence[Option]):
    """Add the options of ``table`` to a parser or group, in its order."""
    for flags, keywords in table:
        g.add_argument(*flags, **keywords)


def add_recording_output(p: argparse.ArgumentParser, help_text: str) -> None:
    """The required ``-o/--output REC`` of the commands that write a recording."""
    p.add_argument("-o", "--output", type=Path, required=True, metavar="REC", help=help_text)


def add_sensors_option(p, help_text: str = SENSORS_HELP) -> None:
    """``--sensors FILE``: the sensor calibration converting raw counts to rad."""
    p.add_argument("--sensors", type=Path, metavar="FILE", help=help_text)


MODEL_OPTIONS = (
    option(
        "--hand",
        type=Path,
        metavar="PROFILE|URDF",
        help="hand profile (.yaml, also HMCT's handcalib.yaml) or URDF "
        "(default: the published model)",
    ),
    option(
        "--side",
        choices=("right", "left"),
        default="right",
        help="side of the default hand and glove (default: right)",
    ),
    option(
        "--glove",
        type=Path,
        metavar="PROFILE|URDF",
        help="glove profile (.yaml) or URDF (default: the Augmented Dexmo)",
    ),
    option(
        "--alignment",
        type=Path,
        metavar="FILE",
        help="glove-to-hand alignment T_palm_glove (.yaml from "
        "`coupled-ik calibrate alignment`; default: the nominal dexmo_ref)",
    ),
)
"""``--hand``, ``--side``, ``--glove``, ``--alignment``: the models every command loads."""

COUPLING_OPTIONS = (
    option(
        "--coupling-ratio",
        type=number(0, 2),
        nargs="+",
        metavar="R",
        help="PIP-DIP ratio DIP = R * PIP: one value, or four (index middle ring "
        "little); default 2/3",
    ),
    option(
        "--coupling-sigma",
        type=number(1e-3, 180, unit="deg"),
        metavar="DEG",
        help="softness of the coupling near the ratio line, degrees "
        f"(default {DEFAULT_COUPLING.sigma_deg:g})",
    ),
    option(
        "--coupling-robust",
        choices=("cauchy", "huber", "none"),
        default=None,
        help=f"the coupling prior's tail: cauchy, huber, or none (Gaussian); default "
        f"{DEFAULT_COUPLING.robust or 'none'}",
    ),
    option(
        "--coupling-scale",
        type=number(1e-3, 1e3),
        metavar="C",
        help="where a robust coupling departs from the Gaussian, in sigmas "
        f"(default {DEFAULT_COUPLING.scale:g})",
    ),
    option(
        "--coupling",
        metavar="auto|DEG[,DEG,DEG,DEG]",
        help="the coupling's spread: a number (degrees, as --coupling-sigma), four (index, "
        "middle, ring, little; inf: that finger uncoupled), or auto: each finger's ratio and "
        "spread learned from the recording (coupled_ik.ik.adaptive; solve only); the summary "
        "says what was learned and the options that fix it, the output records it (a Parquet "
        "output's metadata, a CSV output's OUT.estimator.json; docs/formats.md); default: "
        "the fixed prior",
    ),
    option("--no-coupling", action="store_true", help="turn the PIP-DIP coupling off"),
)

SIGMA_DEG = {"type": number(1e-3, 1e3, unit="deg"), "metavar": "DEG"}
"""An angular uncertainty option: degrees in [0.001, 1000]."""
UNCERTAINTY_OPTIONS = (
    option(
        "--sigma-position-mm",
        type=number(1e-3, 1e3, unit="mm"),
        metavar="MM",
        help=f"fingertip position uncertainty, mm (default {DEFAULTS.sigma_position_mm:g})",
    ),
    option(
        "--sigma-orientation-deg",
        **SIGMA_DEG,
        help="fingertip flexion-angle uncertainty, degrees "
        f"(default {DEFAULTS.sigma_orientation_deg:g})",
    ),
    option(
        "--sigma-motion-deg",
        **SIGMA_DEG,
        help="temporal prior towards the previous frame, degrees per frame (default "
        f"{motion_sigma_deg(DEFAULT_FRAME_RATE_HZ):g} at {DEFAULT_FRAME_RATE_HZ:g} frames/s, "
        "scaled to the data's frame rate as (100 Hz / rate)^(1/3): "
        f"{motion_sigma_deg(100 / 3):.1f} at 33, {motion_sigma_deg(200):.0f} at 200; a number "
        "given here is used at every rate)",
    ),
    option(
        "--position-huber",
        metavar="C",
        help="Huber knee of the fingertip position residual in position sigmas (default "
        f"{DEFAULTS.position_huber:g}), or none for a Gaussian",
    ),
    option(
        "--noise",
        metavar="auto|MM,DEG|MM,FLEX,YAW,ROLL",
        help="the glove's noise: MM,DEG (fingertip position sigma in mm, flexion orientation "
        "sigma in degrees), MM,FLEX,YAW,ROLL (the orientation sigma per axis, degrees; inf "
        "ignores one), or auto: the position and per-axis orientation sigmas learned from "
        "the recording's residuals, never below the starting sigmas (the defaults, or "
        "--sigma-position-mm / --sigma-orientation-deg where given; coupled_ik.ik.adaptive; "
        "solve only), recorded as "
        "--coupling auto is; default: the fixed priors",
    ),
    option(
        "--no-motion-prior",
        action="store_true",
        help="turn the temporal prior off (pure warm starts)",
    ),
)
"""The estimator's sigmas and losses (:data:`~coupled_ik.ik.estimator.ESTIMATOR_OPTIONS`)."""


def add_model_arguments(p: argparse.ArgumentParser) -> None:
    """The models group: :data:`MODEL_OPTIONS`."""
    add_options(p.add_argument_group("models"), MODEL_OPTIONS)


def add_tracking_arguments(p: argparse.ArgumentParser) -> None:
    """``--track-alignment`` and its ``--track-rate`` (per second)."""
    g = p.add_argument_group("alignment tracking (a glove that slips)")
    g.add_argument(
        "--track-alignment",
        action="store_true",
        help="re-estimate T_palm_glove on the fly from the solved frames (slow, bounded "
        "updates from digits with small IK residuals), so that glove slip is followed "
        "rather than absorbed by the joint angles; the output gets alignment_drift_* "
        "columns (m, rad). See docs/drift.md",
    )
    g.add_argument(
        "--track-rate",
        type=number(1e-3, 1e3, unit="per second"),
        metavar="PER_S",
        help="how fast the tracked alignment adapts: 1 / its time constant, per second "
        "(default 0.5: a memory of about 2 s); needs --track-alignment",
    )


def add_estimation_arguments(p: argparse.ArgumentParser) -> None:
    """What a solving command (solve, batch, stream) takes: models, solver, tracking."""
    add_model_arguments(p)
    add_solver_arguments(p)
    add_tracking_arguments(p)


def add_solver_arguments(p: argparse.ArgumentParser, default: str = "coupled") -> None:
    """The solver group: ``--solver``, the estimator's options, ``--regression``."""
    g = p.add_argument_group("solver")
    g.add_argument(
        "--solver", choices=SOLVERS, default=default, help=f"IK solver (default: {default})"
    )
    add_options(g, COUPLING_OPTIONS)
    add_options(g, UNCERTAINTY_OPTIONS)
    g.add_argument(
        "--regression",
        type=Path,
        metavar="FILE",
        help="regression calibration (.yaml) for --solver regression (default: the bundled "
        "regression_default.yaml, the default hand in the default glove)",
    )


def solver_text(solver, rate_hz: float | None = None) -> str:
    """``coupled solver, temporal prior 7.2 deg per frame at 33.3 frames/s`` (the prior as it
    is applied to data at ``rate_hz``: it follows the frame rate unless given), or
    ``dls solver``."""
    text = f"{solver.name} solver"
    estimator = getattr(solver, "estimator", None)
    if estimator is None:
        return text
    sigma = estimator.motion_sigma(rate_hz)
    if sigma is None:
        return text + ", temporal prior off"
    return (
        f"{text}, temporal prior {sigma:.1f} deg per frame at "
        f"{estimator.rate_hz(rate_hz):.3g} frames/s"
    )
