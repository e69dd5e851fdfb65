"""A recording solved in blocks (streamed in, solved warm across blocks, appended out) gives the
numbers of the whole-recording solve; files the streaming reader cannot judge get the full
reader's error."""

from __future__ import annotations

import numpy as np
import pytest

from coupled_ik.cli import main
from coupled_ik.errors import RecordingError
from coupled_ik.io.recordings import read_recording, read_table, write_table
from coupled_ik.pipeline import blocks, many


@pytest.fixture(scope="module")
def recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("blocks")
    path = folder / "r.csv"
    args = ["simulate", "-o", str(path), "--motion", "free", "--duration", "30", "--seed", "8"]
    assert main(args) == 0
    rec = read_table(path)
    cols = {k: rec[k].copy() for k in rec.names}
    cols["index_f_joint"][[700, 1399, 1400]] = np.nan  # invalid frames, at a block's edge too
    write_table(path, cols)
    write_table(folder / "r.parquet", cols)
    return folder


@pytest.mark.parametrize("name", ["r.csv", "r.parquet"])
def test_blocks_give_the_whole_recordings_numbers(recording, tmp_path, name):
    pipeline = many.pipeline_for(many.solve_args())
    src = recording / name
    whole, _ = pipeline.solve_recording(read_recording(src))
    out = tmp_path / ("o" + src.suffix)
    seen = []
    frames, valid = blocks.solve_file_in_blocks(pipeline, src, out, block=700, report=seen.append)
    assert (frames, valid) == (3001, 2998)
    if src.suffix == ".parquet":
        assert len(seen) == 5  # 700-frame blocks
        import pyarrow.parquet as pq

        assert pq.ParquetFile(out).metadata.num_row_groups == 5
    else:
        assert len(seen) >= 2 and sum(seen) == 3001
    got = read_table(out)
    assert list(got.names) == list(whole)
    for k, v in whole.items():
        np.testing.assert_allclose(got[k], v, atol=1e-9, rtol=0, err_msg=k)


def test_a_bad_file_gets_the_full_readers_message(recording, tmp_path):
    lines = (recording / "r.csv").read_text().splitlines()
    lines[2000] = lines[2000].replace(lines[2000].split(",")[0], "1.0", 1)  # time goes back
    bad = tmp_path / "bad.csv"
    bad.write_text("\n".join(lines) + "\n")
    pipeline = many.pipeline_for(many.solve_args())
    with pytest.raises(RecordingError, match="bad.csv, line 2001") as info:
        blocks.solve_file_in_blocks(pipeline, bad, tmp_path / "o.csv", block=500)
    assert "time" in str(info.value)
    assert not (tmp_path / "o.csv").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["bad.csv"]  # no temporary file left


def test_a_parquet_chunk_reads_from_its_own_row_group(recording, tmp_path):
    """A chunk of a Parquet recording starts reading at the row group of the row before it
    (parts._rows): its rows are the recording's rows, and a bad time in a later row group is
    caught by the chunk that reads it."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from coupled_ik.pipeline import parts

    table = pq.read_table(recording / "r.parquet")
    src = tmp_path / "groups.parquet"
    pq.write_table(table, src, row_group_size=600)  # 3001 rows: six groups
    assert pq.ParquetFile(src).metadata.num_row_groups == 6
    whole = read_recording(src)
    got = list(parts._rows(src, 1900, 2700))  # starts in group 3 (row 1899), ends in group 4
    assert sum(len(r) for r in got) == 800
    np.testing.assert_array_equal(np.concatenate([r.time for r in got]), whole.time[1900:2700])
    for name in whole.columns:
        np.testing.assert_array_equal(
            np.concatenate([r.columns[name] for r in got]), whole.columns[name][1900:2700]
        )
    t = whole.time.copy()
    t[1500] = t[1498]  # time goes back inside group 2
    bad = tmp_path / "bad.parquet"
    pq.write_table(table.set_column(0, "time", pa.array(t)), bad, row_group_size=600)
    assert table.column_names[0] == "time"
    with pytest.raises(RecordingError):
        list(parts._rows(bad, 1200, 1800))
    assert sum(len(r) for r in parts._rows(bad, 1900, 2700)) == 800  # a chunk past it reads on
