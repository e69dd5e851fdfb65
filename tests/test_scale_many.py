"""Many recordings: files, folders and globs in, a mirrored output folder out, manifests that
make a rerun skip what is done, failures reported without stopping the others (real solver,
real forked workers)."""

from __future__ import annotations

import json
import os
import shutil
import signal

import numpy as np
import pytest

from coupled_ik.cli import main
from coupled_ik.errors import CoupledIKError
from coupled_ik.io.recordings import read_table, write_table
from coupled_ik.pipeline import manifest, many, parallel, parts


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    """in/p1/a.csv, in/p1/b.parquet, in/p2/deep/c.csv (three short simulated recordings)."""
    root = tmp_path_factory.mktemp("lab")
    src = root / "src.csv"
    assert main(["simulate", "-o", str(src), "--motion", "grasp", "--seed", "3"]) == 0
    rec = read_table(src)
    for k, rel in enumerate(["p1/a.csv", "p1/b.parquet", "p2/deep/c.csv"]):
        path = root / "in" / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        write_table(path, {n: rec[n][k * 60 : k * 60 + 120] for n in rec.names})
    return root


@pytest.fixture
def inputs(lab, tmp_path):
    shutil.copytree(lab / "in", tmp_path / "in")
    return tmp_path / "in"


def test_files_folders_and_globs_are_found_with_their_relative_paths(inputs, tmp_path):
    found = many.find_inputs([inputs])
    assert [str(r) for _, r in found] == ["p1/a.csv", "p1/b.parquet", "p2/deep/c.csv"]
    found = many.find_inputs([str(inputs / "**" / "*.csv")])
    assert [str(r) for _, r in found] == ["p1/a.csv", "p2/deep/c.csv"]
    assert [str(r) for _, r in many.find_inputs([inputs / "p1" / "b.parquet"])] == ["b.parquet"]
    tasks = many.plan([inputs], inputs / "out", format="parquet")
    assert [str(t.output.relative_to(inputs / "out")) for t in tasks] == [
        "p1/a_solved.parquet",
        "p1/b_solved.parquet",
        "p2/deep/c_solved.parquet",
    ]
    assert [t.frames for t in tasks] == [120, 120, 120]
    with pytest.raises(CoupledIKError, match="nothing.csv: no such file, folder or glob"):
        many.find_inputs([tmp_path / "nothing.csv"])
    with pytest.raises(CoupledIKError, match=r"\*.json: no recording"):
        many.find_inputs([str(inputs / "*.json")])


def test_outputs_are_mirrored_with_manifests_and_a_rerun_skips_them(inputs, tmp_path):
    out = tmp_path / "out"
    table = many.solve_many([inputs], out, jobs=2, progress=False)
    assert table["status"] == ["solved"] * 3 and table["frames"] == [120] * 3
    a = out / "p1" / "a_solved.csv"
    data = json.loads(manifest.manifest_path(a).read_text())
    assert data["input_sha256"] == manifest.file_digest(inputs / "p1" / "a.csv")
    assert data["frames"] == 120 and data["valid_fraction"] == 1.0 and data["run_time_s"] > 0
    assert data["settings"]["solver"] == "coupled" and data["version"]
    assert (out / "p1" / "b_solved.parquet").exists() and (out / "p2/deep/c_solved.csv").exists()
    # the same as `coupled-ik solve` of that one recording
    single = tmp_path / "single.csv"
    assert main(["solve", str(inputs / "p1" / "a.csv"), "-o", str(single), "--jobs", "1"]) == 0
    x, y = read_table(a), read_table(single)
    for name in y.names:
        np.testing.assert_allclose(x[name], y[name], atol=1e-9, rtol=0, err_msg=name)

    assert many.solve_many([inputs], out, progress=False)["status"] == ["skipped"] * 3
    # a changed input, a missing manifest (a crash between output and manifest), a cut output
    rec = read_table(inputs / "p1" / "a.csv")
    write_table(inputs / "p1" / "a.csv", {n: rec[n][:100] for n in rec.names})
    manifest.manifest_path(out / "p1" / "b_solved.parquet").unlink()
    c = out / "p2" / "deep" / "c_solved.csv"
    c.write_bytes(c.read_bytes()[:-10])
    table = many.solve_many([inputs], out, jobs=1, progress=False)
    assert table["status"] == ["solved"] * 3 and table["frames"] == [100, 120, 120]
    assert len(read_table(c)) == 120
    # other settings redo all; so does force
    table = many.solve_many([inputs], out, options=["--no-motion-prior"], progress=False)
    assert table["status"] == ["solved"] * 3
    assert many.solve_many([inputs], out, force=True, progress=False)["status"] == ["solved"] * 3
    assert many.solve_many([inputs], out, progress=False)["status"] == ["skipped"] * 3


def test_a_failing_recording_is_reported_and_the_others_are_solved(inputs, tmp_path, capsys):
    (inputs / "p1" / "broken.csv").write_text("time,index_f_joint\n0.0,zzz\n")
    out = tmp_path / "out"
    code = main(["batch", str(inputs), "-o", str(out), "--jobs", "2", "--no-progress"])
    assert code == 2
    captured = capsys.readouterr()
    assert "FAILED " + str(inputs / "p1" / "broken.csv") + ": " in captured.err
    assert (
        "3 of 4 recordings solved; not solved: " + str(inputs / "p1" / "broken.csv") in captured.err
    )
    assert "4 recordings: 3 solved (360 frames), 0 skipped" in captured.out
    assert not (out / "p1" / "broken_solved.csv").exists()
    (inputs / "p1" / "broken.csv").unlink()
    assert main(["batch", str(inputs), "-o", str(out), "--no-progress"]) == 0
    assert "3 skipped" in capsys.readouterr().out


def test_a_killed_batch_worker_is_rerun_and_a_second_death_is_a_failed_task(tmp_path, capsys):
    def fn(item, report):
        marker = tmp_path / f"ran_{item}"
        first = not marker.exists()
        marker.touch()
        if item == 1 and first or item == 2:
            os.kill(os.getpid(), signal.SIGKILL)
        return item * 10

    finished = []
    out = parallel.map_tasks(fn, [0, 1, 2, 3], 2, done=lambda i, r: finished.append(i))
    assert out[:2] == [0, 10] and out[3] == 30
    assert isinstance(out[2], parallel.WorkerDied) and "killed by SIGKILL" in str(out[2])
    assert sorted(finished) == [0, 1, 2, 3]
    assert capsys.readouterr().err.count("running it again") == 2  # items 1 and 2, once each


def test_the_local_workers_are_a_pool_forked_once():
    def fn(item, report):
        report(1)
        return os.getpid(), os.getppid()

    seen = []
    out = parallel.map_tasks(fn, list(range(12)), 2, progress=seen.append, poll_s=0.01)
    pids = {pid for pid, _ in out}
    assert len(pids) == 2 and os.getpid() not in pids  # two workers took all twelve
    assert {parent for _, parent in out} == {os.getpid()} and sum(seen) == 12


def test_a_csv_chunk_starts_at_its_line_found_without_parsing(tmp_path, monkeypatch):
    path = tmp_path / "r.csv"
    t = np.arange(500) * 0.01
    write_table(path, {"time": t, "index_f_joint": np.linspace(0.0, 1.0, 500)})
    for row in (1, 7, 250, 499, 3):  # counted on from the last line found, or afresh
        where, first = parts._csv_line(path, row, piece=64)  # pieces shorter than lines
        with open(path, "rb") as f:
            f.seek(where["first_byte"])
            assert first == row and float(f.readline().split(b",")[0]) == t[row]
    assert parts._csv_line(path, 600) == ({}, 0)  # past the end: from the start
    lines = path.read_bytes().split(b"\n")
    for cut in (b"\n\n", b"\r"):  # an empty line, a lone CR after row 3: from the start
        (tmp_path / "bad.csv").write_bytes(b"\n".join(lines[:5]) + cut + b"\n".join(lines[5:]))
        assert parts._csv_line(tmp_path / "bad.csv", 10) == ({}, 0)
    # a batch of a CSV in six chunks: the numbers of the recording solved whole
    src = tmp_path / "long.csv"
    assert main(["simulate", "-o", str(src), "--motion", "free", "--duration", "60"]) == 0
    monkeypatch.setattr(parts, "CHUNK_FRAMES", 1000)
    assert many.solve_many([src], tmp_path / "chunks", jobs=2, progress=False)["frames"] == [6001]
    assert many.solve_many([src], tmp_path / "whole", jobs=1, progress=False)["frames"] == [6001]
    a = read_table(tmp_path / "chunks" / "long_solved.csv")
    b = read_table(tmp_path / "whole" / "long_solved.csv")
    assert np.array_equal(a.time, b.time)
    joints = [n for n in b.names if n.endswith("_joint")]
    assert max(float(np.nanmax(np.abs(a[n] - b[n]))) for n in joints) < 1e-6  # the lead-ins


def test_solve_of_several_recordings_into_a_folder_is_resumable(inputs, tmp_path, capsys):
    out = tmp_path / "out"
    recs = [str(inputs / "p1" / "a.csv"), str(inputs / "p1" / "b.parquet")]
    assert main(["solve", *recs, "-o", str(out), "--jobs", "1", "--no-progress"]) == 0
    assert "2 recordings: 2 solved (240 frames), 0 skipped" in capsys.readouterr().out
    a, b = out / "a_solved.csv", out / "b_solved.csv"  # solve's default format: csv
    assert manifest.read_manifest(a)["frames"] == 120 and manifest.read_manifest(b)
    stamp = a.stat().st_mtime_ns
    assert main(["solve", *recs, "-o", str(out), "--no-progress"]) == 0
    text = capsys.readouterr().out
    assert f"{recs[0]} -> {a} (skipped, 120 frames: manifest matches)" in text
    assert "0 solved (0 frames), 2 skipped" in text and a.stat().st_mtime_ns == stamp
    # batch sees the same manifests; --force redoes them
    assert main(["batch", *recs, "-o", str(out), "--format", "csv", "--no-progress"]) == 0
    assert "2 skipped" in capsys.readouterr().out
    assert main(["solve", *recs, "-o", str(out), "--force", "--no-progress"]) == 0
    assert "2 solved (240 frames), 0 skipped" in capsys.readouterr().out
    assert a.stat().st_mtime_ns != stamp
    # --strict counts the full summaries' warnings: one by one, nothing skipped
    assert main(["solve", *recs, "-o", str(out), "--strict", "--no-progress"]) in (0, 1)
    text = capsys.readouterr().out
    assert "skipped (manifest matches)" not in text and text.count("frames/s") >= 2


def test_the_backend_is_passed_to_each_solve_and_recorded_in_the_manifest(inputs, tmp_path):
    out = tmp_path / "out"
    rec = inputs / "p1" / "a.csv"
    table = many.solve_many([rec], out, jobs=1, backend="batched", progress=False)
    assert table["status"] == ["solved"]
    assert many.pipeline_for(many.solve_args(["--backend", "batched"])).backend == "batched"
    data = manifest.read_manifest(out / "a_solved.csv")
    assert data["settings"]["backend"] == "batched"
    assert many.solve_many([rec], out, backend="batched", progress=False)["status"] == ["skipped"]
    # another backend redoes the output (from the command line too)
    args = ["batch", str(rec), "-o", str(out), "--backend", "placo", "--no-progress"]
    assert main(args) == 0
    assert manifest.read_manifest(out / "a_solved.csv")["settings"]["backend"] == "placo"
    x, y = read_table(out / "a_solved.csv"), read_table(inputs / "p1" / "a.csv")
    assert len(x) == len(y) == 120


@pytest.mark.parametrize(
    "extra, says",
    [
        (["--format", "openxr"], "batch --format openxr"),
        (["--strict"], "batch --strict"),
        (["--on-invalid", "fail"], "batch --on-invalid fail"),
        (["--backend", "batched", "--track-alignment"], "does not support alignment tracking"),
    ],
)
def test_batch_refuses_what_it_does_not_do(inputs, tmp_path, extra, says, capsys):
    out = tmp_path / "out"
    assert main(["batch", str(inputs), "-o", str(out), "--no-progress", *extra]) == 2
    err = capsys.readouterr().err
    assert err.count(says) == 1 and not out.exists()  # refused once, before any recording
