"""The potentiometer board over a serial port (USB CDC, a pseudo-terminal, any pyserial URL).

:class:`SerialSource` opens the port with ``serial.serial_for_url`` (so ``/dev/ttyACM0``,
``COM3``, ``socket://host:port``, ``rfc2217://...`` all work), asks the board for its
channel map (``INFO``) and sets the frame rate (``RATE <hz>``), then decodes frames into
:class:`~coupled_ik.drivers.base.GloveSample` of raw counts named by glove joint
(``thumb_f_joint``, ...).

Faults, all counted in :attr:`SerialSource.stats` and logged (``logging``, logger
``coupled_ik.drivers.serial``), none fatal unless it lasts:

- corrupt bytes: the decoder resynchronizes; bad frames counted in ``corrupt``;
- lost frames (corrupted, or dropped by a board whose USB buffer was full): counted in
  ``dropped`` from the gaps in the sequence numbers, across reconnects too;
- an unplugged device (``SerialException``/``OSError`` on read or write): the port is
  closed and reopened with exponential back-off; ``disconnects``, ``reconnects``;
- a silent device: after ``silence_timeout`` without a frame the RATE command is sent
  again, after twice that the port is reopened; ``silences``;
- a device dead for ``give_up_after`` seconds: :class:`~coupled_ik.errors.DeviceError`
  from :meth:`SerialSource.read`, and the source closes.
"""

from __future__ import annotations

import logging
import time
from collections import deque

import serial as pyserial

from coupled_ik.drivers.base import (
    UNIT_COUNT,
    ClockMapper,
    GloveSample,
    GloveSource,
    SequenceTracker,
    check_timeout,
)
from coupled_ik.drivers.protocol import (
    DEFAULT_CHANNEL_MAP,
    INFO_COMMAND,
    PING_COMMAND,
    PROTOCOL_VERSION,
    DeviceInfo,
    Frame,
    FrameDecoder,
    channel_joint_name,
    parse_info,
    rate_command,
)
from coupled_ik.errors import DeviceError

log = logging.getLogger(__name__)

_PORT_ERRORS = (pyserial.SerialException, OSError)


class SerialSource(GloveSource):
    """Frames of the potentiometer board from a serial port.

    Args:
        url: port name or pyserial URL (``/dev/ttyACM0``, ``COM4``, ``socket://h:p``).
        rate_hz: frame rate to request [Hz]; None leaves the board's rate unchanged.
        name: source name in samples; defaults to the URL.
        baudrate: ignored by USB CDC and pseudo-terminals, used by real UARTs.
        silence_timeout: seconds without a frame before the source acts (see the module
            docstring); default ``max(0.5, 20 / rate_hz)``.
        give_up_after: seconds without a frame (connected or not) before :meth:`read`
            raises DeviceError; None: retry forever.
        reconnect: reopen the port after a failure; False raises DeviceError at once.
        backoff_initial: first delay between reopen attempts [s], doubled per failure ...
        backoff_max: ... up to this [s].
        handshake_timeout: how long :meth:`open` waits for the INFO reply [s].
        stop_on_close: send ``RATE 0`` when closing, so the board stops streaming.
        serial_options: more keyword arguments for ``serial.serial_for_url``.
    """

    POLL_INTERVAL = 0.02  # s, the port's read timeout: how often deadlines are checked

    def __init__(
        self,
        url: str,
        rate_hz: int | None = 100,
        *,
        name: str | None = None,
        baudrate: int = 115200,
        silence_timeout: float | None = None,
        give_up_after: float | None = 10.0,
        reconnect: bool = True,
        backoff_initial: float = 0.05,
        backoff_max: float = 1.0,
        handshake_timeout: float = 1.0,
        stop_on_close: bool = True,
        serial_options: dict | None = None,
    ):
        super().__init__(name or str(url))
        if rate_hz is not None and (int(rate_hz) != rate_hz or rate_hz <= 0):
            raise ValueError(f"SerialSource: rate_hz must be a positive integer, got {rate_hz}")
        self.url = str(url)
        self.rate_hz = None if rate_hz is None else int(rate_hz)
        self.baudrate = int(baudrate)
        if silence_timeout is None:
            silence_timeout = max(0.5, 20.0 / (self.rate_hz or 100))
        self.silence_timeout = check_timeout(silence_timeout, 1.0)
        self.give_up_after = None if give_up_after is None else float(give_up_after)
        self.reconnect = bool(reconnect)
        self.backoff_initial = float(backoff_initial)
        self.backoff_max = float(backoff_max)
        self.handshake_timeout = float(handshake_timeout)
        self.stop_on_close = bool(stop_on_close)
        self.serial_options = dict(serial_options or {})

        self.info: DeviceInfo | None = None
        self._channels_cache: tuple[DeviceInfo | None, tuple[str, ...]] | None = None
        self._port = None
        self._open = False
        self._decoder = FrameDecoder()
        self._bad_frames_before = 0  # bad frames of decoders replaced at reconnects
        self._queue: deque[tuple[Frame, float]] = deque()
        self._lines: deque[str] = deque(maxlen=64)
        self._tracker = SequenceTracker()
        self._clock = ClockMapper()
        self._last_timestamp_us: int | None = None
        self._last_frame = 0.0  # host time of the last frame, or of the (re)connection
        self._last_alive = 0.0  # host time of the last frame, or of open(): for give_up_after
        self._silence_stage = 0
        self._next_attempt = 0.0
        self._backoff = self.backoff_initial
        self._rate_acked = False

    # -- lifecycle --

    @property
    def is_open(self) -> bool:
        return self._open

    @property
    def connected(self) -> bool:
        """True while the port is open (False between an unplug and the reconnection)."""
        return self._port is not None

    @property
    def channels(self) -> tuple[str, ...]:
        """Channel names of the samples (glove joint names), from INFO or the default map."""
        info = self.info
        cached = self._channels_cache
        if cached is None or cached[0] is not info:  # once per INFO reply, not per frame
            names = info.channels if info else DEFAULT_CHANNEL_MAP
            cached = self._channels_cache = (info, tuple(channel_joint_name(c) for c in names))
        return cached[1]

    def open(self) -> None:
        """Open the port, read the channel map, set the rate.

        Raises:
            DeviceError: the port cannot be opened, or the board refuses the rate.
        """
        if self._open:
            return
        try:
            self._connect()
        except (*_PORT_ERRORS, ValueError) as exc:  # ValueError: a malformed URL
            raise DeviceError(f"{self.url}: cannot open: {exc}") from exc
        self._open = True
        self._last_alive = time.monotonic()
        deadline = self._last_alive + self.handshake_timeout
        while self.info is None and time.monotonic() < deadline and self.connected:
            self._pump()
        if self.info is None:
            log.warning(
                "%s: no INFO reply in %.1f s; assuming the default channel map of %d",
                self.url,
                self.handshake_timeout,
                len(DEFAULT_CHANNEL_MAP),
            )

    def close(self) -> None:
        if self._port is not None:
            if self.stop_on_close:
                try:
                    self._port.write(rate_command(0))
                    self._port.flush()
                except _PORT_ERRORS:
                    pass
            self._close_port()
        self._open = False

    def _close_port(self) -> None:
        port, self._port = self._port, None
        if port is not None:
            try:
                port.close()
            except _PORT_ERRORS:
                pass

    def _connect(self) -> None:
        port = pyserial.serial_for_url(
            self.url,
            baudrate=self.baudrate,
            timeout=self.POLL_INTERVAL,
            write_timeout=1.0,
            **self.serial_options,
        )
        try:
            port.reset_input_buffer()
            # the leading newline ends any half-typed line on the board
            port.write(b"\n" + (rate_command(self.rate_hz) if self.rate_hz else b"") + INFO_COMMAND)
        except _PORT_ERRORS:
            port.close()
            raise
        self._port = port
        self._bad_frames_before += self._decoder.stats.bad_frames
        self._decoder = FrameDecoder()
        self._rate_acked = self.rate_hz is None
        self._last_frame = time.monotonic()
        self._silence_stage = 0

    def _disconnect(self, reason: str) -> None:
        self._close_port()
        self._stats.disconnects += 1
        self._stats.last_error = reason
        if not self.reconnect:
            self._open = False
            raise DeviceError(f"{self.url}: {reason}")
        log.warning("%s: %s; reconnecting", self.url, reason)
        self._next_attempt = time.monotonic() + self._backoff

    def _try_reconnect(self) -> None:
        try:
            self._connect()
        except _PORT_ERRORS as exc:
            self._stats.last_error = f"reconnect failed: {exc}"
            self._backoff = min(self._backoff * 2.0, self.backoff_max)
            self._next_attempt = time.monotonic() + self._backoff
            return
        self._stats.reconnects += 1
        log.info("%s: reconnected", self.url)

    # -- reading --

    def read(self, timeout: float | None = None) -> GloveSample | None:
        """The next sample, or None if none within ``timeout`` [s].

        Raises:
            DeviceError: the source is closed, the board refused the rate, or no frame
                came for ``give_up_after`` seconds (the source is then closed).
        """
        wait = check_timeout(timeout, self.default_timeout)
        if not self._open:
            raise DeviceError(f"{self.url}: read on a closed SerialSource (call open())")
        deadline = time.monotonic() + wait
        while True:
            if self._queue:
                return self._make_sample(*self._queue.popleft())
            now = time.monotonic()
            if self.give_up_after is not None and now - self._last_alive > self.give_up_after:
                reason = self._stats.last_error or "no frames"
                self.close()
                raise DeviceError(
                    f"{self.url}: no data for {self.give_up_after:.1f} s ({reason}); giving up"
                )
            if self._port is None:
                if now >= self._next_attempt:
                    self._try_reconnect()
                    continue
                pause = min(self._next_attempt, deadline) - now
                if pause > 0:
                    time.sleep(pause)
                if time.monotonic() >= deadline:
                    return None
                continue
            self._pump(poll=wait == 0.0)
            if self._queue:
                continue
            if time.monotonic() >= deadline:
                return None

    def _pump(self, poll: bool = False) -> None:
        """Read what the port has (waiting up to POLL_INTERVAL unless ``poll``), decode it."""
        port = self._port
        try:
            waiting = port.in_waiting
            if waiting == 0 and poll:
                data = b""
            else:
                data = port.read(min(max(waiting, 1), 65536))
        except _PORT_ERRORS as exc:
            self._disconnect(f"read failed: {exc}")
            return
        now = time.monotonic()
        if data:
            self._stats.bytes += len(data)
            frames = self._decoder.feed(data)
            for line in self._decoder.pop_lines():
                self._handle_line(line)
            if frames:
                self._last_frame = self._last_alive = now
                self._silence_stage = 0
                self._backoff = self.backoff_initial
                self._queue.extend((f, now) for f in frames)
        self._stats.corrupt = self._bad_frames_before + self._decoder.stats.bad_frames
        self._check_silence(now)

    def _check_silence(self, now: float) -> None:
        if self._port is None:
            return
        silent = now - self._last_frame
        if self._silence_stage == 0 and silent > self.silence_timeout:
            self._silence_stage = 1
            self._stats.silences += 1
            self._stats.last_error = f"silent for {silent:.2f} s"
            log.warning("%s: no frame for %.2f s; sending the rate again", self.url, silent)
            self._write(rate_command(self.rate_hz) if self.rate_hz else INFO_COMMAND)
        elif self._silence_stage == 1 and silent > 2.0 * self.silence_timeout:
            self._silence_stage = 2
            self._disconnect(f"silent for {silent:.2f} s")

    def _write(self, data: bytes) -> None:
        if self._port is None:
            return
        try:
            self._port.write(data)
        except _PORT_ERRORS as exc:
            self._disconnect(f"write failed: {exc}")

    def _handle_line(self, line: str) -> None:
        self._stats.text_lines += 1
        self._lines.append(line)
        if line.startswith("INFO "):
            try:
                self.info = parse_info(line)
            except DeviceError as exc:
                log.warning("%s: %s", self.url, exc)
                self._stats.last_error = str(exc)
                return
            if self.info.protocol_version != PROTOCOL_VERSION:
                self._stats.last_error = (
                    f"the board speaks protocol {self.info.protocol_version}, this driver "
                    f"{PROTOCOL_VERSION}: its frames will be rejected (update one of them)"
                )
                log.error("%s: %s", self.url, self._stats.last_error)
        elif line.startswith("OK RATE"):
            self._rate_acked = True
        elif line.startswith("ERR"):
            self._stats.last_error = f"device: {line}"
            log.warning("%s: device replied %r", self.url, line)
            if line.startswith(("ERR RANGE RATE", "ERR BAD_ARG RATE")) and not self._rate_acked:
                self.close()
                raise DeviceError(f"{self.url}: the board refused RATE {self.rate_hz}: {line}")

    def _make_sample(self, frame: Frame, received: float) -> GloveSample:
        status, lost = self._tracker.update(frame.sequence)
        restarted = (
            self._last_timestamp_us is not None and frame.timestamp_us < self._last_timestamp_us
        )
        if status == SequenceTracker.RESET or (restarted and status != SequenceTracker.FIRST):
            # the board rebooted: its clock and counter started again; losses are unknown
            self._stats.sequence_resets += 1
            self._clock.reset()
            if status != SequenceTracker.RESET:
                self._tracker.reset()
                self._tracker.update(frame.sequence)
            log.warning("%s: the device restarted (sequence %d)", self.url, frame.sequence)
        elif status == SequenceTracker.GAP:
            self._stats.dropped += lost
        self._last_timestamp_us = frame.timestamp_us
        device_time = frame.timestamp_us * 1e-6
        t = self._clock.update(device_time, received)
        names = self.channels
        valid = len(frame.values) == len(names)
        if not valid:
            names = tuple(f"ch{i}" for i in range(len(frame.values)))
        elif self.info is not None and max(frame.values) > self.info.max_count:
            valid = False
        return self._deliver(
            GloveSample(
                time=t,
                sequence=frame.sequence,
                channels=names,
                values=frame.values,
                source=self.name,
                valid=valid,
                units=UNIT_COUNT,
                device_time=device_time,
                received_time=received,
            )
        )

    # -- commands --

    def command(self, line: str, expect: str, timeout: float = 1.0) -> str:
        """Send a command line and wait for the reply starting with ``expect`` (or ERR).

        Frames arriving meanwhile are kept for :meth:`read`.

        Raises:
            DeviceError: no such reply within ``timeout`` [s], or an ERR reply.
        """
        if not self._open or self._port is None:
            raise DeviceError(f"{self.url}: not connected")
        self._lines.clear()
        self._write(line.encode("ascii") + b"\n")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and self._port is not None:
            self._pump()
            while self._lines:
                reply = self._lines.popleft()
                if reply.startswith(expect):
                    return reply
                if reply.startswith("ERR"):
                    raise DeviceError(f"{self.url}: {line!r} -> {reply!r}")
        raise DeviceError(f"{self.url}: no reply to {line!r} within {timeout:.1f} s")

    def ping(self, timeout: float = 1.0) -> float:
        """Round trip of a PING [s]."""
        t0 = time.monotonic()
        self.command(PING_COMMAND.decode().strip(), "PONG", timeout)
        return time.monotonic() - t0
