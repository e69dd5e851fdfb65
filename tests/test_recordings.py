"""Tests of coupled_ik.io: recordings, tables (schema, errors with line/column, NaN policy),
atomic writes."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from coupled_ik.errors import RecordingError, UnknownNameError
from coupled_ik.io import atomic, table_read, table_write
from coupled_ik.io.recordings import (
    Recording,
    atomic_open,
    raw_column,
    read_recording,
    read_table,
    true_column,
    write_table,
)
from coupled_ik.naming import GLOVE_JOINT_NAMES, HAND_JOINT_NAMES


def write_text(path: Path, text: str) -> Path:
    path.write_text(text, encoding="utf-8")
    return path


def leftovers(directory: Path) -> list[str]:
    """Temporary files left in a directory by a failed write."""
    return sorted(p.name for p in directory.iterdir() if p.name.endswith(".tmp"))


def sample_columns(n: int = 50, seed: int = 0) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    cols: dict[str, np.ndarray] = {"time": np.arange(n) * 0.01}
    for j in GLOVE_JOINT_NAMES[:8]:
        cols[j] = rng.uniform(-1.0, 1.5, n)
    cols[raw_column("index_f_joint")] = rng.integers(0, 4096, n)
    cols[true_column("index_middle_joint")] = rng.uniform(0.0, 2.0, n)
    cols["valid"] = np.ones(n, dtype=int)
    return cols


# --- reading good files -----------------------------------------------------------------------


def test_read_minimal_csv(tmp_path):
    path = write_text(tmp_path / "r.csv", "time,index_bend_joint\n0.0,0.1\n0.01,0.2\n")
    rec = read_recording(path)
    assert len(rec) == 2
    np.testing.assert_array_equal(rec.time, [0.0, 0.01])
    np.testing.assert_array_equal(rec["index_bend_joint"], [0.1, 0.2])
    assert rec.glove_joint_names == ("index_bend_joint",)
    assert rec.raw_names == ()
    assert rec.path == path


def test_helpers_and_canonical_order(tmp_path):
    path = write_text(
        tmp_path / "r.csv",
        "index_f_joint,time,raw_thumb_t_joint,thumb_rotate_joint,true_index_distal_joint,valid\n"
        "1,0,100,2,0.5,1\n3,1,101,4,0.6,0\n",
    )
    rec = read_recording(path)
    assert rec.names == (
        "time",
        "index_f_joint",
        "raw_thumb_t_joint",
        "thumb_rotate_joint",
        "true_index_distal_joint",
        "valid",
    )
    assert rec.glove_joint_names == ("thumb_rotate_joint", "index_f_joint")
    assert rec.raw_names == ("raw_thumb_t_joint",)
    assert rec.raw_joint_names == ("thumb_t_joint",)
    assert rec.true_names == ("index_distal_joint",)
    m = rec.as_matrix(["thumb_rotate_joint", "index_f_joint"])
    np.testing.assert_array_equal(m, [[2, 1], [4, 3]])
    assert rec.duration == 1.0
    with pytest.raises(UnknownNameError, match="index_f_joint"):
        rec.as_matrix(["nope"])


def test_nan_and_empty_cells_are_kept_as_nan(tmp_path):
    path = write_text(
        tmp_path / "r.csv",
        "time,index_bend_joint,index_f_joint\n0,,1\n1,nan,2\n2,NaN,\n3,0.5,NA\n",
    )
    rec = read_recording(path)
    np.testing.assert_array_equal(np.isnan(rec["index_bend_joint"]), [True, True, True, False])
    np.testing.assert_array_equal(np.isnan(rec["index_f_joint"]), [False, False, True, True])
    np.testing.assert_array_equal(rec.finite_mask(), [False, False, False, False])
    np.testing.assert_array_equal(rec.finite_mask(["index_f_joint"]), [True, True, False, False])


def test_bom_crlf_spaces_quotes_and_blank_lines(tmp_path):
    path = tmp_path / "r.csv"
    path.write_bytes(b'\xef\xbb\xbf"time", index_bend_joint \r\n0, 1.5\r\n\r\n1,"2"\r\n')
    rec = read_recording(path)
    np.testing.assert_array_equal(rec.time, [0, 1])
    np.testing.assert_array_equal(rec["index_bend_joint"], [1.5, 2.0])


def test_allow_extra(tmp_path):
    path = write_text(tmp_path / "r.csv", "time,index_bend_joint,note\n0,1,7\n")
    with pytest.raises(RecordingError, match="unknown column"):
        read_recording(path)
    assert read_recording(path, allow_extra=True)["note"][0] == 7
    assert read_recording(path, allow_extra=["note"])["note"][0] == 7
    with pytest.raises(RecordingError, match="unknown column"):
        read_recording(path, allow_extra=["other"])


def test_read_table_accepts_any_numeric_names(tmp_path):
    cols = {"time": [0.0, 1.0], **{j: [0.1, 0.2] for j in HAND_JOINT_NAMES}, "converged": [1, 0]}
    write_table(tmp_path / "out.csv", cols)
    table = read_table(tmp_path / "out.csv")
    assert table.names == tuple(cols)
    with pytest.raises(RecordingError, match="hand joint"):
        read_recording(tmp_path / "out.csv")


# --- round trips -------------------------------------------------------------------------------


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
def test_round_trip_is_exact(tmp_path, suffix):
    cols = sample_columns(200)
    cols["index_bend_joint"][[3, 17]] = np.nan
    cols["thumb_rotate_joint"][5] = 1e-300
    cols["thumb_split_joint"][6] = 1 / 3
    path = write_table(tmp_path / f"r{suffix}", cols)
    rec = read_recording(path)
    assert rec.names == tuple(cols)
    for name, values in cols.items():
        np.testing.assert_array_equal(rec[name], np.asarray(values, dtype=float))


def test_csv_integers_written_as_integers(tmp_path):
    path = write_table(tmp_path / "r.csv", {"time": [0.0, 0.5], "valid": np.array([True, False])})
    assert path.read_text().splitlines() == ["time,valid", "0,1", "0.5,0"]


def test_precision_option(tmp_path):
    x = np.array([0.0, 1 / 3, 2 / 3])
    path = write_table(tmp_path / "r.csv", {"time": x, "iterations": [1, 2, 3]}, precision=4)
    assert path.read_text().splitlines()[1:] == ["0,1", "0.3333,2", "0.6667,3"]
    path = write_table(tmp_path / "r17.csv", {"time": x}, precision=17)
    np.testing.assert_array_equal(read_table(path).time, x)
    with pytest.raises(RecordingError, match="precision"):
        write_table(tmp_path / "bad.csv", {"time": x}, precision=40)


def test_many_chunks_round_trip(tmp_path, monkeypatch):
    monkeypatch.setattr(table_write, "_CSV_CHUNK_ROWS", 7)
    cols = sample_columns(50)
    for precision in (None, 17):
        path = write_table(tmp_path / f"r{precision}.csv", cols, precision=precision)
        rec = read_recording(path)
        for name, values in cols.items():
            np.testing.assert_array_equal(rec[name], np.asarray(values, dtype=float))


def test_read_of_a_large_csv(tmp_path):
    """100 000 rows x 25 columns read back exactly (the read's speed is part of
    benchmarks/speed.py's end-to-end `coupled-ik solve` on 100 000 frames)."""
    n = 100_000
    rng = np.random.default_rng(1)
    cols = {"time": np.arange(n) / 100.0}
    for j in GLOVE_JOINT_NAMES:
        cols[j] = rng.normal(size=n)
    cols["valid"] = np.ones(n, dtype=int)
    cols[raw_column("index_f_joint")] = rng.integers(0, 4096, n)
    cols[raw_column("index_t_joint")] = rng.integers(0, 4096, n)
    assert len(cols) == 25
    path = write_table(tmp_path / "big.csv", cols)
    rec = read_recording(path)
    assert len(rec) == n
    np.testing.assert_array_equal(rec["middle_f_joint"], cols["middle_f_joint"])


# --- bad input -----------------------------------------------------------------------------------


def expect_error(path, *, line=None, column=None, match=None, **kwargs):
    with pytest.raises(RecordingError, match=match) as info:
        read_recording(path, **kwargs)
    err = info.value
    assert err.path == str(path)
    assert str(path) in str(err)
    assert err.line == line, str(err)
    assert err.column == column, str(err)
    return err


def test_missing_file(tmp_path):
    expect_error(tmp_path / "nope.csv", match="not found")


def test_directory_and_unknown_extension(tmp_path):
    (tmp_path / "d.csv").mkdir()
    expect_error(tmp_path / "d.csv", match="directory")
    write_text(tmp_path / "r.txt", "time,index_bend_joint\n0,1\n")
    expect_error(tmp_path / "r.txt", match=r"\.csv or \.parquet")


def test_unreadable_file(tmp_path, monkeypatch):
    path = write_text(tmp_path / "r.csv", "time,index_bend_joint\n0,1\n")

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    # the module's own name 'open' shadows the builtin (chmod does not stop root)
    monkeypatch.setattr(table_read, "open", denied, raising=False)
    expect_error(path, match="permission denied")


def test_empty_file(tmp_path):
    expect_error(write_text(tmp_path / "r.csv", ""), match="empty file")


def test_no_header(tmp_path):
    expect_error(write_text(tmp_path / "r.csv", "0,1,2\n1,2,3\n"), line=1, match="no header")
    expect_error(write_text(tmp_path / "r2.csv", "\n0,1\n"), line=1, match="no header")


def test_header_only(tmp_path):
    expect_error(
        write_text(tmp_path / "r.csv", "time,index_bend_joint\n"), line=2, match="no data rows"
    )


def test_missing_time_column(tmp_path):
    err = expect_error(
        write_text(tmp_path / "r.csv", "t,index_bend_joint\n0,1\n"), line=1, match="'time'"
    )
    assert "t, index_bend_joint" in str(err)


def test_unknown_column_lists_valid_names(tmp_path):
    err = expect_error(
        write_text(tmp_path / "r.csv", "time,index_bend_joint,index_bent_joint\n0,1,2\n"),
        line=1,
        column="index_bent_joint",
        match="unknown column",
    )
    assert "index_bend_joint" in str(err) and "raw_<glove joint>" in str(err)
    assert "true_<hand joint>" in str(err)


@pytest.mark.parametrize(
    "header, column, match, listed",
    [
        ("time,raw_index_x_joint", "raw_index_x_joint", "not a glove joint", "thumb_rotate_joint"),
        (
            "time,index_f_joint,true_index_f_joint",
            "true_index_f_joint",
            "not a hand joint",
            "index_middle_joint",
        ),
        ("time,index_f_joint,index_middle_joint", "index_middle_joint", "true_index_middle", None),
        ("time,index_f_joint,index_f_joint", "index_f_joint", "duplicate column", None),
    ],
)
def test_bad_header_names_the_column(tmp_path, header, column, match, listed):
    """Unknown raw or ground-truth joints (the valid names listed), a hand joint without its
    true_ prefix (the hint given), a duplicate column."""
    values = ",".join(str(k) for k in range(header.count(",") + 1))
    path = write_text(tmp_path / "r.csv", f"{header}\n{values}\n")
    err = expect_error(path, line=1, column=column, match=match)
    assert listed is None or listed in str(err)


def test_no_glove_or_raw_columns(tmp_path):
    expect_error(
        write_text(tmp_path / "r.csv", "time,valid\n0,1\n"), line=1, match="no glove joint"
    )


def test_non_numeric_value_names_line_and_column(tmp_path):
    text = "time,index_bend_joint,index_f_joint\n" + "".join(
        f"{i * 0.01},{i},{'abc' if i == 40 else i}\n" for i in range(100)
    )
    err = expect_error(
        write_text(tmp_path / "r.csv", text), line=42, column="index_f_joint", match="'abc'"
    )
    assert "not a number" in str(err)


def test_non_numeric_after_blank_line_counts_physical_lines(tmp_path):
    path = write_text(tmp_path / "r.csv", "time,index_bend_joint\n0,1\n\n1,x1\n")
    expect_error(path, line=4, column="index_bend_joint")


def test_ragged_rows(tmp_path):
    path = write_text(tmp_path / "r.csv", "time,index_bend_joint\n0,1\n1,2,3\n")
    expect_error(path, line=3, match="ragged row: 3 field")
    path = write_text(tmp_path / "r2.csv", "time,index_bend_joint\n0,1\n1,2\n2\n")
    expect_error(path, line=4, match="ragged row: 1 field")


def test_non_monotonic_time(tmp_path):
    path = write_text(tmp_path / "r.csv", "time,index_bend_joint\n0,1\n0.1,1\n0.3,1\n0.2,1\n")
    expect_error(path, line=5, column="time", match="strictly increasing")
    path = write_text(tmp_path / "r2.csv", "time,index_bend_joint\n0,1\n0,1\n")
    expect_error(path, line=3, column="time", match="strictly increasing")


def test_non_finite_time(tmp_path):
    path = write_text(tmp_path / "r.csv", "time,index_bend_joint\n0,1\n\n,1\n2,1\n")
    expect_error(path, line=4, column="time", match="finite")
    path = write_text(tmp_path / "r2.csv", "time,index_bend_joint\n0,1\ninf,1\n")
    expect_error(path, line=3, column="time", match="finite")


def test_not_utf8(tmp_path):
    path = tmp_path / "r.csv"
    path.write_bytes(b"time,index_bend_joint\n0,\xff\xfe\n")
    with pytest.raises(RecordingError, match="UTF-8"):
        read_recording(path)


def test_parquet_errors(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = tmp_path / "r.parquet"
    pq.write_table(pa.table({"time": [0.0, 2.0, 1.0], "index_f_joint": [1.0, 2.0, 3.0]}), path)
    with pytest.raises(RecordingError, match="row 3") as info:
        read_recording(path)
    assert info.value.column == "time"
    pq.write_table(pa.table({"time": [0.0, 1.0], "index_f_joint": ["a", "b"]}), path)
    with pytest.raises(RecordingError, match="expected numbers") as info:
        read_recording(path)
    assert info.value.column == "index_f_joint"
    pq.write_table(pa.table({"time": [0.0, 1.0], "x": [1.0, 2.0]}), path)
    with pytest.raises(RecordingError, match="unknown column"):
        read_recording(path)
    pq.write_table(pa.table({"time": [0.0, 1.0], "index_f_joint": [1.0, None]}), path)
    assert np.isnan(read_recording(path)["index_f_joint"][1])
    path.write_text("not parquet")
    with pytest.raises(RecordingError, match="Parquet"):
        read_recording(path)


# --- writing: validation, atomicity, input protection --------------------------------------------


def test_write_refuses_to_overwrite_input(tmp_path):
    path = write_table(tmp_path / "in.csv", sample_columns(5))
    before = path.read_bytes()
    rec = read_recording(path)
    with pytest.raises(RecordingError, match="refusing to overwrite"):
        write_table(tmp_path / "sub" / ".." / "in.csv", rec.table(), inputs=[rec.path])
    assert path.read_bytes() == before


def test_write_validation(tmp_path):
    with pytest.raises(RecordingError, match="no columns"):
        write_table(tmp_path / "a.csv", {})
    with pytest.raises(RecordingError, match="3 values") as info:
        write_table(tmp_path / "a.csv", {"time": [0, 1], "x": [1, 2, 3]})
    assert info.value.column == "x"
    with pytest.raises(RecordingError, match="comma"):
        write_table(tmp_path / "a.csv", {"a,b": [1]})
    with pytest.raises(RecordingError, match="1-D"):
        write_table(tmp_path / "a.csv", {"time": np.zeros((2, 2))})
    with pytest.raises(RecordingError, match="does not exist"):
        write_table(tmp_path / "missing" / "a.csv", {"time": [0.0]})
    assert not (tmp_path / "a.csv").exists()
    assert leftovers(tmp_path) == []


def test_unconvertible_value_leaves_existing_output_untouched(tmp_path):
    path = write_table(tmp_path / "out.csv", {"time": [0.0, 1.0]})
    before = path.read_bytes()
    with pytest.raises(RecordingError, match="cannot convert") as info:
        write_table(path, {"time": [0.0, 1.0], "x": ["1.0", "oops"]})
    assert info.value.column == "x"
    assert path.read_bytes() == before
    assert leftovers(tmp_path) == []


@pytest.mark.parametrize("suffix", [".csv", ".parquet"])
@pytest.mark.parametrize("exc_type", [RuntimeError, KeyboardInterrupt])
def test_failure_midway_removes_temp_file(tmp_path, monkeypatch, suffix, exc_type):
    """A write that dies after part of the data was written leaves no file behind."""
    path = tmp_path / f"out{suffix}"
    written: list[int] = []
    real_chunk = table_write._write_csv_chunk
    real_parquet = table_write._write_parquet

    def failing_chunk(f, arrays, precision, rows=None):
        if written:
            raise exc_type("disk gone")
        real_chunk(f, arrays, precision, rows)
        f.flush()
        written.append(os.fstat(f.fileno()).st_size)

    def failing_parquet(f, arrays, metadata=None):
        real_parquet(f, arrays, metadata)
        f.flush()
        written.append(os.fstat(f.fileno()).st_size)
        raise exc_type("disk gone")

    monkeypatch.setattr(table_write, "_CSV_CHUNK_ROWS", 10)
    monkeypatch.setattr(table_write, "_write_csv_chunk", failing_chunk)
    monkeypatch.setattr(table_write, "_write_parquet", failing_parquet)
    with pytest.raises(exc_type, match="disk gone"):
        write_table(path, sample_columns(100))
    assert written and written[0] > 0  # something really was written before the failure
    assert not path.exists()
    assert leftovers(tmp_path) == []


def test_fsync_or_rename_failure_cleans_up(tmp_path, monkeypatch):
    path = write_table(tmp_path / "out.csv", {"time": [0.0]})
    before = path.read_bytes()

    def broken(*args):
        raise OSError(5, "Input/output error")

    monkeypatch.setattr(atomic.os, "fsync", broken)
    with pytest.raises(RecordingError, match="cannot write: Input/output error"):
        write_table(path, sample_columns(10))
    monkeypatch.undo()
    monkeypatch.setattr(atomic.os, "replace", broken)
    with pytest.raises(RecordingError, match="cannot write"):
        write_table(path, sample_columns(10))
    assert path.read_bytes() == before
    assert leftovers(tmp_path) == []


def test_atomic_open_keeps_mode_and_replaces(tmp_path):
    path = tmp_path / "f.txt"
    path.write_text("old")
    path.chmod(0o640)
    with atomic_open(path) as f:
        f.write("new")
        assert path.read_text() == "old"  # not visible until the block ends
    assert path.read_text() == "new"
    assert path.stat().st_mode & 0o777 == 0o640
    with pytest.raises(ValueError, match="boom"), atomic_open(path) as f:
        f.write("partial")
        raise ValueError("boom")
    assert path.read_text() == "new"
    assert leftovers(tmp_path) == []


def test_recording_validates_lengths():
    with pytest.raises(RecordingError, match="shape"):
        Recording(time=np.arange(3.0), columns={"index_f_joint": np.zeros(2)})
