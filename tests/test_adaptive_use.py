"""The adaptive estimates where they are used (coupled_ik.ik.adaptive_use): the learning solves
on the pipeline's backend, and what solved an output, in its summary, its Parquet metadata and
a CSV output's sidecar; the real PlaCo solver and the real batched kernel."""

from __future__ import annotations

import json
import math

import pyarrow.parquet as pq
import pytest

from coupled_ik.cli.app import main
from coupled_ik.errors import CoupledIKError, RecordingError
from coupled_ik.ik import CoupledSolver
from coupled_ik.ik import adaptive as ad
from coupled_ik.ik import adaptive_use as au
from coupled_ik.ik.batched import BatchedSolver
from coupled_ik.io.recordings import read_recording
from coupled_ik.io.table_write import write_table
from coupled_ik.models.glove import GloveModel
from coupled_ik.models.hand import HandModel
from coupled_ik.pipeline.batch import Pipeline


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    """A 3 s decoupled recording with 1 deg sensor noise (300 frames: every frame learned)."""
    path = tmp_path_factory.mktemp("rec") / "free.csv"
    assert (
        main(["simulate", "-o", str(path), "--motion", "free", "--duration", "3"]
             + ["--noise-deg", "1", "--seed", "4"])
        == 0
    )  # fmt: skip
    return path


def _close(a: float | None, b: float | None) -> bool:
    if a is None or b is None:
        return a is b
    return math.isclose(a, b, rel_tol=1e-9, abs_tol=1e-12)


def _same_values(a, b) -> bool:
    """Two records' numbers (nested dicts) equal to 1e-9 relative, their other values equal."""
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(_same_values(a[k], b[k]) for k in a)
    if isinstance(a, float) or isinstance(b, float):
        return _close(a, b)
    return a == b


def test_learning_runs_on_the_backends_solver_with_the_same_answer(recording, monkeypatch):
    hand = HandModel.default("right")
    glove = GloveModel.default(side="right")
    rec = read_recording(recording)
    calls = []
    solve = BatchedSolver.solve_trajectory

    def counted(self, *args, **kwargs):
        calls.append(type(self).__name__)
        return solve(self, *args, **kwargs)

    monkeypatch.setattr(BatchedSolver, "solve_trajectory", counted)
    fits = {}
    for backend in ("placo", "batched"):
        calls.clear()
        pipeline = Pipeline(hand, glove, CoupledSolver(hand), backend=backend)
        fits[backend] = au.fit_pipeline(pipeline, rec, ("noise", "coupling"))
        fit = fits[backend]
        assert fit.learned == ("noise", "coupling") and fit.frames == len(rec)
        assert len(calls) == (fit.solves if backend == "batched" else 0)
        # the solver the learned pipeline solves with is the backend's too
        assert type(fit.pipeline.batch_solver) is (
            BatchedSolver if backend == "batched" else CoupledSolver
        )
    a, b = (fits[k].pipeline.solver.estimator for k in ("placo", "batched"))
    assert fits["placo"].solves == fits["batched"].solves
    assert _same_values(ad.sigmas_of(a), ad.sigmas_of(b))
    assert _same_values(a.coupling.ratios(), b.coupling.ratios())
    assert a != ad.Estimator()  # something was learned


def test_like_keeps_the_solvers_settings():
    hand = HandModel.default("right")
    batched = BatchedSolver(hand, kernel="numpy", chunk_frames=50, max_iterations=7)
    est = ad.Estimator(sigma_position_mm=2.5)
    copy = au.like(batched, est)
    assert type(copy) is BatchedSolver and copy.estimator == est
    assert (copy.kernel, copy.chunk_frames, copy.max_iterations) == ("numpy", 50, 7)
    placo = au.like(CoupledSolver(hand, tolerance=1e-4, reach_tolerance_mm=2.0), est)
    assert type(placo) is CoupledSolver and placo.tolerance == 1e-4
    assert placo.reach_tolerance == pytest.approx(2e-3)


def _solve(recording, out, *options):
    args = ["solve", str(recording), "-o", str(out), "--no-progress", "-j", "1", *options]
    return main(args)


def test_solve_auto_on_each_backend_says_what_it_learned_in_the_output(recording, tmp_path, capsys):
    records, texts = {}, {}
    for backend in ("placo", "batched"):
        out = tmp_path / f"{backend}.parquet"
        capsys.readouterr()
        assert (
            _solve(recording, out, "--backend", backend, "--noise", "auto", "--coupling", "auto")
            == 0
        )
        texts[backend] = capsys.readouterr().out
        meta = pq.read_schema(out).metadata
        records[backend] = json.loads(meta[au.ESTIMATOR_KEY.encode()])
        assert records[backend] == au.read_used(out)
        assert not au.sidecar_path(out).exists()  # Parquet carries it inside
    for backend, record in records.items():
        assert record["backend"] == backend and record["solver"] == "coupled"
        assert record["noise"]["learned"] and record["coupling"]["learned"]
        assert not record["temporal_prior"]["learned"]
        assert record["learned_from"] == {"frames": 301, "solves": record["learned_from"]["solves"]}
        assert "learned from the recording: noise: fingertip position" in texts[backend]
        assert "(from 301 frames, " in texts[backend]
        assert "given: temporal prior " in texts[backend]
        assert "the same values, fixed: --noise " in texts[backend]
    a, b = records["placo"], records["batched"]
    a.pop("backend"), b.pop("backend")
    assert _same_values(a, b)
    # what the summary prints is the record's values, with their units
    noise = a["noise"]
    assert f"fingertip position {noise['sigma_position_mm']:.2f} mm" in texts["placo"]


def test_fixed_values_are_recorded_as_given_and_csv_gets_a_sidecar_only_when_learned(
    recording, tmp_path, capsys
):
    out = tmp_path / "fixed.parquet"
    assert _solve(recording, out, "--noise", "1.5,3", "--coupling", "8") == 0
    text = capsys.readouterr().out
    record = au.read_used(out)
    assert "learned" not in text and "given: noise: fingertip position 1.50 mm" in text
    assert "learned_from" not in record and not record["noise"]["learned"]
    assert (record["noise"]["sigma_position_mm"], record["noise"]["sigma_orientation_deg"]) == (
        1.5,
        3.0,
    )
    assert {v["sigma_deg"] for v in record["coupling"]["fingers"].values()} == {8.0}
    csv = tmp_path / "learned.csv"
    assert _solve(recording, csv, "--coupling", "auto") == 0
    side = au.sidecar_path(csv)
    assert side.name == "learned.csv.estimator.json"
    record = json.loads(side.read_text())
    assert record["coupling"]["learned"] and not record["noise"]["learned"]
    assert au.read_used(csv) == record
    # a solve that learns nothing leaves no sidecar of an earlier run beside the CSV
    assert _solve(recording, csv, "--noise", "1.5,3") == 0
    assert not side.exists() and au.read_used(csv) is None


def test_solvers_without_an_estimator_record_their_name(recording, tmp_path, capsys):
    out = tmp_path / "dls.parquet"
    assert _solve(recording, out, "--solver", "dls") == 0
    assert au.read_used(out) == {"format": 1, "solver": "dls"}
    assert "solver: dls\n" in capsys.readouterr().out


def test_csv_has_no_place_for_metadata(tmp_path):
    with pytest.raises(RecordingError, match="no place for key-value metadata"):
        write_table(tmp_path / "a.csv", {"time": [0.0]}, metadata={"k": "v"})
    path = write_table(tmp_path / "a.parquet", {"time": [0.0]}, metadata={"k": "v"})
    assert pq.read_schema(path).metadata[b"k"] == b"v"
    assert not list(tmp_path.glob("*.csv"))


def test_fit_refuses_other_solvers(recording):
    hand = HandModel.default("right")
    from coupled_ik.ik import DLSSolver

    pipeline = Pipeline(hand, GloveModel.default(side="right"), DLSSolver(hand))
    with pytest.raises(CoupledIKError, match="only the coupled solver learns it"):
        au.fit_pipeline(pipeline, read_recording(recording), ("noise",))


def test_a_batch_records_what_solves_in_the_manifest_and_the_parquet_output(recording, tmp_path):
    from coupled_ik.pipeline import manifest, many

    out = tmp_path / "out"
    table = many.solve_many(
        [recording], out, jobs=1, format="parquet", options=["--noise", "1.5,3"], progress=False
    )
    assert table["status"] == ["solved"]
    solved = out / "free_solved.parquet"
    record = manifest.read_manifest(solved)["settings"]["estimator"]
    assert record["solver"] == "coupled" and record["noise"]["sigma_position_mm"] == 1.5
    assert not record["noise"]["learned"] and record["temporal_prior"]["follows_rate"]
    in_file = au.read_used(solved)  # at the recording's rate; the manifest's at the default
    assert in_file["noise"] == record["noise"] and in_file["coupling"] == record["coupling"]
    assert in_file["backend"] == record["backend"]
    assert in_file["temporal_prior"]["frame_rate_hz"] == pytest.approx(100.0)
    # the record is part of what decides the output: the same settings skip it
    again = many.solve_many(
        [recording], out, format="parquet", options=["--noise", "1.5,3"], progress=False
    )
    assert again["status"] == ["skipped"]


def test_the_parts_of_a_long_recording_join_with_the_record(tmp_path):
    from coupled_ik.pipeline import parts

    meta = {au.ESTIMATOR_KEY: json.dumps({"format": 1, "solver": "coupled"})}
    pieces = [tmp_path / f".part{k}.parquet" for k in range(2)]
    for k, piece in enumerate(pieces):
        write_table(piece, {"time": [float(k)]}, metadata=meta)
    parts.join(tmp_path / "whole.parquet", pieces)
    assert au.read_used(tmp_path / "whole.parquet") == {"format": 1, "solver": "coupled"}


def _solver_args(*words):
    import argparse

    from coupled_ik.cli import common

    p = argparse.ArgumentParser()
    common.add_solver_arguments(p)
    return p.parse_args(list(words))


def test_every_learned_value_can_be_given_as_a_number():
    args = _solver_args(
        "--noise", "1.2,2.5,inf,40", "--coupling", "5,inf,7,8",
        "--coupling-ratio", "0.6", "0.7", "0.8", "0.9",
    )  # fmt: skip
    est = ad.Estimator.from_args(args)
    assert (est.sigma_position_mm, est.sigma_orientation_deg) == (1.2, 2.5)
    assert (est.sigma_yaw_deg, est.sigma_roll_deg) == (math.inf, 40.0)
    assert est.coupling.sigmas() == {"index": 5.0, "middle": math.inf, "ring": 7.0, "little": 8.0}
    assert est.coupling.ratios() == {"index": 0.6, "middle": 0.7, "ring": 0.8, "little": 0.9}
    for words, says in [
        (("--noise", "1,2,3"), "--noise: expected auto or MM,DEG"),
        (("--noise", "inf,2"), "--noise: expected"),
        (("--coupling", "5,6"), "--coupling: expected auto, a spread"),
        (("--coupling", "inf"), "--coupling: expected"),
        (("--coupling", "5,6,7,-1"), "--coupling: expected"),
    ]:
        with pytest.raises(CoupledIKError, match=says):
            ad.Estimator.from_args(_solver_args(*words))


def test_learned_values_read_back_and_fixed_with_the_printed_options(recording):
    """What solve prints as the options that fix the learned values gives that estimator
    back (to the 4 significant digits printed)."""
    from coupled_ik.pipeline.summary import options_text

    hand = HandModel.default("right")
    pipeline = Pipeline(hand, GloveModel.default(side="right"), CoupledSolver(hand))
    fit = au.fit_pipeline(pipeline, read_recording(recording), ("noise", "coupling"))
    learned = au.estimator_record(fit.pipeline.solver.estimator, fit.learned)
    words = options_text(learned, fit.learned).split()
    fixed = au.estimator_record(ad.Estimator.from_args(_solver_args(*words)))
    for group in ("noise", "coupling"):
        learned[group].pop("learned"), fixed[group].pop("learned")

    def close(a, b):
        if isinstance(a, dict):
            return all(close(a[k], b[k]) for k in a)
        if isinstance(a, float):
            return b is not None and math.isclose(a, b, rel_tol=1e-3)
        return a == b

    assert close(learned, fixed) and close(fixed, learned)


def test_alignment_tracking_records_the_backend_that_ran_it(recording, tmp_path):
    out = tmp_path / "tracked.parquet"
    assert _solve(recording, out, "--track-alignment") == 0  # auto: PlaCo, frame by frame
    record = au.read_used(out)
    assert record["backend"] == "placo" and record["solver"] == "coupled"
    assert _solve(recording, out) == 0
    assert au.read_used(out)["backend"] == "batched"  # auto, without tracking


def test_a_sidecar_that_cannot_be_written_is_refused_before_the_table(recording, tmp_path):
    """A folder where the CSV output's sidecar goes: a RecordingError naming the sidecar, exit
    code 2, and neither file written (both are written, or neither)."""
    csv = tmp_path / "o.csv"
    au.sidecar_path(csv).mkdir()
    assert _solve(recording, csv, "--coupling", "auto") == 2
    assert not csv.exists()


def test_a_corrupt_record_is_an_error_naming_its_file(tmp_path):
    csv = tmp_path / "o.csv"
    write_table(csv, {"time": [0.0, 0.01]})
    au.sidecar_path(csv).write_text("{not json")
    with pytest.raises(RecordingError, match=r"o\.csv\.estimator\.json.*not JSON"):
        au.read_used(csv)
