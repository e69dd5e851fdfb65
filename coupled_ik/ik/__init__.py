"""IK solvers behind one interface: ``solve(targets, q0=None) -> Solution``."""

from coupled_ik.ik.analytic import AnalyticFingerSolver
from coupled_ik.ik.base import Solution, Solver
from coupled_ik.ik.coupled import CoupledSolver, Coupling
from coupled_ik.ik.dls import DLSSolver

__all__ = ["AnalyticFingerSolver", "CoupledSolver", "Coupling", "DLSSolver", "Solution", "Solver"]
