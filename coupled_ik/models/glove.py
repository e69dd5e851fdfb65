"""The glove: :class:`GloveModel` (FK and the glove IK) of a :class:`GloveProfile`.

The glove model has two jobs: forward kinematics (glove joint readings -> fingertip frames in
``glove_base``, the hardware-agnostic FK module of the pipeline) and the glove's own inverse
kinematics, :meth:`GloveModel.follow`, which makes the glove chain follow a finger. The second
is what a simulator needs to turn a synthetic hand motion into glove readings.

Kinematic structure (right hand; frame ``glove_base`` is aligned with ``palm_link``: +z distal,
+x radial, +y dorsal; by default it sits at the published ``dexmo_ref``, see
:func:`default_alignment`)::

    long finger f:  glove_base -(base pose)-> S -> B -> top bar -> F -> rod -> T -(fixed)-> <f>tip
    thumb:          glove_base -(base pose)-> R -> S -> B -> top bar -> F -> rod -> T -> thumbtip

* Long fingers: S (split) turns about the palm normal, axis ``0 -1 0`` of the finger's base
  module, so that a positive split, like a positive hand abduction, moves the finger towards
  the little finger. B (bend), F and T turn about the flexion axis ``1 0 0``; a positive angle
  flexes (moves the distal part palmar). S and B share the base origin; the top bar runs along
  +z of the B link to F, the rod along +z of the F link to T. All readings 0: the top bar and
  the rod in one straight line along the base module's +z (the kinematic zero; a flat hand
  reads about B -29 deg, F +71 deg, T -43 deg).
* Thumb: the base module is oriented like the hand's thumb base (rpy 0, 0.624, 0); R (rotate)
  turns about its +z (the straight thumb's long axis), S about +x (parallel to the thumb's CMC
  abduction axis), B, F and T about ``0 -1 0`` (parallel to the thumb's flexion axes). R, S
  and B share the base origin.
* The fixed transform T -> ``<f>tip`` goes from the T joint (on the fingertip mount, dorsal
  above the distal phalanx) to the hand model's fingertip frame ``<f>_ee_link``: the glove's
  fingertip mount is worn on the fingertip, so when the glove is worn its tip link and the
  hand's fingertip frame are the same pose (position exactly; orientation up to the yaw
  mismatch described below).

Default dimensions (no public CAD of Dexmo exists; these are our choices, and a user must
measure their own device and write a profile, see ``robots/augmented_dexmo/README.md``):

* Long fingers: the base module (S and B) sits 25 mm dorsal of and 60 mm proximal of the MCP
  joint centre of the default (190 mm) hand, laterally over it. 60 mm because in a fist the
  fingertip comes up to 43 mm proximal of the MCP: the S axis must stay clear of the
  fingertip's path, or the plane through the S axis and the fingertip (and so S) would swing
  wildly. Top bar + rod: index 100 + 80 mm, middle and ring 100 + 90 mm, little 90 + 80 mm. The
  T joint sits 12 mm dorsal of the fingertip frame and 12-14 mm proximal of it (over the
  middle of the distal pad).
* Thumb: the module sits 25 mm on the nail side (+x of the thumb base) of the CMC and 10 mm
  proximal of it, oriented like the thumb base; top bar 90 mm, rod 70 mm; the T joint 12 mm
  over the nail, 16 mm proximal of the fingertip frame.
* Why these lengths: for hands from 152 to 192 mm long (wrist to index tip;
  ``HandProfile.scaled(0.8..1.02)``, with the default alignment, scaled or not) over the whole
  functional range (MCP 0-71 deg, PIP 0-87 deg, DIP 0-64 deg, abduction +-15 deg shrinking with
  MCP flexion; thumb abduction -10..50, CMC -20..20, MCP 0-50, IP 0-65 deg) the base-to-T
  distance stays within 43-90 % of top bar + rod (never stretched straight, never folded), and
  the F joint stays at least 23 mm from the bone axes, outside the finger. The model's links
  are straight segments between joints; the real links may be curved around the knuckles,
  which changes nothing kinematically (only joint-to-joint distances count).
* Joint limits: those ranges with margins (split +-40, bend -60..75, F 0..175, T -100..120 deg;
  thumb R +-45, S -45..85, B -90..60). The F elbow always lies on the dorsal side of the line
  B -> T (the linkage arches over the finger). A flat default hand reads about S 0, B -29,
  F +71, T -43 deg.

Geometry consequence (``docs/reference/hand_data.md`` section 6): S sits proximal of the MCP,
so when a finger abducts by a, the glove plane through the fingertip has the yaw
``s = atan2(L sin a, d + L cos a) < a`` (L: MCP to fingertip, d: S axis to MCP axis). The glove
tip then matches the fingertip position and the flexion-plane pitch but not the yaw; the
follower reproduces that mismatch (it is the reason the estimator trusts orientation less).

The profile, its default numbers and the URDF generator are in
:mod:`coupled_ik.models.glove_profile`; the batched chain kinematics and the closed-form
follower in :mod:`coupled_ik.models.glove_chain`.

Left hand: the right glove mirrored across the palm's y-z plane, like the hand model (profile
numbers stay right-hand numbers; positive angles keep their meaning).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping

import numpy as np
import pinocchio as pin

from coupled_ik import naming
from coupled_ik.errors import CoupledIKError, ModelError, UnknownNameError
from coupled_ik.models.base import KinematicModel
from coupled_ik.models.glove_chain import PlanarFollower, SerialChain, log_SO3_batch, refine
from coupled_ik.models.glove_profile import (
    DEFAULT_T_PALM_GLOVE,
    GloveProfile,
    default_alignment,
    glove_urdf,
    joint_digit,
)
from coupled_ik.models.kinematics import parse_urdf
from coupled_ik.naming import DIGITS, GLOVE_BASE_FRAME, GLOVE_JOINT_NAMES

__all__ = [
    "DEFAULT_T_PALM_GLOVE",
    "GloveFollow",
    "GloveModel",
    "GloveProfile",
    "default_alignment",
]

log = logging.getLogger(__name__)


def _present_digits(full: pin.Model, source: str | None) -> tuple[str, ...]:
    """The digits of a glove URDF: those with a tip link or any of their joints."""
    present = []
    for d in DIGITS:
        names = [naming.glove_joint(d, k) for k in naming.glove_joint_kinds(d)]
        if full.existFrame(naming.glove_tip_frame(d)) or any(full.existJointName(j) for j in names):
            present.append(d)
    if not present:
        raise ModelError(
            "no glove digit found",
            path=source,
            missing=[naming.glove_tip_frame(d) for d in DIGITS],
        )
    return tuple(present)


# -- results --------------------------------------------------------------------------------


@dataclasses.dataclass
class GloveFollow:
    """The glove posture that follows a hand (result of :meth:`GloveModel.follow`).

    Arrays have one entry per frame (shape (N,)); with a single 4x4 target per digit they are
    0-d arrays (use ``float()``).

    Attributes:
        readings: glove joint angles (rad) by joint name, for the digits targeted.
        position_error: ``{digit: m}`` distance between the glove tip and its target.
        orientation_error: ``{digit: rad}`` geodesic angle between glove tip and target (the
            yaw mismatch of the long fingers and the thumb's orientation residual are here).
        reached: ``{digit: bool}`` the tip within ``position_tolerance`` of a finite target,
            with the readings clipped to the joint limits (they always are).
    """

    readings: dict[str, np.ndarray]
    position_error: dict[str, np.ndarray]
    orientation_error: dict[str, np.ndarray]
    reached: dict[str, np.ndarray]

    @property
    def valid(self) -> np.ndarray:
        """True where every targeted digit was reached."""
        flags = list(self.reached.values())
        return np.logical_and.reduce(flags) if flags else np.array(True)


# -- the model ------------------------------------------------------------------------------


class GloveModel(KinematicModel):
    """A glove model: FK of the fingertip links in ``glove_base`` (Pinocchio), and the glove IK.

    Build one with :meth:`default`, :meth:`from_profile` or :meth:`from_urdf`. Any URDF whose
    fingertip links follow ``<f>tip`` under a base link ``glove_base``, with the glove joint
    names of :data:`naming.GLOVE_JOINT_NAMES`, works; digits without any of their joints or tip
    link are absent, and the other joints are held at zero.

    Attributes:
        urdf: the URDF text.
        profile: the profile it was generated from, or None for a foreign URDF.
        digits: the digits present, thumb first.
        joint_names: their glove joints, in :data:`naming.GLOVE_JOINT_NAMES` order.
        lower, upper: joint limits (rad) in ``joint_names`` order.
        side: ``"right"`` or ``"left"`` (from the profile; for a foreign URDF guessed from the
            thumb and little tips, None without them).
    """

    KIND = "glove"
    PROFILE = GloveProfile
    URDF_FROM_PROFILE = staticmethod(glove_urdf)
    VECTOR_WHERE = "glove readings"

    def __init__(self, urdf: str, profile: GloveProfile | None = None, source: str | None = None):
        digits = _present_digits(parse_urdf(urdf, source), source)
        super().__init__(
            urdf,
            profile,
            source,
            digits=digits,
            joints=[j for j in GLOVE_JOINT_NAMES if joint_digit(j) in digits],
            tip_frames=[naming.glove_tip_frame(d) for d in digits],
            base_frame=GLOVE_BASE_FRAME,
        )
        self.side = profile.side if profile is not None else self.guess_side()
        self._chains = {d: SerialChain.from_tree(self.tree, d) for d in self.digits}
        self._chain_index = {
            d: np.array([self.joint_names.index(j) for j in c.joints])
            for d, c in self._chains.items()
        }
        self._planar: dict[str, PlanarFollower | None] = {}
        for d, chain in self._chains.items():
            split = chain.joints.index(naming.glove_joint(d, "split"))
            try:
                self._planar[d] = PlanarFollower(chain, split)
            except ValueError as exc:
                log.info("glove %s chain is not planar (%s): numerical follow only", d, exc)
                self._planar[d] = None

    def joint_limits(self) -> dict[str, tuple[float, float]]:
        """The joint limits (rad) by glove joint name, for the joints that have a finite range
        (a URDF joint with both limits 0 has none). A reading outside them is not one the
        exoskeleton can take: the pipeline flags its frame invalid."""
        return super().joint_limits()

    # -- FK ----------------------------------------------------------------------------------
    def fingertip_frames(
        self, readings: Mapping[str, float] | np.ndarray | None
    ) -> dict[str, np.ndarray]:
        """Fingertip frames ``{digit: T_glove_tip}`` (4x4, m) for glove readings (rad)."""
        return super().fingertip_frames(readings)

    def fingertip_frames_batch(
        self,
        readings: np.ndarray,
        T_base: np.ndarray | None = None,
        out: Mapping[str, np.ndarray] | None = None,
    ) -> dict[str, np.ndarray]:
        """Fingertip frames ``{digit: (N, 4, 4)}`` for readings (N, len(joint_names)), rad.

        Vectorized numpy (products of exponentials extracted from the Pinocchio model); the
        same numbers as :meth:`fingertip_frames`, much faster for recordings. ``T_base``
        (4, 4): the frames premultiplied by it (``T_palm_glove @ T_glove_tip``: fingertip
        targets, a block of frames at a time); ``out``: per digit an (N, 4, 4) array to
        write them into (the pipeline's one block of every digit's targets).
        """
        Q = np.asarray(readings, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != len(self.joint_names):
            raise CoupledIKError(
                f"fingertip_frames_batch: expected readings of shape (N, {len(self.joint_names)}),"
                f" got {Q.shape}"
            )
        return {
            d: c.forward(Q[:, self._chain_index[d]], T_base, None if out is None else out[d])
            for d, c in self._chains.items()
        }

    def flexion_references(
        self, readings: Mapping[str, float] | np.ndarray | None
    ) -> dict[str, np.ndarray]:
        """What the glove's tip follows of a fingertip's orientation, per digit: (3, 3) rows
        ``w`` (the split axis in ``glove_base`` at these readings), ``e1``, ``e2`` (a basis of
        the tip's flexion plane, in the tip frame).

        A chain of a split joint and three parallel flexion joints reaches a fingertip's
        position and one angle of its orientation: the angle, about the flexion axis, at which
        the fingertip sees the split axis (``atan2(e2 . v, e1 . v)`` with ``v = R_tip^T w``).
        The glove tip and the fingertip agree in that angle exactly, not in the other two
        (see "Geometry consequence" in the module docstring), so an alignment fit compares
        that angle. Digits without such a chain are absent.
        """
        q = self.vector(readings)
        out = {}
        for d, planar in self._planar.items():
            if planar is None:
                continue
            qd = q[self._chain_index[d]][None]
            P = planar.chain._prefix(qd, planar.split)[0, :3, :3]
            t0 = planar.tip0[:3, :3]
            e1 = t0.T @ planar.w_s
            e2 = t0.T @ np.cross(planar.n, planar.w_s)
            out[d] = np.stack([P @ planar.w_s, e1, e2])
        return out

    # -- glove IK ----------------------------------------------------------------------------
    def follow(
        self,
        T_glove_tip_targets: Mapping[str, np.ndarray],
        q0: Mapping[str, float] | np.ndarray | None = None,
        position_tolerance: float = 1e-4,
        max_iterations: int = 40,
    ) -> GloveFollow:
        """The glove readings that put each glove tip at its target (the glove follows a hand).

        Long fingers (and any digit whose chain is a split joint plus three parallel flexion
        joints) are solved in closed form: position and flexion-plane pitch exactly, the yaw
        as the glove's geometry dictates (see the module docstring). Digits with more joints
        (the thumb's R) start from that closed form with the extra joints at ``q0`` (or 0)
        and are refined by damped least squares with task priority: position first, then
        orientation in the remaining freedom. Glove joint limits are enforced by clipping.
        Unreachable targets give a best effort with ``reached`` False, never an exception.

        Args:
            T_glove_tip_targets: ``{digit: T_glove_tip}`` targets, 4x4 or (N, 4, 4), in
                ``glove_base`` (hand fingertip frames through ``inv(T_palm_glove)``).
            q0: seed readings (rad): a dict, a vector (``joint_names`` order) or (N, n) array;
                used for the thumb's R and for digits without a closed form (default: R at 0,
                other joints mid-range).
            position_tolerance: tip position error (m) below which a digit counts as reached.
            max_iterations: iteration limit of the numerical refinement.

        Returns:
            A :class:`GloveFollow` with the readings of the targeted digits' joints only.
        """
        if not T_glove_tip_targets:
            return GloveFollow({}, {}, {}, {})
        single = None
        targets = {}
        for d, T in T_glove_tip_targets.items():
            if d not in self.digits:
                raise UnknownNameError("glove digit", d, self.digits)
            T = np.asarray(T, dtype=float)
            is_single = T.shape == (4, 4)
            if single is None:
                single = is_single
            elif single != is_single:
                raise CoupledIKError("follow: targets must all be 4x4 or all (N, 4, 4)")
            targets[d] = T[None] if is_single else T
        sizes = {T.shape[0] for T in targets.values()}
        if len(sizes) != 1 or any(T.shape[1:] != (4, 4) for T in targets.values()):
            raise CoupledIKError("follow: targets must share one shape (N, 4, 4)")
        n = sizes.pop()
        seed = self._seed(q0, n)
        if q0 is None:  # numerical digits start mid-range (a bent linkage, not the straight zero)
            for d, planar in self._planar.items():
                if planar is None:
                    idx = self._chain_index[d]
                    seed[:, idx] = 0.5 * (self.lower[idx] + self.upper[idx])
        readings, pos_err, rot_err, reached = {}, {}, {}, {}
        for d, T in targets.items():
            chain = self._chains[d]
            idx = self._chain_index[d]
            q = self._follow_digit(d, chain, T, seed[:, idx], max_iterations)
            q = np.clip(q, chain.lower, chain.upper)
            tip = chain.forward(q)
            perr = np.linalg.norm(tip[:, :3, 3] - T[:, :3, 3], axis=1)
            rerr = np.linalg.norm(
                log_SO3_batch(T[:, :3, :3] @ tip[:, :3, :3].transpose(0, 2, 1)), axis=1
            )
            ok = np.isfinite(T).all(axis=(1, 2)) & (perr <= position_tolerance)
            for i, j in enumerate(chain.joints):
                readings[j] = q[:, i]
            pos_err[d], rot_err[d], reached[d] = perr, rerr, ok
        order = [j for j in self.joint_names if j in readings]
        readings = {j: readings[j] for j in order}
        parts = (readings, pos_err, rot_err, reached)
        if single:
            parts = tuple({k: v[0] for k, v in m.items()} for m in parts)
        return GloveFollow(*parts)

    def _seed(self, q0, n: int) -> np.ndarray:
        if q0 is None:
            return np.zeros((n, len(self.joint_names)))
        if isinstance(q0, Mapping):
            return np.broadcast_to(self.vector(q0), (n, len(self.joint_names))).copy()
        arr = np.asarray(q0, dtype=float)
        if arr.ndim == 1:
            arr = self.vector(arr)
        if arr.shape not in ((n, len(self.joint_names)), (len(self.joint_names),)):
            raise CoupledIKError(
                f"follow: q0 must have shape ({len(self.joint_names)},) or "
                f"({n}, {len(self.joint_names)}), got {arr.shape}"
            )
        return np.broadcast_to(arr, (n, len(self.joint_names))).copy()

    def _follow_digit(self, d, chain, T, seed, max_iterations) -> np.ndarray:
        planar = self._planar[d]
        finite = np.isfinite(T).all(axis=(1, 2))
        T = np.where(finite[:, None, None], T, np.eye(4))
        if planar is not None:
            q = planar.solve(T, seed[:, : planar.split])
            if planar.split == 0:
                return q
        else:
            q = np.clip(seed, chain.lower, chain.upper)
        return refine(chain, T, q, max_iterations)
