from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import numpy as np
import pytest

from coupled_ik.models.hand import HandModel

# The generated-URDF cache (coupled_ik.models.urdf_cache) of this session, in a directory of
# its own: the suite starts from an empty cache, as on a fresh machine, and leaves none behind.
# Set in the environment, so the commands run as subprocesses share it.
os.environ["COUPLED_IK_CACHE_DIR"] = tempfile.mkdtemp(prefix="coupled_ik_cache.")
atexit.register(shutil.rmtree, os.environ["COUPLED_IK_CACHE_DIR"], ignore_errors=True)

# Modules whose tests hold a rate, a deadline or a process of their own (recording threads,
# live streams, a browser, killed workers, a Dask cluster, UDP and serial timing). `make test`
# runs the rest on two pytest workers (pytest-xdist) and these alone afterwards, so that a
# neighbour never takes the CPU they time themselves against.
SERIAL_MODULES = {
    "test_batch_bench.py",
    "test_exports_rosbag_live.py",
    "test_record_stream.py",
    "test_record_thread.py",
    "test_scale_dask.py",
    "test_scale_workers.py",
    "test_serial.py",
    "test_speed_benchmark.py",
    "test_stream_latency_bench.py",
    "test_udp.py",
    "test_udp_hostile.py",
    "test_viz_browser.py",
}


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.path.name in SERIAL_MODULES:
            item.add_marker(pytest.mark.serial)


@pytest.fixture(scope="session")
def right_hand() -> HandModel:
    return HandModel.default("right")


@pytest.fixture(scope="session")
def left_hand() -> HandModel:
    return HandModel.default("left")


def sample_unique_postures(hand: HandModel, n: int, seed: int = 0) -> np.ndarray:
    """Random postures within the limits where the fingertip IK has one solution.

    The planar two-link problem has two circle intersections; they merge when the middle
    (PIP) joint is straight and both are inside the thumb's limits (its MCP may hyperextend),
    so the middle joints are kept at 5 deg or more (the thumb's at 10 deg, twice its
    hyperextension limit), and every joint 2 deg inside its limits.
    """
    rng = np.random.default_rng(seed)
    lo = hand.lower + np.radians(2)
    hi = hand.upper - np.radians(2)
    for i, name in enumerate(hand.joint_names):
        if name.endswith("_middle_joint"):
            lo[i] = max(lo[i], np.radians(10 if name.startswith("thumb") else 5))
    return rng.uniform(lo, hi, size=(n, len(hand.joint_names)))


@pytest.fixture(scope="session")
def emulator_exe(tmp_path_factory) -> Path:
    """firmware/emulator built once per session (see tests/helpers.py)."""
    if shutil.which("make") is None or shutil.which("gcc") is None:
        pytest.skip("needs make and gcc to build firmware/emulator")
    from helpers import build_emulator

    return build_emulator(tmp_path_factory.mktemp("firmware-build"))
