"""Test helpers shared by the device tests: the firmware emulator built and run on a pty."""

from __future__ import annotations

import re
import select
import signal
import subprocess
import sys
from pathlib import Path

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"


def build_emulator(build: Path) -> Path:
    """Build ``firmware/emulator`` into ``build`` (make + gcc); returns the executable."""
    r = subprocess.run(
        ["make", "-C", str(FIRMWARE), f"BUILD={build}", f"PYTHON={sys.executable}", "emulator"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    return build / "glove_emulator"


class Emulator:
    """The emulator as a subprocess; ``path`` is what it printed first."""

    def __init__(self, exe: Path, *args: str):
        self.proc = subprocess.Popen(
            [str(exe), *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
        )
        ready, _, _ = select.select([self.proc.stdout], [], [], 10.0)
        assert ready, "emulator did not start"
        self.path = self.proc.stdout.readline().strip()
        assert self.path, self.proc.stderr.read()
        self.stderr = ""

    def stop(self, sig: int = signal.SIGTERM) -> dict[str, int]:
        """Stop it; returns the counters of its ``produced=...`` statistics line."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        _, self.stderr = self.proc.communicate(timeout=10)
        lines = [ln for ln in self.stderr.splitlines() if "produced=" in ln]
        return {k: int(v) for k, v in re.findall(r"(\w+)=(-?\d+)", lines[-1])} if lines else {}

    def __enter__(self) -> Emulator:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
