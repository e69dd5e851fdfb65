"""Issue 23 item 5 and issue 25's outputs: ``solve -o`` checked before the solve, unwritable
folders in one line, SIGTERM like Ctrl-C, stale temporary files swept, devices refused."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from coupled_ik.cli import main
from coupled_ik.io.atomic import atomic_open, sweep_stale
from coupled_ik.io.recordings import read_recording, read_table, write_table
from coupled_ik.pipeline.batch import Pipeline

REFERENCE = Path(__file__).parent / "reference"
RECORDING = REFERENCE / "recording.csv"


@pytest.fixture
def no_solve(monkeypatch):
    """Fail the test if a solve starts: the output must be refused before."""

    def solve_recording(*args, **kwargs):
        raise AssertionError("the solve started before the output was checked")

    monkeypatch.setattr(Pipeline, "solve_recording", solve_recording)


@pytest.mark.parametrize(
    "output, expected",
    [
        ("nope/deeper/out.csv", "does not exist"),
        ("out.txt", "unknown file type '.txt'"),
        ("INPUT", "refusing to overwrite the input recording"),
        ("/dev/null", "unknown file type"),
    ],
)
def test_output_refused_before_the_solve(tmp_path, no_solve, capsys, output, expected):
    rec = tmp_path / "rec.csv"
    rec.write_bytes(RECORDING.read_bytes())
    out = str(rec) if output == "INPUT" else output
    if not out.startswith("/"):
        out = str(tmp_path / out)
    assert main(["solve", str(rec), "-o", out, "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert expected in err and len(err.strip().splitlines()) == 1, err
    assert rec.read_bytes() == RECORDING.read_bytes()


def test_device_output_is_refused_not_replaced(tmp_path):
    # /dev/null with a .csv name: a symlink to the device, as a careless -o would give
    dev = tmp_path / "null.csv"
    dev.symlink_to("/dev/null")
    r = subprocess.run(
        [sys.executable, "-m", "coupled_ik.cli", "solve", str(RECORDING), "-o", str(dev)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 2 and "not a regular file: refusing to replace it" in r.stderr
    assert "Traceback" not in r.stderr
    assert dev.is_symlink() and os.path.realpath(dev) == "/dev/null"
    with pytest.raises(OSError, match="refusing to replace it"):
        with atomic_open(dev, "w") as f:
            f.write("x")
    assert Path("/dev/null").is_char_device()


@pytest.mark.parametrize("kind", ["file_in_the_way", "read_only"])
def test_unwritable_folder_for_several_inputs(tmp_path, no_solve, capsys, kind):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    for p in (a, b):
        p.write_bytes(RECORDING.read_bytes())
    if kind == "file_in_the_way":
        (tmp_path / "blocker").write_text("")
        out = tmp_path / "blocker" / "sub"
    else:
        if os.geteuid() == 0:
            pytest.skip("root writes into a read-only folder; run the suite as a user")
        out = tmp_path / "ro"
        out.mkdir()
        out.chmod(0o500)
    try:
        assert main(["solve", str(a), str(b), "-o", str(out), "--no-progress"]) == 2
    finally:
        if kind == "read_only":
            out.chmod(0o700)
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and str(out) in err, err


def _catches_sigterm(pid: int) -> bool:
    """Whether the process has a SIGTERM handler (Linux: SigCgt in /proc/PID/status)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = next(line.split()[1] for line in status.splitlines() if line.startswith("SigCgt"))
    return bool(int(mask, 16) >> (signal.SIGTERM - 1) & 1)


def test_sigterm_during_a_solve_leaves_no_temporary_file(tmp_path):
    rec = read_recording(REFERENCE / "long_recording.parquet")
    big = tmp_path / "big.parquet"
    n = len(rec)
    reps = 6
    step = float(np.median(np.diff(rec.time)))
    t = np.concatenate([rec.time + k * (rec.time[-1] + step) for k in range(reps)])
    write_table(big, {"time": t, **{k: np.tile(v, reps) for k, v in rec.columns.items()}})
    out = tmp_path / "out.csv"
    proc = subprocess.Popen(
        # placo: frame by frame, still solving 2 s in (the batched backend may be done by then)
        [sys.executable, "-m", "coupled_ik.cli", "solve", str(big), "-o", str(out), "-j", "1"]
        + ["--backend", "placo"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 60
    while not _catches_sigterm(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)  # until solve has installed its handler (imports take a while)
    time.sleep(2.0)  # into the solve
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert len(t) == reps * n
    assert proc.returncode == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["big.parquet"]


def test_stale_temporary_files_swept_on_the_next_write(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".out.csv.{dead.pid}.abc123.tmp"
    live = tmp_path / f".out.csv.{os.getppid()}.def456.tmp"  # a live process's write
    other = tmp_path / f".other.csv.{dead.pid}.abc123.tmp"  # another target's
    for p in (stale, live, other):
        p.write_bytes(b"partial")
    write_table(tmp_path / "out.csv", {"time": [0.0, 1.0]})
    assert not stale.exists() and live.exists() and other.exists()
    assert read_table(tmp_path / "out.csv").time.tolist() == [0.0, 1.0]
    assert sweep_stale(tmp_path / "other.csv") == [other]


def test_interrupted_atomic_write_removes_its_temporary_file(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with atomic_open(tmp_path / "x.csv", "w") as f:
            f.write("time\n")
            raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
