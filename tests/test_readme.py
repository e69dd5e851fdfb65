"""The README's Python example runs as written and does what its comments say."""

from __future__ import annotations

import re
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_readme_python_example_recovers_its_posture(tmp_path):
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), flags=re.S)
    assert blocks, "README.md: no ```python example"
    run = subprocess.run(
        [sys.executable, "-c", blocks[0]],
        capture_output=True,
        text=True,
        cwd=tmp_path,  # not the repository: the installed package, as a user has it
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    dip, converged, _ = run.stdout.split(maxsplit=2)
    assert abs(float(dip) - 0.4) < 1e-6  # the DIP of the posture the glove followed, rad
    assert converged == "True"
