"""Solved postures as a ROS 2 bag (MCAP storage), for ``ros2 bag`` and Foxglove.

A bag is a folder (``metadata.yaml`` and one ``.mcap`` file, which Foxglove opens directly)
with three topics:

- :data:`JOINT_STATES` (``sensor_msgs/msg/JointState``): per solved frame the 20 hand joints
  by their URDF names (rad); velocity and effort empty;
- :data:`TF` (``tf2_msgs/msg/TFMessage``): per solved frame the transform of every joint of
  the hand URDF, parent link -> child link, as ``robot_state_publisher`` would publish them:
  the digits' knuckle, bone and fingertip (``<f>_ee_link``) frames under ``palm_link``;
- :data:`ROBOT_DESCRIPTION` (``std_msgs/msg/String``): the hand's URDF, once, at the first
  frame's time.

Header stamps and log times are the recording's ``time`` plus ``time_offset`` (s; e.g. the
wall-clock time the recording started), in nanoseconds. Frames that were not solved
(``valid`` 0, NaN angles) are left out of the bag, and counted in the returned summary: a ROS
message has no way to say "no posture".

The bag is written as the frames come (``stream --rosbag`` writes it live), into
``<bag>.partial/`` next to the output, and renamed to ``<bag>`` when it is closed cleanly.
Messages go to disk in MCAP chunks of at most :data:`FLUSH_INTERVAL` seconds (or 1 MiB), so
the memory held stays bounded however long the stream. A process that is killed leaves the
``.partial`` folder, never a bag that looks complete: its ``.mcap`` holds the header and every
chunk written before the kill, without the summary, the footer or ``metadata.yaml``. Those
messages can be read back in order with an MCAP stream reader
(``mcap.stream_reader.StreamReader``, as in the tests), and ``mcap recover`` (the MCAP
project's command-line tool) rewrites them into a complete file; a new bag of the same name is
refused while the ``.partial`` folder is there.
"""

from __future__ import annotations

import os
import shutil
import sys
import tempfile
import time
import xml.etree.ElementTree as ET
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from coupled_ik.errors import CoupledIKError, ModelError
from coupled_ik.io.exports.skeleton import solved_angles
from coupled_ik.models.hand import HandModel
from coupled_ik.models.kinematics import KinematicTree
from coupled_ik.naming import PALM_FRAME

__all__ = [
    "JOINT_STATES",
    "ROBOT_DESCRIPTION",
    "TF",
    "BagSummary",
    "RosbagWriter",
    "check_bag_path",
    "partial_path",
    "write_rosbag2",
]

JOINT_STATES = "/joint_states"
TF = "/tf"
ROBOT_DESCRIPTION = "/robot_description"

INSTALL_HINT = "writing ROS 2 bags needs rosbags: pip install 'coupled_ik[rosbag2]'"

FLUSH_INTERVAL = 1.0
"""Seconds (wall clock) at most between the writes of a chunk of messages to disk."""


@dataclass
class BagSummary:
    """What a bag holds.

    Attributes:
        path: the bag folder.
        frames: frames written (one JointState and one TFMessage each).
        skipped: frames not written because they were not solved.
        transforms: transforms per TFMessage.
    """

    path: Path
    frames: int = 0
    skipped: int = 0
    transforms: int = 0


def _urdf_tree(urdf: str, source: str | None) -> list[tuple[str, str]]:
    """(parent link, child link) of every joint of a URDF, in file order."""
    try:
        root = ET.fromstring(urdf)
    except ET.ParseError as exc:
        raise ModelError(f"cannot parse URDF ({exc})", source) from exc
    return [(j.find("parent").get("link"), j.find("child").get("link")) for j in root.iter("joint")]


def partial_path(path: str | os.PathLike) -> Path:
    """The folder a bag is written into before it is complete: ``<bag>.partial``."""
    path = Path(path)
    return path.with_name(f"{path.name}.partial")


def check_bag_path(path: str | os.PathLike) -> Path:
    """``path`` as a bag folder to write: new, or an existing bag (replaced), in an existing
    folder, with no unfinished bag of the same name beside it.

    Raises:
        CoupledIKError: it exists and is not a bag, its folder does not exist, or the
            ``.partial`` folder of a killed run is there.
    """
    path = Path(path)
    if path.exists() and not (path / "metadata.yaml").is_file():
        raise CoupledIKError(f"{path}: exists and is not a ROS 2 bag; not overwriting")
    if not path.parent.is_dir():
        raise CoupledIKError(f"{path}: output folder {path.parent} does not exist")
    partial = partial_path(path)
    if partial.exists():
        raise CoupledIKError(
            f"{partial}: an unfinished bag (a run that was killed, or one still writing): read "
            "its messages with an MCAP stream reader or `mcap recover`, then remove it"
        )
    return path


class RosbagWriter:
    """Writes solved frames into a new ROS 2 bag as they come; use as a context manager.

    Entering creates ``<path>.partial/``; a clean exit completes the bag there and renames it
    to ``path``; an exception removes it (nothing left behind).

    Args:
        path: the bag folder to create. An existing bag folder (one with ``metadata.yaml``)
            is replaced when the new one is complete; anything else there is an error.
        hand: the hand model the frames are solved on.
        time_offset: added to every frame's time (s).
        flush_interval: seconds (wall clock) at most between writes of the messages to disk.

    Raises:
        CoupledIKError: rosbags is missing, or ``path`` exists and is not a bag, or an
            unfinished bag of that name is there (:func:`check_bag_path`).
    """

    def __init__(
        self,
        path: str | os.PathLike,
        hand: HandModel,
        time_offset: float = 0.0,
        flush_interval: float = FLUSH_INTERVAL,
    ):
        try:
            from rosbags.rosbag2 import StoragePlugin, Writer  # lazy: the rosbag2 extra
            from rosbags.typesys import Stores, get_typestore  # lazy: the rosbag2 extra
        except ImportError as exc:
            raise CoupledIKError(f"{INSTALL_HINT} ({exc})") from None
        self.path = check_bag_path(path)
        self.partial = partial_path(self.path)
        self.hand = hand
        self.time_offset = float(time_offset)
        self.flush_interval = float(flush_interval)
        self._offset_ns = int(round(self.time_offset * 1e9))
        self._ts = get_typestore(Stores.ROS2_JAZZY)
        self._edges = [
            e for e in _urdf_tree(hand.urdf, hand.source) if e[1] != PALM_FRAME
        ]  # the joints below the palm (an arm above it is not the hand's)
        links = sorted({link for edge in self._edges for link in edge} | {PALM_FRAME})
        self._tree = KinematicTree(hand.urdf, hand.joint_names, links, PALM_FRAME, hand.source)
        index = {name: i for i, name in enumerate(self._tree.frame_names)}
        self._parents = [index[a] for a, _ in self._edges]
        self._children = [index[b] for _, b in self._edges]
        self._writer = Writer(self.partial, version=8, storage_plugin=StoragePlugin.MCAP)
        self.summary = BagSummary(self.path, transforms=len(self._edges))
        self._described = False
        self._flushed = time.monotonic()

    def __enter__(self) -> RosbagWriter:
        w, ts = self._writer, self._ts
        w.open()  # creates the .partial folder
        try:
            self._c_joints = w.add_connection(
                JOINT_STATES, "sensor_msgs/msg/JointState", typestore=ts
            )
            self._c_tf = w.add_connection(TF, "tf2_msgs/msg/TFMessage", typestore=ts)
            self._c_urdf = w.add_connection(ROBOT_DESCRIPTION, "std_msgs/msg/String", typestore=ts)
        except BaseException:
            self.__exit__(*sys.exc_info())
            raise
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if exc_type is None:
                self._writer.close()
                self._commit()
            else:  # rosbags < 0.11 has no abort: its close writes what it has
                getattr(self._writer, "abort", self._writer.close)()
        finally:
            shutil.rmtree(self.partial, ignore_errors=True)

    def flush(self) -> None:
        """Write the messages held in memory to disk: rosbags' MCAP storage keeps the current
        chunk (up to 1 MiB) in memory; closing it writes it and its message index."""
        self._flushed = time.monotonic()
        storage = self._writer.storage
        chunk = getattr(storage, "chunk", None)
        if chunk is not None and chunk.bio.tell():
            storage.close_chunk()
        bio = getattr(storage, "bio", None)
        if bio is not None:
            bio.flush()

    def _commit(self) -> None:
        bag = self.partial
        mcap = next(bag.glob("*.mcap"))
        final = bag / f"{self.path.name}.mcap"  # the file keeps the bag's name, as ros2 bag
        mcap.rename(final)
        meta = bag / "metadata.yaml"
        meta.write_text(meta.read_text().replace(mcap.name, final.name))
        old = None
        if self.path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{self.path.name}.", dir=self.path.parent))
            os.replace(self.path, old / "old")
        os.replace(bag, self.path)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)

    def _stamp(self, t: float):
        # the offset (about 1.7e9 s for a wall-clock start) in ns on its own: added to t as a
        # float it would lose the last few hundred ns
        ns = self._offset_ns + int(round(float(t) * 1e9))
        if ns < 0:
            raise CoupledIKError(f"time {t} s + offset {self.time_offset} s is before 1970")
        return ns, self._ts.types["builtin_interfaces/msg/Time"](
            sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000
        )

    def write(self, t: float, q: np.ndarray | None) -> None:
        """One frame at time ``t`` (s): hand joint angles (rad, ``hand.joint_names`` order),
        or None / NaN for a frame that was not solved (counted, not written)."""
        q = None if q is None else np.asarray(q, dtype=float)
        if q is None or not np.all(np.isfinite(q)):
            self.summary.skipped += 1
            return
        types, ser = self._ts.types, self._ts.serialize_cdr
        ns, stamp = self._stamp(t)
        if not self._described:
            msg = types["std_msgs/msg/String"](data=self.hand.urdf)
            self._writer.write(self._c_urdf, ns, ser(msg, msg.__msgtype__))
            self._described = True
        header = types["std_msgs/msg/Header"](stamp=stamp, frame_id="")
        empty = np.zeros(0)
        js = types["sensor_msgs/msg/JointState"](
            header=header, name=list(self.hand.joint_names), position=q, velocity=empty,
            effort=empty,
        )  # fmt: skip
        self._writer.write(self._c_joints, ns, ser(js, js.__msgtype__))
        poses = np.asarray(self._tree.frame_poses(q))
        P, C = poses[self._parents], poses[self._children]
        R = np.einsum("nji,njk->nik", P[:, :3, :3], C[:, :3, :3])  # R_parent_child
        t = np.einsum("nji,nj->ni", P[:, :3, :3], C[:, :3, 3] - P[:, :3, 3])
        from scipy.spatial.transform import Rotation  # lazy: SciPy off coupled-ik's start-up

        quat = Rotation.from_matrix(R).as_quat()  # one call for every joint: x, y, z, w
        tf = types["tf2_msgs/msg/TFMessage"](
            transforms=[
                self._transform(stamp, a, b, t[k], quat[k]) for k, (a, b) in enumerate(self._edges)
            ]
        )
        self._writer.write(self._c_tf, ns, ser(tf, tf.__msgtype__))
        self.summary.frames += 1
        if time.monotonic() - self._flushed >= self.flush_interval:
            self.flush()

    def _transform(self, stamp, parent: str, child: str, t: np.ndarray, quat: np.ndarray):
        types = self._ts.types
        x, y, z, w = map(float, quat)
        return types["geometry_msgs/msg/TransformStamped"](
            header=types["std_msgs/msg/Header"](stamp=stamp, frame_id=parent),
            child_frame_id=child,
            transform=types["geometry_msgs/msg/Transform"](
                translation=types["geometry_msgs/msg/Vector3"](*map(float, t)),
                rotation=types["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
            ),
        )


def write_rosbag2(
    path: str | os.PathLike,
    hand: HandModel,
    solved: Mapping[str, np.ndarray],
    time_offset: float = 0.0,
) -> BagSummary:
    """Write a solved output (``time``, the 20 hand joints in rad, ``valid``) as a ROS 2 bag.

    Raises:
        CoupledIKError: a hand joint column is missing, rosbags is not installed, or the
            output exists and is not a bag. Nothing is left behind on failure.
    """
    time, q, valid = solved_angles(hand.joint_names, solved)
    ok = np.ones(len(q), dtype=bool) if valid is None else np.asarray(valid, dtype=float) == 1
    with RosbagWriter(path, hand, time_offset) as bag:
        for t, qi, solved_frame in zip(time, q, ok):
            bag.write(t, qi if solved_frame else None)
    return bag.summary
