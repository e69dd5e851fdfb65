"""Worker processes that die: the chunk is run again once, then reported; a killed parent
leaves no workers behind. Real processes and real signals (SIGKILL)."""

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
from coupled_ik.io.recordings import read_table, write_table
from coupled_ik.pipeline import manifest, parallel

pytestmark = pytest.mark.skipif(not parallel.can_fork(), reason="needs fork (Linux)")

EXE = [sys.executable, "-m", "coupled_ik.cli"]


def _square_unless_first_run(marker_dir: Path):
    """A chunk function that SIGKILLs its own process on its first run of chunk 1."""

    def fn(start, stop, report):
        marker = marker_dir / f"ran_{start}"
        first = not marker.exists()
        marker.touch()
        report(stop - start)
        if start == 10 and first:
            os.kill(os.getpid(), signal.SIGKILL)
        return [k * k for k in range(start, stop)]

    return fn


def test_a_killed_worker_has_its_chunk_run_again(tmp_path, capsys):
    seen = []
    out = parallel.map_chunks(
        _square_unless_first_run(tmp_path), [(0, 10), (10, 20), (20, 30)], seen.append
    )
    assert out == [[k * k for k in range(a, a + 10)] for a in (0, 10, 20)]
    assert "died (killed by SIGKILL); running it again" in capsys.readouterr().err
    assert sum(seen) == 30  # the rerun chunk's frames are not counted twice


def test_a_worker_that_dies_twice_is_reported():
    def fn(start, stop, report):
        if start == 5:
            os._exit(3)
        return start

    t0 = time.monotonic()
    with pytest.raises(parallel.WorkerDied, match=r"of frames 5:10 died \(exit code 3\) 2 times"):
        parallel.map_chunks(fn, [(0, 5), (5, 10)])
    assert time.monotonic() - t0 < 30


def test_an_exception_in_a_worker_is_raised_in_the_parent():
    def fn(start, stop, report):
        if start:
            raise ValueError(f"bad chunk {start}")
        return start

    with pytest.raises(ValueError, match="bad chunk 3"):
        parallel.map_chunks(fn, [(0, 3), (3, 6)])


@pytest.fixture(scope="module")
def long_recording(tmp_path_factory):
    """200 000 frames: a --jobs 2 solve runs long enough to kill something during it."""
    path = tmp_path_factory.mktemp("long") / "long.parquet"
    args = ["simulate", "-o", str(path), "--motion", "free", "--duration", "2000", "--seed", "5"]
    assert main(args) == 0
    return path


def _children(pid: int) -> list[int]:
    kids = []
    for task in Path(f"/proc/{pid}/task").iterdir():
        text = (task / "children").read_text().split()
        kids.extend(int(k) for k in text)
    return kids


def _start_solve(rec: Path, out: Path) -> tuple[subprocess.Popen, list[int]]:
    proc = subprocess.Popen(
        # the placo backend: its chunks go to forked workers (batched: threads)
        [*EXE, "solve", str(rec), "-o", str(out), "-j", "2", "--no-progress", "--backend", "placo"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        kids = _children(proc.pid)
        if len(kids) == 2:
            time.sleep(0.5)  # the workers are solving now
            return proc, kids
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    proc.kill()
    raise AssertionError("no two workers appeared")


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is dead, only not yet reaped by its (new) parent
    return Path(f"/proc/{pid}/stat").read_text().split(") ")[1][0] != "Z"


def test_cli_survives_a_worker_killed_by_sigkill(long_recording, tmp_path):
    out = tmp_path / "killed.parquet"
    proc, kids = _start_solve(long_recording, out)
    os.kill(kids[1], signal.SIGKILL)
    stdout, stderr = proc.communicate(timeout=600)
    assert proc.returncode == 0, stderr
    assert "killed by SIGKILL); running it again" in stderr
    assert "Traceback" not in stderr
    expected = tmp_path / "expected.parquet"
    argv = ["solve", str(long_recording), "-o", str(expected), "--jobs", "2", "--backend", "placo"]
    assert main(argv) == 0
    a, b = read_table(out), read_table(expected)
    assert len(a) == len(b) == 200_001
    for name in b.names:
        np.testing.assert_allclose(a[name], b[name], atol=1e-9, rtol=0, err_msg=name)


def test_killing_the_parent_ends_its_workers(long_recording, tmp_path):
    out = tmp_path / "orphan.parquet"
    proc, kids = _start_solve(long_recording, out)
    os.kill(proc.pid, signal.SIGKILL)
    _, stderr = proc.communicate(timeout=60)
    deadline = time.monotonic() + 10
    while any(_alive(k) for k in kids) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not any(_alive(k) for k in kids), "workers outlived their parent"
    assert "BrokenPipeError" not in stderr and "Traceback" not in stderr
    assert not out.exists()


def test_ctrl_c_in_a_batch_leaves_only_outputs_that_are_done(tmp_path):
    """SIGINT to a batch on two pool workers: exit 130, the workers gone, and every output
    that exists complete with its manifest; no temporary or part file left."""
    src = tmp_path / "src.parquet"
    assert main(["simulate", "-o", str(src), "--motion", "free", "--duration", "60"]) == 0
    rec = read_table(src)
    (tmp_path / "in").mkdir()
    for k in range(8):
        write_table(tmp_path / "in" / f"r{k}.parquet", {n: rec[n] for n in rec.names})
    out = tmp_path / "out"
    argv = ["batch", str(tmp_path / "in"), "-o", str(out), "-j", "2", "--no-progress"]
    proc = subprocess.Popen(
        [*EXE, *argv, "--backend", "placo"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 300
    while not list(out.rglob("*.manifest.json")) and time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        time.sleep(0.05)
    kids = _children(proc.pid)
    assert len(kids) == 2  # the pool's workers, forked once
    proc.send_signal(signal.SIGINT)
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert not any(_alive(k) for k in kids)
    outputs = sorted(out.glob("*_solved.parquet"))
    assert 1 <= len(outputs) < 8
    for path in outputs:
        assert manifest.read_manifest(path)["frames"] == len(read_table(path)) == len(rec)
    left = [p.name for p in out.iterdir() if p.name.startswith(".")]
    assert not left, left
