"""coupled_ik: haptic-glove measurements to human hand postures.

Glove forward kinematics gives fingertip frames; a task-space QP (PlaCo) with hard joint
limits and a soft PIP-DIP coupling, on a hand model sized to the user, gives the hand's
joint angles.
"""

from __future__ import annotations

from coupled_ik.errors import (
    CalibrationError,
    CoupledIKError,
    DeviceError,
    ModelError,
    ProfileError,
    RecordingError,
    SolverError,
    UnknownNameError,
)
from coupled_ik.models.naming import DIGITS, GLOVE_JOINT_NAMES, HAND_JOINT_NAMES, LONG_FINGERS

__version__ = "0.1.0"

__all__ = [
    "DIGITS",
    "GLOVE_JOINT_NAMES",
    "HAND_JOINT_NAMES",
    "LONG_FINGERS",
    "CalibrationError",
    "CoupledIKError",
    "DeviceError",
    "ModelError",
    "ProfileError",
    "RecordingError",
    "SolverError",
    "UnknownNameError",
]
