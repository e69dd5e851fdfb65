"""The Python frame codec against the shared vectors, by fuzzing, and against the C emulator."""

from __future__ import annotations

import json
import random
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from coupled_ik.drivers.protocol import (
    DEFAULT_CHANNEL_MAP,
    MAX_CHANNELS,
    TEXT_MAX,
    FrameDecoder,
    crc16,
    encode_frame,
    frame_size,
    parse_info,
    rate_command,
)
from coupled_ik.errors import DeviceError

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"
VECTORS = json.loads((FIRMWARE / "tests" / "vectors.json").read_text())
CASES = VECTORS["decoder_cases"]


def decode(data: bytes, chunk: int) -> tuple[FrameDecoder, list]:
    dec = FrameDecoder()
    frames = []
    for i in range(0, len(data), chunk):
        frames += dec.feed(data[i : i + chunk])
    return dec, frames


def accounted(dec: FrameDecoder) -> int:
    s = dec.stats
    return s.frame_bytes + s.text_bytes + s.skipped_bytes + dec.pending


def test_crc_check_value():
    crc = VECTORS["crc"]
    assert crc["algorithm"] == "CRC-16/CCITT-FALSE"
    assert crc16(crc["ascii"].encode()) == crc["check"] == 0x29B1


def test_vectors_cover_the_faults():
    names = {c["name"] for c in CASES}
    assert len(CASES) >= 20
    for kind in ("crc_errors", "bad_length", "bad_version"):
        assert any(c["stats"][kind] for c in CASES), kind
    assert any(c["pending"] for c in CASES) and any(c["lines"] for c in CASES)
    assert {"truncated_then_good", "length_corrupted_swallows_next"} <= names


@pytest.mark.parametrize("chunk", [1, 2, 3, 7, 38, 1 << 20])
@pytest.mark.parametrize("case", CASES, ids=[c["name"] for c in CASES])
def test_decoder_matches_vectors(case, chunk):
    data = bytes.fromhex(case["hex"])
    dec, frames = decode(data, chunk)
    assert dec.stats.as_dict() == case["stats"]
    assert dec.pending == case["pending"]
    got = [
        {"version": f.version, "sequence": f.sequence, "timestamp_us": f.timestamp_us,
         "values": list(f.values)}
        for f in frames
    ]  # fmt: skip
    assert got == case["frames"]
    assert dec.pop_lines() == case["lines"]
    assert accounted(dec) == len(data)


@pytest.mark.parametrize(
    "case",
    [c for c in CASES if c["stats"]["frame_bytes"] == c["stats"]["bytes"]],
    ids=lambda c: c["name"],
)
def test_encoder_reproduces_clean_vectors(case):
    data = b"".join(
        encode_frame(f["sequence"], f["timestamp_us"], f["values"]) for f in case["frames"]
    )
    assert data.hex() == case["hex"]


def test_round_trip_random_frames():
    rng = random.Random(4)
    frames = []
    for _ in range(500):
        n = rng.randint(1, MAX_CHANNELS)
        frames.append(
            (
                rng.getrandbits(32),
                rng.getrandbits(64),
                tuple(rng.getrandbits(16) for _ in range(n)),
            )
        )
    data = b"".join(encode_frame(*f) for f in frames)
    assert len(data) == sum(frame_size(len(f[2])) for f in frames)
    dec, out = decode(data, 97)
    assert [(f.sequence, f.timestamp_us, f.values) for f in out] == frames
    assert dec.stats.bad_frames == 0 and dec.stats.skipped_bytes == 0 and dec.pending == 0


@pytest.mark.parametrize(
    "args",
    [
        (0, 0, []),
        (0, 0, [0] * 33),
        (-1, 0, [1]),
        (1 << 32, 0, [1]),
        (0, -1, [1]),
        (0, 1 << 64, [1]),
        (0, 0, [65536]),
        (0, 0, [-1]),
    ],
)
def test_encode_rejects_bad_fields(args):
    with pytest.raises(ValueError):
        encode_frame(*args)


@pytest.mark.parametrize("dense", [False, True])
def test_fuzz_random_bytes_never_crash(dense):
    rng = random.Random(11 + dense)
    if dense:  # many sync bytes and plausible headers
        alphabet = [0xA5, 0x5A, 0x01, 0x20, 0x0A, 0x0D, 0x41] + list(range(256))
        data = bytes(rng.choice(alphabet) for _ in range(100_000))
    else:
        data = rng.randbytes(100_000)
    dec, frames = decode(data, 61)
    assert dec.stats.bytes == len(data)
    assert accounted(dec) == len(data)
    assert len(frames) <= 2  # passing the CRC by chance is a 1 in 65536 event per header
    assert all(len(line) <= TEXT_MAX for line in dec.pop_lines())


def test_fuzz_corrupted_frames_all_counted():
    rng = random.Random(5)
    chunks, intact, corrupted_after_sync = [], [], 0
    for seq in range(3000):
        raw = bytearray(encode_frame(seq, rng.getrandbits(64), [rng.getrandbits(16)] * 10))
        if rng.random() < 0.2:
            at = rng.randrange(len(raw))
            raw[at] ^= rng.randint(1, 255)
            corrupted_after_sync += at >= 2
        else:
            intact.append(seq)
        chunks.append(bytes(raw))
    data = b"".join(chunks)
    dec, frames = decode(data, 53)
    # every intact frame found, in order, and nothing else: corruption never costs a neighbour
    assert [f.sequence for f in frames] == intact
    # every corrupted frame is rejected and, unless its sync bytes were hit, counted as bad
    assert dec.stats.bad_frames >= corrupted_after_sync
    assert accounted(dec) == len(data)


def test_truncated_streams():
    frames = [encode_frame(i, 1000 * i, list(range(10))) for i in range(3)]
    data = b"".join(frames)
    for cut in range(len(data) + 1):
        dec, out = decode(data[:cut], 5)
        assert len(out) == cut // 38
        assert dec.pending == cut % 38
        assert dec.stats.bad_frames == 0


def test_decoder_reset_drops_partial_frame():
    dec = FrameDecoder()
    frame = encode_frame(1, 2, [3])
    dec.feed(frame[:10])
    dec.reset()
    assert dec.pending == 0 and dec.stats.skipped_bytes == 10
    assert [f.sequence for f in dec.feed(frame)] == [1]


def test_decoder_keeps_a_bounded_number_of_lines():
    dec = FrameDecoder(max_lines=4)
    dec.feed(b"".join(b"OK %d\n" % i for i in range(10)))
    assert dec.pop_lines() == ["OK 6", "OK 7", "OK 8", "OK 9"]
    assert dec.stats.text_lines == 10


def test_parse_info_from_vectors():
    dev = VECTORS["commands"]["device"]
    reply = next(s["reply"] for s in VECTORS["commands"]["steps"] if s["line"] == "INFO")
    info = parse_info(reply)
    assert info.firmware_version == dev["firmware_version"]
    assert info.channels == tuple(dev["channel_names"]) == DEFAULT_CHANNEL_MAP
    assert (info.adc_bits, info.oversample) == (dev["adc_bits"], dev["oversample"])
    assert (info.rate_hz, info.max_rate_hz) == (dev["rate_hz"], dev["max_rate_hz"])
    assert info.max_count == 4095
    assert info.joint_names[:3] == ("thumb_f_joint", "thumb_t_joint", "index_f_joint")


@pytest.mark.parametrize(
    "line",
    [
        "PONG",
        "INFO fw=1 protocol=1 channels=2 adc_bits=12 oversample=8 rate=1 map=a,b",
        "INFO fw=1 protocol=x channels=1 adc_bits=12 oversample=8 rate=1 max_rate=2 map=a",
        "INFO fw=1 protocol=1 channels=3 adc_bits=12 oversample=8 rate=1 max_rate=2 map=a,b",
    ],
)
def test_parse_info_errors_quote_the_line(line):
    with pytest.raises(DeviceError, match=re.escape(repr(line))):
        parse_info(line)


def test_rate_command():
    assert rate_command(500) == b"RATE 500\n"
    assert rate_command(0) == b"RATE 0\n"
    for bad in (-1, 2.5):
        with pytest.raises(ValueError):
            rate_command(bad)


def test_decoder_takes_ten_seconds_at_1khz_in_reads_of_ten_frames():
    """10 s of 1 kHz frames fed ten a read, as at 10 ms reads: every frame out, in order (the
    rate the whole driver sustains is measured by benchmarks/stream_latency.py)."""
    data = b"".join(encode_frame(i, 1000 * i, [i & 0xFFF] * 10) for i in range(10_000))
    dec = FrameDecoder()
    frames = []
    for i in range(0, len(data), 380):
        frames += dec.feed(data[i : i + 380])
    assert [f.sequence for f in frames] == list(range(10_000))
    assert frames[-1].values == (9999 & 0xFFF,) * 10 and dec.stats.crc_errors == 0


# -- C and Python agree: the emulator's bytes, decoded here --------------------------------


@pytest.fixture(scope="module")
def emulator(tmp_path_factory) -> Path:
    if shutil.which("make") is None or shutil.which("gcc") is None:
        pytest.skip("needs make and gcc to build firmware/emulator")
    build = tmp_path_factory.mktemp("firmware-build")
    r = subprocess.run(
        ["make", "-C", str(FIRMWARE), f"BUILD={build}", f"PYTHON={sys.executable}", "emulator"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    return build / "glove_emulator"


def emulator_stats(stderr: str) -> dict[str, int]:
    line = [ln for ln in stderr.splitlines() if "produced=" in ln][-1]
    return {k: int(v) for k, v in re.findall(r"(\w+)=(-?\d+)", line)}


def test_emulator_stream_decoded_by_python(emulator, tmp_path):
    out = tmp_path / "stream.bin"
    out.touch()
    n, corrupt, drop = 3000, 13, 17
    r = subprocess.run(
        [str(emulator), "--tty", str(out), "--rate", "5000", "--waveform", "ramp",
         "--exit-after", str(n), "--corrupt-every", str(corrupt), "--drop-every", str(drop),
         "--garbage-every", "7", "--seed", "3"],
        capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    stats = emulator_stats(r.stderr)
    assert stats["produced"] == n and stats["garbage"] > 0
    dec, frames = decode(out.read_bytes(), 4096)
    # exactly the frames neither dropped nor corrupted (k = sequence + 1 is the frame count)
    lost = {s for s in range(n) if (s + 1) % drop == 0 or (s + 1) % corrupt == 0}
    assert [f.sequence for f in frames] == [s for s in range(n) if s not in lost]
    assert stats["dropped_injected"] + stats["corrupted"] == len(lost)
    assert dec.stats.bad_frames >= stats["corrupted"]
    for f in frames:
        assert f.values == tuple((f.sequence + 100 * c) & 0xFFF for c in range(10))
    ts = [f.timestamp_us for f in frames]
    assert ts == sorted(ts)
    assert accounted(dec) == out.stat().st_size
