#!/usr/bin/env python3
"""Write firmware/tests/vectors.json: the test vectors shared by the C and the Python tests.

The bytes are built here with a deliberately independent, minimal encoder (bitwise CRC, no
import from coupled_ik or the C code), and the expected results are written by hand next to
each case: both decoders are then checked against these expectations, not against each other.
Derivable counters (bytes, frames, frame_bytes, text_lines) are filled in, and every case is
checked for the decoder's accounting rule

    bytes == frame_bytes + text_bytes + skipped_bytes + pending

so a hand-written number that cannot be right is caught here. Run it after changing a case:

    python3 firmware/tests/make_vectors.py        # rewrites vectors.json
    python3 firmware/tests/make_vectors.py --check  # exit 1 if vectors.json is stale
"""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
OUT = HERE / "vectors.json"

VERSION = 1
DEFAULT_MAP = [f"{d}_{k}" for d in ("thumb", "index", "middle", "ring", "little") for k in "ft"]


def crc16_ccitt_false(data: bytes) -> int:
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else (crc << 1)
            crc &= 0xFFFF
    return crc


def frame(
    seq: int,
    ts: int,
    values: list[int],
    version: int = VERSION,
    length: int | None = None,
    crc_xor: int = 0,
) -> bytes:
    """A frame; length/version/crc_xor forge broken ones (CRC computed over what is sent)."""
    payload = struct.pack("<IQ", seq, ts) + struct.pack(f"<{len(values)}H", *values)
    ln = len(payload) if length is None else length
    body = bytes([version, ln]) + payload
    crc = crc16_ccitt_false(body) ^ crc_xor
    return b"\xa5\x5a" + body + struct.pack("<H", crc)


def f(seq: int, ts: int, values: list[int]) -> dict:
    return {"version": VERSION, "sequence": seq, "timestamp_us": ts, "values": values}


V10 = [100 * i + 7 for i in range(10)]  # no byte 0xA5, no 0x0A
F1 = frame(1, 1000, V10)
F2 = frame(2, 2000, [v + 1 for v in V10])
F3 = frame(3, 3000, [v + 2 for v in V10])


def case(
    name: str,
    data: bytes,
    frames: list[dict],
    *,
    lines: list[str] | None = None,
    crc_errors: int = 0,
    bad_length: int = 0,
    bad_version: int = 0,
    text_bytes: int = 0,
    skipped_bytes: int = 0,
    pending: int = 0,
    note: str = "",
) -> dict:
    lines = lines or []
    frame_bytes = sum(4 + 12 + 2 * len(fr["values"]) + 2 for fr in frames)
    stats = {
        "bytes": len(data),
        "frames": len(frames),
        "crc_errors": crc_errors,
        "bad_length": bad_length,
        "bad_version": bad_version,
        "text_lines": len(lines),
        "frame_bytes": frame_bytes,
        "text_bytes": text_bytes,
        "skipped_bytes": skipped_bytes,
    }
    total = frame_bytes + text_bytes + skipped_bytes + pending
    if total != len(data):
        raise SystemExit(f"case {name}: accounting {total} != {len(data)} bytes; fix the case")
    return {
        "name": name,
        "note": note,
        "hex": data.hex(),
        "frames": frames,
        "lines": lines,
        "stats": stats,
        "pending": pending,
    }


def frame_cases() -> list[dict]:
    v32 = [(i * 2047) & 0xFFFF for i in range(31)] + [0xFFFF]
    vsync = [0xA55A, 0x5AA5, 0xA5A5, 0x5A5A, 0, 0xFFFF, 0x0A0D, 1, 2, 3]
    bad_crc = frame(1, 1000, V10, crc_xor=0x0100)  # last byte flipped
    bad_ver = frame(1, 1000, V10, version=2)
    return [
        case("single_frame_10ch", F1, [f(1, 1000, V10)]),
        case("one_channel", frame(0, 0, [4095]), [f(0, 0, [4095])]),
        case(
            "max_channels_wraps",
            frame(0xFFFFFFFF, (1 << 40) + 5, v32),
            [f(0xFFFFFFFF, (1 << 40) + 5, v32)],
            note="32 channels, largest sequence, timestamp above 2^32",
        ),
        case(
            "sync_bytes_inside_payload",
            frame(0x5AA55AA5, 0xA55AA55A, vsync),
            [f(0x5AA55AA5, 0xA55AA55A, vsync)],
        ),
        case(
            "three_frames_back_to_back",
            F1 + F2 + F3,
            [f(1, 1000, V10), f(2, 2000, [v + 1 for v in V10]), f(3, 3000, [v + 2 for v in V10])],
        ),
        case(
            "garbage_before_frame",
            bytes([0x00, 0xFF, 0x13, 0xA5, 0x00]) + F1,
            [f(1, 1000, V10)],
            skipped_bytes=5,
            note="A5 not followed by 5A is garbage",
        ),
        case(
            "crc_error_then_good",
            bad_crc + F2,
            [f(2, 2000, [v + 1 for v in V10])],
            crc_errors=1,
            skipped_bytes=38,
        ),
        case(
            "bad_version_then_good",
            bad_ver + F2,
            [f(2, 2000, [v + 1 for v in V10])],
            bad_version=1,
            skipped_bytes=38,
        ),
        case(
            "bad_length_odd",
            frame(1, 1000, V10, length=31) + F2,
            [f(2, 2000, [v + 1 for v in V10])],
            bad_length=1,
            skipped_bytes=38,
        ),
        case(
            "bad_length_zero_channels",
            frame(1, 1000, V10, length=12) + F2,
            [f(2, 2000, [v + 1 for v in V10])],
            bad_length=1,
            skipped_bytes=38,
        ),
        case(
            "bad_length_too_many_channels",
            frame(1, 1000, V10, length=78) + F2,
            [f(2, 2000, [v + 1 for v in V10])],
            bad_length=1,
            skipped_bytes=38,
        ),
        case(
            "truncated",
            F1[:33],
            [],
            pending=33,
            note="the decoder waits for the rest; nothing counted yet",
        ),
        case(
            "truncated_then_good",
            F1[:33] + F2,
            [f(2, 2000, [v + 1 for v in V10])],
            crc_errors=1,
            skipped_bytes=33,
            note="the cut frame swallows the head of the next one until its CRC fails",
        ),
        case(
            "length_corrupted_swallows_next",
            F1[:3] + bytes([76]) + F1[4:] + F2 + F3,
            [f(2, 2000, [v + 1 for v in V10]), f(3, 3000, [v + 2 for v in V10])],
            crc_errors=1,
            skipped_bytes=38,
            note="a length byte hit by noise (32 -> 76) delays, but does not lose, the next",
        ),
        case("sync_at_end", F1 + b"\xa5", [f(1, 1000, V10)], pending=1),
        case("header_at_end", F1 + b"\xa5\x5a\x01", [f(1, 1000, V10)], pending=3),
    ]


def text_cases() -> list[dict]:
    return [
        case(
            "replies_around_frame",
            b"PONG\r\n" + F1 + b"OK RATE 100\r\n",
            [f(1, 1000, V10)],
            lines=["PONG", "OK RATE 100"],
            text_bytes=19,
        ),
        case("unterminated_text_before_frame", b"PON" + F1, [f(1, 1000, V10)], skipped_bytes=3),
        case(
            "garbage_inside_line",
            b"PO\x00NG\n",
            [],
            lines=["NG"],
            text_bytes=3,
            skipped_bytes=3,
            note="a non-text byte spoils the line so far",
        ),
        case("empty_lines", b"\r\n\n", [], skipped_bytes=3),
        case("line_of_512", b"B" * 512 + b"\n", [], lines=["B" * 512], text_bytes=513),
        case(
            "line_of_513",
            b"C" * 513 + b"\n",
            [],
            skipped_bytes=514,
            note="one byte over GLOVE_TEXT_MAX: the whole line is garbage",
        ),
        case(
            "line_too_long",
            b"A" * 700 + b"\n" + b"PONG\n",
            [],
            lines=["PONG"],
            text_bytes=5,
            skipped_bytes=701,
        ),
        case("unterminated_text_at_end", b"INF", [], pending=3),
    ]


def command_cases() -> dict:
    info = (
        "INFO fw=1.0.0 protocol=1 channels=10 adc_bits=12 oversample=8 rate=100 "
        "max_rate=2000 map=" + ",".join(DEFAULT_MAP)
    )
    bad_rate = "ERR BAD_ARG RATE expects one integer in 0..2000 Hz"
    steps = [
        ("PING", "PONG"),
        ("  ping  ", "PONG"),
        ("INFO", info),
        ("RATE", "RATE 100"),
        ("RATE 500", "OK RATE 500"),
        ("rate 1000", "OK RATE 1000"),
        ("RATE?", "RATE 1000"),
        ("RATE 2001", "ERR RANGE RATE 2001 not in 0..2000 Hz"),
        ("RATE 99999999999", "ERR RANGE RATE >=4294967295 not in 0..2000 Hz"),
        ("RATE -5", bad_rate),
        ("RATE 12.5", bad_rate),
        ("RATE abc", bad_rate),
        ("RATE 1 2", bad_rate),
        ("RATE", "RATE 1000"),
        ("PING now", "ERR BAD_ARG PING takes no argument"),
        ("FOO", "ERR UNKNOWN_COMMAND FOO (commands: PING, INFO, RATE [hz])"),
        ("", None),
        ("   ", None),
        ("X" * 65, "ERR TOO_LONG command longer than 64 bytes"),
        ("RATE 0", "OK RATE 0"),
        ("RATE 2000", "OK RATE 2000"),
    ]
    return {
        "device": {
            "firmware_version": "1.0.0",
            "channel_names": DEFAULT_MAP,
            "adc_bits": 12,
            "oversample": 8,
            "rate_hz": 100,
            "max_rate_hz": 2000,
        },
        "note": "applied in order to one device; reply null = no reply; replies end in CR LF",
        "steps": [{"line": line, "reply": reply} for line, reply in steps],
    }


def build() -> str:
    doc = {
        "description": "Augmented Dexmo serial protocol test vectors (firmware/PROTOCOL.md). "
        "Generated by make_vectors.py; expectations written by hand there.",
        "protocol_version": VERSION,
        "crc": {"algorithm": "CRC-16/CCITT-FALSE", "ascii": "123456789", "check": 0x29B1},
        "decoder_cases": frame_cases() + text_cases(),
        "commands": command_cases(),
    }
    if crc16_ccitt_false(b"123456789") != 0x29B1:
        raise SystemExit("the generator's own CRC is wrong")
    return json.dumps(doc, indent=1) + "\n"


def main() -> int:
    text = build()
    if "--check" in sys.argv[1:]:
        if not OUT.exists() or OUT.read_text() != text:
            print(f"{OUT} is stale: run python3 {Path(__file__).name}", file=sys.stderr)
            return 1
        return 0
    OUT.write_text(text)
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
