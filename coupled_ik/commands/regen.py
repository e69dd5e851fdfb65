"""``coupled-ik regen``: rewrite the generated URDFs and profiles under ``robots/``."""

from __future__ import annotations

import argparse
from pathlib import Path

from coupled_ik.models.robots import ROBOTS_DIR, regenerate


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--root",
        type=Path,
        default=ROBOTS_DIR,
        help="folder to write into (default: the repository's robots/)",
    )


def run(args: argparse.Namespace) -> int:
    for path in regenerate(args.root):
        print(f"wrote {path}")
    return 0
