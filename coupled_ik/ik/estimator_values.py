"""The numbers of the estimator's command-line options ``--noise`` and ``--coupling``: every
value ``--noise auto`` and ``--coupling auto`` learn can be given as a number instead
(:meth:`~coupled_ik.ik.estimator.Estimator.from_args` reads them)."""

from __future__ import annotations

import math

from coupled_ik.errors import CoupledIKError
from coupled_ik.naming import LONG_FINGERS

NOISE_FIELDS = ("sigma_position_mm", "sigma_orientation_deg", "sigma_yaw_deg", "sigma_roll_deg")
"""The Estimator fields of ``--noise MM,DEG`` (the first two) or ``MM,FLEX,YAW,ROLL`` (all):
every noise sigma ``--noise auto`` learns."""


def number(text: str, option: str, expected: str, infinite: bool = False) -> float:
    """A number > 0 from an option's text (``inf`` too where ``infinite``), else an error
    naming the option and what it expects."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (value > 0 and (math.isfinite(value) or (infinite and math.isinf(value)))):
        raise CoupledIKError(f"{option}: expected {expected}, got {text!r}")
    return value


def noise_sigmas(text: str) -> dict[str, float]:
    """The sigmas of ``--noise MM,DEG`` (fingertip position, mm; flexion orientation, deg) or
    ``--noise MM,FLEX,YAW,ROLL`` (and the yaw and roll orientation sigmas, deg; ``inf``
    ignores an axis), by Estimator field."""
    expected = (
        "auto or MM,DEG (fingertip position sigma in mm, orientation sigma in deg), or "
        "MM,FLEX,YAW,ROLL (the orientation sigmas per axis, deg; inf ignores one)"
    )
    parts = str(text).split(",")
    if len(parts) not in (2, 4):
        raise CoupledIKError(f"--noise: expected {expected}, got {text!r}")
    values = [number(parts[0], "--noise", expected)]
    values += [number(x, "--noise", expected, infinite=True) for x in parts[1:]]
    return dict(zip(NOISE_FIELDS, values))


def coupling_spreads(text: str) -> float | dict[str, float]:
    """The spread (deg) of ``--coupling DEG`` (every long finger), or of ``--coupling
    DEG,DEG,DEG,DEG`` per finger (index, middle, ring, little; ``inf``: that finger without
    coupling, as a learned coupling leaves a decoupled finger)."""
    expected = "auto, a spread in degrees > 0, or four (index,middle,ring,little; inf: none)"
    parts = str(text).split(",")
    if len(parts) == 1:
        return number(parts[0], "--coupling", expected)
    if len(parts) != len(LONG_FINGERS):
        raise CoupledIKError(f"--coupling: expected {expected}, got {text!r}")
    return {f: number(x, "--coupling", expected, True) for f, x in zip(LONG_FINGERS, parts)}
