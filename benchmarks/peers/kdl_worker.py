"""Orocos KDL IK in its own process: run with the system Python and Debian's python3-pykdl.

Usage (the coupled_ik side, ``benchmarks/peers/kdl.py``, does this for you)::

    /usr/bin/python3 benchmarks/peers/kdl_worker.py < request.json > reply.json

Debian's ``python3-pykdl`` (Orocos KDL 1.5.1) is built against Debian's numpy 1; under numpy 2
``ChainIkSolverPos_LMA(chain, L)`` crashes the interpreter (segfault when the weight vector is
converted). So KDL runs here, in a separate process with the system Python and its numpy,
and only arrays in ``.npy``/``.npz`` files and JSON cross the boundary. This file imports
nothing from coupled_ik (the system Python does not have its dependencies).

KDL's Python binding has no URDF parser, so a tiny one (``xml.etree``) reads the joints'
origins, axes and limits, and one ``KDL::Chain`` per digit is built from the base link to the
digit's tip link, the way kdl_parser does: ``Segment(child, Joint(name, origin, R_origin axis,
RotAxis), F_origin)``. Revolute joints not listed for a chain are held fixed at 0.

Request (JSON on stdin)::

    {"urdf": "<robot ...>", "base": "palm_link",
     "chains": [{"name": "index", "tip": "index_ee_link",
                 "joints": ["index_abduction_joint", ...]}],
     "solver": "nr_jl" | "lma" | "fk",
     "options": {...},                       # see SOLVER_DEFAULTS
     "mode": "stream" | "cold",
     "targets": "targets.npy",               # (N, C, 4, 4) T_base_tip, m; NaN frames skipped
     "seeds": "seeds.npy",                   # (N, C, J) per-frame starts (rad) for "cold",
                                             #   (C, J) first-frame start for "stream"
     "q": "q.npy",                           # "fk" only: (N, C, J) joint angles (rad)
     "repeats": 1,
     "output": "out.npz"}

Reply (JSON on stdout): versions, the solver's settings, and return-code counts. ``out.npz``
holds ``q`` (N, C, J) rad, ``frame_time`` (N,) s (median over repeats: the time of all chains
of a frame, numpy-to-KDL conversions included), ``chain_time`` (N, C) s and ``rc`` (N, C)
KDL return codes (0 success, negative KDL errors, e.g. -5 E_MAX_ITERATIONS_EXCEEDED), or
``T`` (N, C, 4, 4) for "fk".
"""

from __future__ import annotations

import json
import math
import platform
import sys
import time
import xml.etree.ElementTree as ET

import numpy as np
import PyKDL as kdl

SOLVER_DEFAULTS = {
    # KDL's defaults: NR_JL maxiter 100, eps 1e-6; the velocity solver pinv eps 1e-5, 150 its.
    "nr_jl": {"maxiter": 100, "eps": 1e-6, "vel_eps": 1e-5, "vel_maxiter": 150},
    # KDL's defaults: eps 1e-5, maxiter 500, eps_joints 1e-15; L None = KDL's default weights
    # (1, 1, 1, 0.01, 0.01, 0.01). A given L uses the constructor that crashes under numpy 2.
    "lma": {"eps": 1e-5, "maxiter": 500, "eps_joints": 1e-15, "L": None},
    "fk": {},
}


def _floats(text: str | None, n: int, default: float = 0.0) -> list[float]:
    if text is None:
        return [default] * n
    vals = [float(v) for v in text.split()]
    if len(vals) != n:
        raise ValueError(f"expected {n} numbers, got {text!r}")
    return vals


def parse_urdf_joints(urdf: str) -> dict[str, dict]:
    """Joints of a URDF by child link: name, type, parent, origin, axis, limits."""
    root = ET.fromstring(urdf)
    by_child = {}
    for j in root.iter("joint"):
        origin = j.find("origin")
        axis = j.find("axis")
        limit = j.find("limit")
        by_child[j.find("child").get("link")] = {
            "name": j.get("name"),
            "type": j.get("type"),
            "parent": j.find("parent").get("link"),
            "xyz": _floats(None if origin is None else origin.get("xyz"), 3),
            "rpy": _floats(None if origin is None else origin.get("rpy"), 3),
            "axis": _floats(None if axis is None else axis.get("xyz"), 3, 0.0)
            if axis is not None
            else [1.0, 0.0, 0.0],
            "lower": None if limit is None else float(limit.get("lower", "nan")),
            "upper": None if limit is None else float(limit.get("upper", "nan")),
        }
    return by_child


def build_chain(urdf_joints: dict[str, dict], base: str, tip: str, joints: list[str]):
    """A KDL chain from ``base`` to ``tip``, its joint limits, and the joint order check."""
    path = []
    link = tip
    while link != base:
        j = urdf_joints.get(link)
        if j is None:
            raise ValueError(f"link {link!r} is not below {base!r} in the URDF")
        path.append((link, j))
        link = j["parent"]
    path.reverse()
    chain = kdl.Chain()
    names, lower, upper = [], [], []
    for child, j in path:
        F = kdl.Frame(kdl.Rotation.RPY(*j["rpy"]), kdl.Vector(*j["xyz"]))
        active = j["type"] in ("revolute", "continuous") and j["name"] in joints
        if j["type"] == "prismatic" and j["name"] in joints:
            raise ValueError(f"prismatic joint {j['name']!r} is not supported")
        if active:
            axis = F.M * kdl.Vector(*j["axis"])
            joint = kdl.Joint(j["name"], F.p, axis, kdl.Joint.RotAxis)
            names.append(j["name"])
            lo, hi = j["lower"], j["upper"]
            if j["type"] == "continuous" or lo is None or not (math.isfinite(lo) and lo < hi):
                lo, hi = -1e9, 1e9
            lower.append(lo)
            upper.append(hi)
        else:
            joint = kdl.Joint(j["name"], kdl.Joint.Fixed)
        chain.addSegment(kdl.Segment(child, joint, F))
    if names != list(joints):
        raise ValueError(f"chain to {tip!r} has joints {names}, the request lists {joints}")
    return chain, lower, upper


def _jnt(values) -> kdl.JntArray:
    a = kdl.JntArray(len(values))
    for i, v in enumerate(values):
        a[i] = float(v)
    return a


def _frame(T: np.ndarray) -> kdl.Frame:
    R = T[:3, :3]
    return kdl.Frame(
        kdl.Rotation(
            R[0, 0], R[0, 1], R[0, 2], R[1, 0], R[1, 1], R[1, 2], R[2, 0], R[2, 1], R[2, 2]
        ),
        kdl.Vector(T[0, 3], T[1, 3], T[2, 3]),
    )


def _matrix(F: kdl.Frame) -> np.ndarray:
    T = np.eye(4)
    for i in range(3):
        for j in range(3):
            T[i, j] = F.M[i, j]
        T[i, 3] = F.p[i]
    return T


def make_solver(kind: str, chain, lower, upper, options: dict):
    """``(CartToJnt, keep)``: the bound solve ``(q_init, kdl.Frame, q_out) -> return code`` and
    the KDL objects it uses, to keep alive as long as it is called."""
    if kind == "nr_jl":
        fk = kdl.ChainFkSolverPos_recursive(chain)
        vel = kdl.ChainIkSolverVel_pinv(chain, options["vel_eps"], int(options["vel_maxiter"]))
        ik = kdl.ChainIkSolverPos_NR_JL(
            chain, _jnt(lower), _jnt(upper), fk, vel, int(options["maxiter"]), options["eps"]
        )
        return ik.CartToJnt, (ik, fk, vel, chain)
    if kind == "lma":
        if options.get("L") is None:
            ik = kdl.ChainIkSolverPos_LMA(
                chain, options["eps"], int(options["maxiter"]), options["eps_joints"]
            )
        else:
            L = np.asarray(options["L"], dtype=float).reshape(6, 1)
            ik = kdl.ChainIkSolverPos_LMA(
                chain, L, options["eps"], int(options["maxiter"]), options["eps_joints"]
            )
        return ik.CartToJnt, (ik, chain)
    raise ValueError(f"unknown solver {kind!r}; valid: nr_jl, lma, fk")


def run(request: dict) -> dict:
    kind = request["solver"]
    options = dict(SOLVER_DEFAULTS[kind])
    options.update(request.get("options") or {})
    urdf_joints = parse_urdf_joints(request["urdf"])
    chains = []
    for c in request["chains"]:
        chain, lower, upper = build_chain(urdf_joints, request["base"], c["tip"], c["joints"])
        chains.append((chain, lower, upper))
    reply = {
        "ok": True,
        "solver": kind,
        "options": options,
        "kdl_version": getattr(kdl, "__version__", "unknown"),
        "numpy_version": np.__version__,
        "python": platform.python_version(),
        "python_executable": sys.executable,
    }
    if kind == "fk":
        qs = np.load(request["q"])
        out = np.zeros(qs.shape[:2] + (4, 4))
        for ci, (chain, _, _) in enumerate(chains):
            fk = kdl.ChainFkSolverPos_recursive(chain)
            for n in range(qs.shape[0]):
                F = kdl.Frame()
                fk.JntToCart(_jnt(qs[n, ci]), F)
                out[n, ci] = _matrix(F)
        np.savez(request["output"], T=out)
        return reply

    targets = np.load(request["targets"])
    seeds = np.load(request["seeds"])
    n_frames, n_chains = targets.shape[:2]
    made = [make_solver(kind, ch, lo, hi, options) for ch, lo, hi in chains]
    solve = [m[0] for m in made]
    sizes = [ch.getNrOfJoints() for ch, _, _ in chains]
    width = max(sizes)
    mode = request.get("mode", "stream")
    repeats = int(request.get("repeats", 1))
    frame_times = np.full((repeats, n_frames), np.nan)
    chain_times = np.full((repeats, n_frames, n_chains), np.nan)
    q_out = np.full((n_frames, n_chains, width), np.nan)
    rc = np.zeros((n_frames, n_chains), dtype=np.int64)
    valid = np.all(np.isfinite(targets.reshape(n_frames, -1)), axis=1)
    clock = time.perf_counter
    for r in range(repeats):
        prev = [None] * n_chains
        if mode == "stream":
            prev = [_jnt(seeds[ci][: sizes[ci]]) for ci in range(n_chains)]
        for n in range(n_frames):
            if not valid[n]:
                continue
            t_frame = clock()
            for ci in range(n_chains):
                t0 = clock()
                q_init = prev[ci] if mode == "stream" else _jnt(seeds[n, ci][: sizes[ci]])
                q_sol = kdl.JntArray(sizes[ci])
                code = solve[ci](q_init, _frame(targets[n, ci]), q_sol)
                chain_times[r, n, ci] = clock() - t0
                if r == 0:
                    rc[n, ci] = code
                    q_out[n, ci, : sizes[ci]] = [q_sol[i] for i in range(sizes[ci])]
                prev[ci] = q_sol
            frame_times[r, n] = clock() - t_frame
    np.savez(
        request["output"],
        q=q_out,
        frame_time=np.median(frame_times, axis=0),
        chain_time=np.median(chain_times, axis=0),
        rc=rc,
    )
    codes, counts = np.unique(rc[valid], return_counts=True)
    reply["return_codes"] = {str(int(c)): int(k) for c, k in zip(codes, counts)}
    reply["frames"] = int(valid.sum())
    return reply


def main() -> int:
    request = json.load(sys.stdin)
    try:
        reply = run(request)
    except Exception as exc:  # report, do not trace back: the caller reads the JSON
        json.dump({"ok": False, "error": f"{type(exc).__name__}: {exc}"}, sys.stdout)
        return 1
    json.dump(reply, sys.stdout)
    return 0


if __name__ == "__main__":
    sys.exit(main())
