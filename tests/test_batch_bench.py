"""benchmarks/batch.py at smoke size: 1 and 2 local workers, a Dask LocalCluster started by
the command and one running before, the overhead's parts and the interrupted-then-resumed
batch all run, into a results folder of the test's own (real commands, real clusters)."""

from __future__ import annotations

import json

import pytest

pytest.importorskip("distributed", reason="needs the dask extra (make test installs it)")

from benchmarks import batch  # noqa: E402

pytestmark = pytest.mark.slow


def test_the_batch_benchmark_runs_every_part(tmp_path, monkeypatch):
    monkeypatch.setattr(batch, "RESULTS", tmp_path)
    monkeypatch.setitem(batch.QUICK, "memory_sizes", [])
    monkeypatch.setitem(batch.QUICK, "recordings", 4)
    monkeypatch.setitem(batch.QUICK, "minutes", (0.05, 0.1))
    assert batch.main(["--quick"]) == 0
    data = json.loads((tmp_path / "batch_quick.json").read_text())
    tp = data["throughput"]
    labels = [r["backend"] for r in tp["rows"]]
    assert labels[0] == "local, 1 worker" and "local, 2 workers" in labels
    assert any(label.startswith("Dask LocalCluster") for label in labels)
    assert tp["solver_backend"] in ("placo", "batched")
    assert all(r["frames_per_s"] > 0 and r["worker_peak_rss_mb"] > 50 for r in tp["rows"])
    res = data["resume"]
    assert 0 < res["interrupted_with_frames"] <= res["frames"] == tp["frames"]
    assert f"{res['of']} recordings: " in res["rerun_summary"] and "skipped" in res["rerun_summary"]
    text = (tmp_path / "batch_quick.md").read_text()
    assert "## Resume after an interrupt at 50 %" in text and "share of the frames left" in text
