"""Solved postures as OpenXR hand joints: the 26 joints of ``XR_EXT_hand_tracking``.

Each joint is an ``XrHandJointLocationEXT``: a pose (position in m, orientation quaternion
x, y, z, w), a radius (m) and ``XrSpaceLocationFlags``, in the order of the ``XrHandJointEXT``
enum (:data:`JOINT_NAMES`: ``XR_HAND_JOINT_PALM_EXT`` = 0, ``WRIST`` = 1,
``THUMB_METACARPAL`` = 2 ... ``LITTLE_TIP`` = 25).

The joint frames follow the OpenXR specification, ``XR_EXT_hand_tracking``, section
"Conventions of hand joints":

- a finger joint is named after the bone whose base it is (``INDEX_PROXIMAL`` is the MCP,
  at the base of the proximal phalanx); its +Z is parallel to that bone and points away
  from the fingertip, its +Y points out of the back of the finger (the nail side), and
  +X = Y x Z (right-handed). A tip joint has the frame of its distal bone.
- ``WRIST``: at the wrist's pivot; +Z parallel to the line from the wrist to the middle
  finger's metacarpal joint, away from the fingertips; +Y out of the back of the hand.
- ``PALM``: at the centre of the middle finger's metacarpal; +Z parallel to that bone, away
  from the fingertips; +Y perpendicular to the palm, towards the back of the hand.

They come from the solved hand model by forward kinematics
(:class:`~coupled_ik.io.exports.skeleton.HandSkeleton`): the wrist is ``palm_link``'s origin
(the wrist joint centre), the long fingers' metacarpal bases are placed on the palm as that
module says, the thumb's joints are its CMC, MCP and IP, the tips lie on the distal bones.
Poses are expressed in the ``WRIST`` joint's own frame by default (``base="wrist"``: the
wrist pose is the identity, and an application composes them with the wrist pose it tracks),
or in ``palm_link`` (``base="palm_link"``).

Radii are nominal half-thicknesses of an adult hand (:data:`NOMINAL_RADII`), scaled with the
model's palm length; they are not measured on the user.

Flags: a solved frame has every joint ``ORIENTATION_VALID | POSITION_VALID``; the joints that
measured joint angles move (every joint of a tracked digit but a long finger's metacarpal)
also have ``ORIENTATION_TRACKED | POSITION_TRACKED``; the palm, the wrist and the long
metacarpals are fixed in the model and only valid. An invalid frame has no flag set and NaN
values, as the specification lets a runtime report a hand it does not see.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from coupled_ik.errors import UnknownNameError
from coupled_ik.io.exports.skeleton import (
    HandSkeleton,
    frame_from_axes,
    postures,
    solved_angles,
)
from coupled_ik.io.recordings import TIME_COLUMN, VALID_COLUMN, tip_error_column
from coupled_ik.models.hand import HandModel
from coupled_ik.naming import DIGITS

__all__ = [
    "BASES",
    "FIELDS",
    "FLAGS_TRACKED",
    "FLAGS_VALID",
    "JOINT_NAMES",
    "NOMINAL_RADII",
    "HandJointLocations",
    "column",
    "hand_joint_locations",
    "openxr_columns",
]

_BONES = {"thumb": ("metacarpal", "proximal", "distal", "tip")}
_FINGER_BONES = ("metacarpal", "proximal", "intermediate", "distal", "tip")

JOINT_NAMES: tuple[str, ...] = (
    "palm",
    "wrist",
    *(f"{d}_{b}" for d in DIGITS for b in _BONES.get(d, _FINGER_BONES)),
)
"""The 26 joints in ``XrHandJointEXT`` order, lower case without prefix and suffix:
``palm`` is ``XR_HAND_JOINT_PALM_EXT`` (0), ``little_tip`` ``XR_HAND_JOINT_LITTLE_TIP_EXT``
(25)."""

FIELDS: tuple[str, ...] = ("px", "py", "pz", "qx", "qy", "qz", "qw", "radius")
"""The 8 values per joint: position (m), orientation quaternion (x, y, z, w: the order of
``XrQuaternionf``), radius (m)."""

ORIENTATION_VALID, POSITION_VALID, ORIENTATION_TRACKED, POSITION_TRACKED = 0x1, 0x2, 0x4, 0x8
"""``XrSpaceLocationFlagBits``."""
FLAGS_VALID = ORIENTATION_VALID | POSITION_VALID
FLAGS_TRACKED = FLAGS_VALID | ORIENTATION_TRACKED | POSITION_TRACKED

BASES: tuple[str, ...] = ("wrist", "palm_link")
"""Frames the poses can be expressed in."""

NOMINAL_RADII: dict[str, float] = {
    "palm": 0.014,
    "wrist": 0.018,
    "thumb_metacarpal": 0.012,
    "thumb_proximal": 0.010,
    "thumb_distal": 0.009,
    "thumb_tip": 0.008,
    **{
        f"{d}_{b}": r * (0.9 if d == "little" else 1.0)
        for d in ("index", "middle", "ring", "little")
        for b, r in zip(_FINGER_BONES, (0.010, 0.009, 0.008, 0.007, 0.006))
    },
}
"""Joint radii (m) of the default hand (palm length 95.5 mm, wrist centre to middle MCP):
half-thicknesses of an adult hand at each joint, the little finger's a tenth thinner."""

_DEFAULT_PALM_LENGTH = 0.0955


def column(joint: str, field: str) -> str:
    """Table column of one value of one joint, e.g. ``column("index_tip", "px") ==
    "index_tip_px"``; ``field`` ``"flags"`` is the joint's ``XrSpaceLocationFlags``."""
    return f"{joint}_{field}"


@dataclass(frozen=True)
class HandJointLocations:
    """The 26 joints of N frames.

    Attributes:
        values: shape (N, 26, 8), :data:`FIELDS` per joint; NaN in invalid frames.
        flags: ``XrSpaceLocationFlags`` per joint, shape (N, 26), uint32.
        base: the frame the poses are in (:data:`BASES`).
    """

    values: np.ndarray
    flags: np.ndarray
    base: str

    def pose(self, frame: int, joint: str) -> np.ndarray:
        """``T_base_joint`` (4x4, m) of one joint in one frame."""
        v = self.values[frame, JOINT_NAMES.index(joint)]
        from scipy.spatial.transform import Rotation  # lazy: SciPy off coupled-ik's start-up

        T = np.eye(4)
        T[:3, :3] = Rotation.from_quat(v[3:7]).as_matrix()
        T[:3, 3] = v[:3]
        return T


def hand_joint_locations(
    hand: HandModel | HandSkeleton,
    q: np.ndarray,
    valid: np.ndarray | None = None,
    tracked_digits: Iterable[str] = DIGITS,
    base: str = "wrist",
) -> HandJointLocations:
    """The OpenXR hand joints of solved postures.

    Args:
        hand: the hand model the postures were solved on (or its skeleton, to reuse it).
        q: joint angles (rad), shape (N, 20) in ``hand.joint_names`` order, or (20,).
        valid: per frame, whether it was solved (default: where ``q`` is finite).
        tracked_digits: digits whose angles come from measurements (their joints get the
            TRACKED flags).
        base: ``"wrist"`` (poses in the WRIST joint's frame) or ``"palm_link"``.

    Returns:
        The locations; frames that are not valid have NaN values and no flags.
    """
    if base not in BASES:
        raise UnknownNameError("OpenXR base frame", base, BASES)
    skeleton, q, ok = postures(hand, q, valid)
    tracked = set(tracked_digits)
    unknown = tracked - set(DIGITS)
    if unknown:
        raise UnknownNameError("digit", sorted(unknown)[0], DIGITS)
    n = len(q)
    values = np.full((n, len(JOINT_NAMES), len(FIELDS)), np.nan)
    flags = np.zeros((n, len(JOINT_NAMES)), dtype=np.uint32)
    if ok.any():
        R, P = _joint_frames(skeleton, q[ok])
        if base == "wrist":
            Rw, pw = R[:, 1], P[:, 1]
            P = np.einsum("nji,nkj->nki", Rw, P - pw[:, None])
            R = np.einsum("nji,nkjl->nkil", Rw, R)
        from scipy.spatial.transform import Rotation  # lazy: SciPy off coupled-ik's start-up

        quat = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat(canonical=True)
        values[ok, :, :3] = P
        values[ok, :, 3:7] = quat.reshape(-1, len(JOINT_NAMES), 4)
        values[ok, :, 7] = _radii(skeleton)
        row = np.array([_joint_flags(j, tracked) for j in JOINT_NAMES], dtype=np.uint32)
        flags[ok] = row
    return HandJointLocations(values, flags, base)


def _joint_flags(joint: str, tracked: set[str]) -> int:
    digit, _, bone = joint.partition("_")
    if digit not in tracked or (digit != "thumb" and bone == "metacarpal"):
        return FLAGS_VALID
    return FLAGS_TRACKED


def _radii(skeleton: HandSkeleton) -> np.ndarray:
    scale = float(np.linalg.norm(skeleton.mcp["middle"])) / _DEFAULT_PALM_LENGTH
    return np.array([NOMINAL_RADII[j] * scale for j in JOINT_NAMES])


def _joint_frames(skeleton: HandSkeleton, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotations (N, 26, 3, 3) and positions (N, 26, 3) of the joints in ``palm_link``: each
    joint's +Z (back along its bone) and dorsal direction, then every frame in one step."""
    sk = skeleton.frames(q)
    n = len(q)
    up = np.broadcast_to([0.0, 1.0, 0.0], (n, 3))  # palm_link's +y: dorsal, either side
    mid = sk.points["middle"]
    Z = [mid[:, 0] - mid[:, 1], -mid[:, 1]]  # palm (the middle metacarpal), wrist
    Y = [up, up]
    P = [0.5 * (mid[:, 0] + mid[:, 1]), np.zeros((n, 3))]
    for d in DIGITS:
        back, dorsal = -sk.R[d][..., 2], skeleton.bone_dorsal(sk, d)  # (N, 3 bones, 3)
        bones = [0, 1, 2, 2]  # the model's bones at the digit's joints; a tip has the distal's
        pts = sk.chain(d)
        if d != "thumb":
            Z.append(pts[:, 0] - pts[:, 1])  # the metacarpal, from its base to the MCP
            Y.append(up)
        Z += [back[:, b] for b in bones]
        Y += [dorsal[:, b] for b in bones]
        P += [pts[:, k] for k in range(pts.shape[1])]
    R = frame_from_axes(np.stack(Z, axis=1), np.stack(Y, axis=1))
    return R, np.stack(P, axis=1)


def openxr_columns(
    hand: HandModel | HandSkeleton,
    solved: Mapping[str, np.ndarray],
    base: str = "wrist",
) -> dict[str, np.ndarray]:
    """The OpenXR table of a solved output: ``time``, ``valid``, 26 x 8 value columns
    (:func:`column`, joint-major in :data:`JOINT_NAMES` order, :data:`FIELDS` within a joint)
    and 26 ``<joint>_flags`` columns.

    Args:
        hand: the hand model the output was solved on.
        solved: solved columns (``time``, the 20 hand joints in rad, ``valid``); the digits
            with a ``<digit>_tip_error`` column count as tracked (all when there is none).
        base: as :func:`hand_joint_locations`.

    Raises:
        CoupledIKError: a hand joint column is missing.
    """
    names = (hand.hand if isinstance(hand, HandSkeleton) else hand).joint_names
    time, q, valid = solved_angles(names, solved)
    tracked = [d for d in DIGITS if tip_error_column(d) in solved] or list(DIGITS)
    loc = hand_joint_locations(hand, q, valid, tracked, base)
    cols: dict[str, np.ndarray] = {
        TIME_COLUMN: time,
        VALID_COLUMN: (loc.flags[:, 1] != 0).astype(np.int8),
    }
    for j, joint in enumerate(JOINT_NAMES):
        for f, field in enumerate(FIELDS):
            cols[column(joint, field)] = loc.values[:, j, f]
    for j, joint in enumerate(JOINT_NAMES):
        cols[column(joint, "flags")] = loc.flags[:, j].astype(np.int64)
    return cols
