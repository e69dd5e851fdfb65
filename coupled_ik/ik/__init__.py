"""IK solvers behind one interface: ``solve(targets, q0=None) -> Solution``."""

from coupled_ik.ik.analytic import AnalyticFingerSolver
from coupled_ik.ik.base import Solution, Solver
from coupled_ik.ik.coupled import (
    DEFAULT_COUPLING,
    DEFAULT_FRAME_RATE_HZ,
    DEFAULT_POSITION_HUBER,
    DEFAULT_SIGMA_MOTION_DEG,
    DEFAULT_SIGMA_ORIENTATION_DEG,
    DEFAULT_SIGMA_ROLL_DEG,
    DEFAULT_SIGMA_YAW_DEG,
    DEFAULT_TOLERANCE,
    CoupledSolver,
    Coupling,
    motion_sigma_deg,
)
from coupled_ik.ik.dls import DLSSolver

__all__ = [
    "DEFAULT_COUPLING",
    "DEFAULT_FRAME_RATE_HZ",
    "DEFAULT_POSITION_HUBER",
    "DEFAULT_SIGMA_MOTION_DEG",
    "DEFAULT_SIGMA_ORIENTATION_DEG",
    "DEFAULT_SIGMA_ROLL_DEG",
    "DEFAULT_SIGMA_YAW_DEG",
    "DEFAULT_TOLERANCE",
    "AnalyticFingerSolver",
    "CoupledSolver",
    "Coupling",
    "DLSSolver",
    "Solution",
    "Solver",
    "motion_sigma_deg",
]
