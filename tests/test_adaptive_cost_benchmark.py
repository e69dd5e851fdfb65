"""benchmarks/adaptive_cost.py at its --quick size: both backends on the long recording, the
cells and the command, the report written with both cost columns and the verdicts."""

from __future__ import annotations

import json

import pytest

from benchmarks import adaptive_cost

pytestmark = pytest.mark.slow


def test_quick_run_writes_both_backends_costs(tmp_path):
    out = tmp_path / "cost"
    assert adaptive_cost.main(["--quick", "--out", str(out)]) == 0
    data = json.loads(out.with_suffix(".json").read_text())
    long = data["long"]["variants"]
    for name in ("defaults", "adaptive", "adaptive_all", "adaptive_300"):
        for backend in adaptive_cost.BACKENDS:
            r = long[f"{name}/{backend}"]
            assert r["ms_per_frame"] > 0 and r["all"] > 0
    assert long["defaults/placo"]["x_placo_defaults"] == 1.0
    assert long["defaults/batched"]["x_own_defaults"] == 1.0
    # the batched backend gives the PlaCo backend's answers and learns the same sigmas
    assert long["adaptive/batched"]["sigma_rel_diff"] < 1e-9
    assert len(data["cells"]) == len(adaptive_cost.QUICK_MOTIONS)
    for cell in data["cells"]:
        assert cell["adaptive/batched"]["max_diff_deg"] < 1e-6
        assert cell["adaptive/batched"]["passes"] >= 2
    assert set(data["command"]["seconds"]) == {
        f"{n}/{b}" for n in ("defaults", "adaptive") for b in adaptive_cost.BACKENDS
    }
    report = out.with_suffix(".md").read_text()
    assert "x PlaCo defaults" in report and "x own backend's defaults" in report
    assert report.count(" met |") == len(data["cells"])
    assert "## The command" in report
