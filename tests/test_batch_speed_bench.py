"""benchmarks/batch_speed.py --quick at smoke size: every part runs (agreement, start-up, the
command end to end on both backends, the solve alone, the profile) and the report is written."""

from __future__ import annotations

import functools
import json

import pytest

from benchmarks import batch_speed

SMOKE_SESSION = {
    "grasps": 1,
    "pinch_rounds": 1,
    "spreads": 1,
    "free_s": 1.0,
    "step": 20,
    "noise": (0.5,),
}


@pytest.fixture(scope="module")
def smoke_run(tmp_path_factory):
    pytest.importorskip("numba", reason="numba: pip install -e '.[test]' (the fast extra)")
    out = tmp_path_factory.mktemp("batch_speed")
    mp = pytest.MonkeyPatch()
    mp.setitem(batch_speed.SIZES, "quick", {**batch_speed.SIZES["quick"], **SMOKE_SESSION})
    small = {"e2e_frames": 2500, "repeats": 1, "lengths": (500,), "placo_max": 500}
    mp.setattr(batch_speed, "QUICK", small)
    mp.setattr(batch_speed, "BEST_OF", 1)
    mp.setattr(batch_speed, "startup", functools.partial(batch_speed.startup, rounds=1))
    try:
        assert batch_speed.main(["--quick", "--out", str(out)]) == 0
    finally:
        mp.undo()
    return out


def test_quick_run_writes_the_agreement_the_timings_and_the_report(smoke_run):
    result = json.loads((smoke_run / "batched_quick.json").read_text())
    rows = result["agreement"]
    assert {(r["noise_deg"], r["mode"]) for r in rows} == {(0.5, "warm"), (0.5, "cold")}
    for r in rows:  # the batched backend's answers are PlaCo's on the converged frames
        assert r["converged_both"] > 0 and r["within"], r
    e2e = {(r["backend"], r["jobs"]): r for r in result["end_to_end"] if "backend" in r}
    assert set(e2e) == {(b, j) for b in ("placo", "batched") for j in (1, 2)}
    assert all(r["frames"] == 2500 and r["fps"] > 0 for r in e2e.values())
    p50, p99, _ = result["end_to_end"][-1]["agreement_placo_j1_batched_j2_deg"]
    assert p99 <= batch_speed.P99_DEG
    alone = result["solve_alone"][0]
    assert alone["frames"] == 500 and alone["analytic_batch"] > alone["batched_numba"] > 0
    assert 0 < result["startup"]["imports_s"] < result["startup"]["kernel_ready_s"]
    assert "run_chunks" in result["profile"]
    report = (smoke_run / "batched_quick.md").read_text()
    assert "## 1. Agreement with PlaCo" in report and "kernel made ready" in report
    assert (smoke_run / "batched_quick.png").stat().st_size > 0
