"""SerialSource against the C emulator on real pseudo-terminals: rates, faults, unplugging.

Assertions are on counts (sequence numbers, counters), with generous time limits, so a
loaded machine makes the tests slower, not flaky.
"""

from __future__ import annotations

import logging
import re
import signal
import sys
import time
from pathlib import Path

import pytest
from helpers import Emulator

from coupled_ik.drivers.serial import SerialSource
from coupled_ik.errors import DeviceError

FIRMWARE = Path(__file__).resolve().parents[1] / "firmware"

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals are POSIX")


def ramp(sequence: int) -> list[int]:
    return [(sequence + 100 * c) & 0xFFF for c in range(10)]


def collect(src: SerialSource, n: int, limit_s: float) -> list:
    """Read until n samples or limit_s seconds (the limit only guards against a hang)."""
    out = []
    t_end = time.monotonic() + limit_s
    while len(out) < n and time.monotonic() < t_end:
        s = src.read(0.5)
        if s is not None:
            out.append(s)
    return out


def assert_contiguous(samples) -> None:
    seqs = [s.sequence for s in samples]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs))), "a frame is missing"


@pytest.mark.parametrize("rate", [100, 1000])
def test_stream_without_loss(emulator_exe, rate):
    duration = 2.0
    n = int(rate * duration)
    with Emulator(emulator_exe, "--rate", "0", "--waveform", "ramp") as emu:
        with SerialSource(emu.path, rate_hz=rate) as src:
            assert src.info is not None and src.info.rate_hz == rate
            assert src.channels[0] == "thumb_f_joint" and len(src.channels) == 10
            samples = collect(src, n, limit_s=30.0)
            rtt = src.ping()
            stats = src.stats
        emu_stats = emu.stop()
    assert len(samples) == n
    assert_contiguous(samples)
    assert stats.dropped == 0 and stats.corrupt == 0 and stats.invalid == 0
    assert emu_stats["dropped_full"] == 0
    for s in samples:
        assert s.values.tolist() == ramp(s.sequence)
        assert s.valid and s.units[0] == "count"
        assert s.time <= s.received_time
    # device time advances by the period, on average (generous: the emulator may be late)
    span = samples[-1].device_time - samples[0].device_time
    assert 0.5 * (n - 1) / rate < span < 3.0 * (n - 1) / rate
    assert 0 < rtt < 1.0


def test_sample_time_is_the_measurement_time_on_the_host_clock(emulator_exe):
    """With --absolute-time the emulator stamps frames with CLOCK_MONOTONIC, the clock of
    time.monotonic(): the true measurement time, to check the clock mapping against."""
    with Emulator(emulator_exe, "--rate", "0", "--absolute-time") as emu:
        with SerialSource(emu.path, rate_hz=500) as src:
            samples = collect(src, 500, limit_s=30.0)
    assert len(samples) == 500
    for s in samples:
        assert s.time <= s.received_time
        assert s.device_time <= s.received_time  # a frame is received after it was made
    errors = sorted(abs(s.time - s.device_time) for s in samples[100:])
    assert errors[len(errors) // 2] < 0.005  # median within 5 ms (measured: ~0.1 ms)


def test_corrupt_frames_are_counted(emulator_exe):
    every = 10
    with Emulator(emulator_exe, "--rate", "0", "--waveform", "ramp", "--corrupt-every",
                  str(every)) as emu:  # fmt: skip
        with SerialSource(emu.path, rate_hz=500) as src:
            samples = collect(src, 450, limit_s=30.0)
            stats = src.stats
    seqs = [s.sequence for s in samples]
    span = range(seqs[0], seqs[-1] + 1)
    missing = [q for q in span if (q + 1) % every == 0]  # the emulator's corrupted frames
    assert sorted(set(span) - set(seqs)) == missing
    assert stats.dropped == len(missing) >= 40
    assert stats.corrupt >= len(missing)
    assert all(s.values.tolist() == ramp(s.sequence) for s in samples)


def test_garbage_between_frames_costs_nothing(emulator_exe):
    with Emulator(emulator_exe, "--rate", "0", "--waveform", "ramp", "--garbage-every",
                  "2") as emu:  # fmt: skip
        with SerialSource(emu.path, rate_hz=500) as src:
            samples = collect(src, 400, limit_s=30.0)
            stats = src.stats
        emu_stats = emu.stop()
    assert len(samples) == 400
    assert_contiguous(samples)
    assert stats.dropped == 0 and emu_stats["garbage"] >= 200
    assert all(s.values.tolist() == ramp(s.sequence) for s in samples)


def test_dropped_frames_counted_by_sequence(emulator_exe):
    with Emulator(emulator_exe, "--rate", "0", "--drop-every", "25") as emu:
        with SerialSource(emu.path, rate_hz=500) as src:
            samples = collect(src, 400, limit_s=30.0)
            stats = src.stats
    seqs = [s.sequence for s in samples]
    expected = sum(1 for q in range(seqs[0], seqs[-1] + 1) if (q + 1) % 25 == 0)
    assert stats.dropped == expected >= 15
    assert stats.corrupt == 0
    assert len(seqs) + stats.dropped == seqs[-1] - seqs[0] + 1


def test_unplug_and_replug_recovers(emulator_exe, tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="coupled_ik.drivers.serial")
    link = tmp_path / "glove"
    rate = 200
    with Emulator(emulator_exe, "--rate", str(rate), "--link", str(link), "--waveform", "ramp",
                  "--replug-after", "150", "--replug-delay", "0.5") as emu:  # fmt: skip
        with SerialSource(str(link), rate_hz=rate, backoff_initial=0.02, backoff_max=0.2) as src:
            samples = collect(src, 300, limit_s=30.0)
            stats = src.stats
        emu_stats = emu.stop()
    assert emu_stats["replugs"] == 1
    assert stats.disconnects >= 1 and stats.reconnects >= 1
    messages = [r.getMessage() for r in caplog.records]
    assert any("read failed" in m and "reconnecting" in m for m in messages), messages
    assert any(m.endswith("reconnected") for m in messages), messages
    seqs = [s.sequence for s in samples]
    assert seqs == sorted(seqs)
    after = [q for q in seqs if q >= 150]
    assert len(after) > 50, "frames after the reconnection"
    # every frame lost while unplugged is counted: the sequence keeps running on the board
    assert len(seqs) + stats.dropped == seqs[-1] - seqs[0] + 1
    assert stats.dropped >= emu_stats["unplugged"] > 0
    assert stats.sequence_resets == 0
    assert all(s.values.tolist() == ramp(s.sequence) for s in samples)


def test_killed_and_restarted_device(emulator_exe, tmp_path):
    link = tmp_path / "glove"
    args = ("--rate", "200", "--link", str(link), "--waveform", "ramp")
    first = Emulator(emulator_exe, *args)
    try:
        src = SerialSource(str(link), rate_hz=200, backoff_initial=0.02, backoff_max=0.2)
        src.open()
        before = collect(src, 100, limit_s=30.0)
        first.stop(signal.SIGKILL)  # the board loses power: no goodbye
        second = Emulator(emulator_exe, *args)
        try:
            after = collect(src, 100, limit_s=30.0)
            stats = src.stats
            src.close()
        finally:
            second.stop()
    finally:
        first.stop()
    assert len(before) == 100 and len(after) == 100
    assert stats.disconnects >= 1 and stats.reconnects >= 1
    assert stats.sequence_resets == 1  # the new board counts from 0 again: not a loss
    assert stats.dropped == 0
    assert_contiguous(before)
    assert_contiguous(after)
    assert after[0].device_time < before[-1].device_time  # the new board's clock


def test_silent_device_raises_after_give_up(emulator_exe):
    with Emulator(emulator_exe, "--silent") as emu:
        src = SerialSource(
            emu.path, rate_hz=100, silence_timeout=0.2, give_up_after=1.0, handshake_timeout=0.2
        )
        src.open()
        assert src.info is None  # no INFO reply: default channel map
        t0 = time.monotonic()
        with pytest.raises(DeviceError, match="no data for 1.0 s"):
            while time.monotonic() - t0 < 20:
                assert src.read(0.1) is None
        elapsed = time.monotonic() - t0
        stats = src.stats
    assert elapsed < 10
    assert stats.silences >= 1 and stats.frames == 0
    assert not src.is_open
    with pytest.raises(DeviceError, match="closed"):
        src.read(0.1)


def test_device_that_goes_silent_mid_stream(emulator_exe):
    with Emulator(emulator_exe, "--rate", "0", "--mute-after", "50") as emu:
        src = SerialSource(emu.path, rate_hz=200, silence_timeout=0.2, give_up_after=1.5)
        src.open()
        got = 0
        with pytest.raises(DeviceError, match="giving up"):
            t0 = time.monotonic()
            while time.monotonic() - t0 < 20:
                got += src.read(0.1) is not None
        stats = src.stats
    assert got == 50
    assert stats.silences >= 1 and stats.disconnects >= 1  # resent RATE, then reopened


def test_read_timeouts_are_honoured(emulator_exe):
    with Emulator(emulator_exe, "--rate", "0") as emu:
        with SerialSource(emu.path, rate_hz=None, give_up_after=None) as src:
            t0 = time.monotonic()
            assert src.read(0.0) is None
            assert src.read(0.3) is None
            elapsed = time.monotonic() - t0
            assert src.command("RATE 50", "OK RATE") == "OK RATE 50"
            assert src.read(2.0) is not None
            with pytest.raises(ValueError):
                src.read(float("inf"))
            with pytest.raises(DeviceError, match="ERR UNKNOWN_COMMAND"):
                src.command("FLY", "OK")
    assert 0.25 < elapsed < 5.0


def test_missing_port_is_a_device_error(tmp_path):
    path = str(tmp_path / "no-such-tty")
    with pytest.raises(DeviceError, match=re.escape(path)):
        SerialSource(path).open()
    with pytest.raises(DeviceError, match="nonsense://x"):
        SerialSource("nonsense://x").open()


def test_refused_rate_is_a_device_error(emulator_exe):
    with Emulator(emulator_exe, "--rate", "0") as emu:
        src = SerialSource(emu.path, rate_hz=9000)
        with pytest.raises(DeviceError, match="refused RATE 9000"):
            src.open()
            src.read(2.0)
        assert not src.is_open


def test_no_reconnect_raises_on_unplug(emulator_exe, tmp_path):
    link = tmp_path / "glove"
    with Emulator(emulator_exe, "--rate", "200", "--link", str(link), "--replug-after",
                  "40", "--replug-delay", "5") as emu:  # fmt: skip
        src = SerialSource(str(link), rate_hz=200, reconnect=False)
        src.open()
        n = 0
        with pytest.raises(DeviceError, match="read failed"):
            for _ in src.samples(duration=20):
                n += 1
        emu.stop()
    assert 0 < n <= 40
    assert not src.is_open and src.stats.reconnects == 0
