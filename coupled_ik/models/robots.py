"""The generated model files committed under ``robots/`` and how to regenerate them.

``coupled-ik regen`` (or ``make regen``) rewrites them; ``tests/test_robots.py`` fails when the
committed files differ from what the code generates.
"""

from __future__ import annotations

from pathlib import Path

from coupled_ik.models.hand import HandProfile, hand_urdf
from coupled_ik.models.profile_io import write_text_atomic

ROBOTS_DIR = Path(__file__).resolve().parents[2] / "robots"


def generated_files() -> dict[str, str]:
    """Relative path under ``robots/`` -> file content, for every generated file."""
    files: dict[str, str] = {}
    for side in ("right", "left"):
        profile = HandProfile.default(side)
        files[f"hand/{side}.urdf"] = hand_urdf(profile)
        files[f"hand/{side}_profile.yaml"] = _profile_text(profile)
    try:
        from coupled_ik.models.glove import glove_generated_files
    except ImportError:  # the glove model is optional while it is being built
        pass
    else:
        files.update(glove_generated_files())
    return files


def _profile_text(profile: HandProfile) -> str:
    import yaml

    return "# coupled_ik hand profile (SI units: m, rad)\n" + yaml.safe_dump(
        profile.to_dict(), sort_keys=False, default_flow_style=None
    )


def regenerate(root: Path = ROBOTS_DIR) -> list[Path]:
    """Write every generated file under ``root``; returns the paths written."""
    written = []
    for rel, text in generated_files().items():
        path = root / rel
        write_text_atomic(path, text)
        written.append(path)
    return written


def stale_files(root: Path = ROBOTS_DIR) -> list[str]:
    """Generated files that are missing or differ from what the code generates."""
    stale = []
    for rel, text in generated_files().items():
        path = root / rel
        if not path.exists() or path.read_text() != text:
            stale.append(rel)
    return stale
