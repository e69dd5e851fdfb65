"""The OpenSCAD sources in calibration/scad render with the real OpenSCAD, and their one
parameter does what the files say (the mold's arms meet at the requested angle)."""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

SCAD = Path(__file__).resolve().parents[1] / "calibration" / "scad"
OPENSCAD = shutil.which("openscad")

pytestmark = pytest.mark.skipif(
    OPENSCAD is None,
    reason="OpenSCAD missing: apt-get install -y openscad (make test installs it)",
)


def render(tmp_path: Path, name: str, **params) -> np.ndarray:
    """Render calibration/scad/<name>.scad to ASCII STL; return its vertices (mm)."""
    out = tmp_path / f"{name}_{abs(hash(tuple(sorted(params.items()))))}.stl"
    defines = []
    for key, value in params.items():
        value = f'"{value}"' if isinstance(value, str) else str(value).lower()
        defines += ["-D", f"{key}={value}"]
    r = subprocess.run(
        [
            OPENSCAD,
            *defines,
            "--export-format",
            "asciistl",
            "-o",
            str(out),
            str(SCAD / f"{name}.scad"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    assert "WARNING" not in r.stderr and "ERROR" not in r.stderr, r.stderr
    vertices = [
        [float(x) for x in line.split()[1:]]
        for line in out.read_text().splitlines()
        if line.strip().startswith("vertex")
    ]
    assert vertices, f"{name}.scad rendered an empty solid"
    return np.array(vertices)


@pytest.mark.parametrize("angle_deg", [30, 60, 90, 120])
def test_mold_arms_meet_at_the_angle(tmp_path, angle_deg):
    v = render(tmp_path, "mold", angle=angle_deg, label=False)
    # one channel lies along +x; the far end of the other one points at angle_deg from -x
    r = np.hypot(v[:, 0], v[:, 1])
    far = v[(r > 40) & (v[:, 1] > 10)]
    cx, cy = far[:, :2].mean(axis=0)
    assert np.degrees(np.arctan2(cy, -cx)) == pytest.approx(angle_deg, abs=1.5)
    assert v[:, 0].max() == pytest.approx(45, abs=1)  # arm_length, mm


@pytest.mark.parametrize("joint, after_mm", [("mcp", 46 + 27 + 26), ("pip", 27 + 26), ("dip", 26)])
def test_assisting_object_ramp_drops_by_the_angle(tmp_path, joint, after_mm):
    # the segments distal of the bent joint rest on a ramp turned down by the angle; its far
    # end is after_mm * sin(angle) below the support, plus the 4 mm base
    for angle_deg in (20, 45):
        v = render(tmp_path, "assisting_object", joint=joint, angle=angle_deg)
        drop = after_mm * np.sin(np.radians(angle_deg)) + 4
        assert v[:, 2].min() == pytest.approx(-drop, abs=1.0)


def test_alignment_jig_mirrors_for_the_left_hand(tmp_path):
    right = render(tmp_path, "alignment_jig")
    left = render(tmp_path, "alignment_jig", mirror_left=True)
    assert left[:, 0].min() == pytest.approx(-right[:, 0].max(), abs=0.5)
    assert left[:, 0].max() == pytest.approx(-right[:, 0].min(), abs=0.5)
