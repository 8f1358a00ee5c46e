"""asyncio MAVLink 2 link (docs/mavlink.md): transports around pymavlink's parser, filter, recording.

Connection strings as pymavlink spells them (``auvftc/connection.py`` parses them: ``udpout:``,
``udpin:``, ``tcp:``, a serial ``/dev/ttyX[,BAUD]`` opened raw with termios).

Nothing blocks the event loop: UDP and TCP use asyncio transports, a serial port is a
non-blocking fd watched with ``loop.add_reader``. Every frame, in and out, goes to the
``on_raw`` hook (the recorder). Only frames from the configured vehicle sysid/compid reach the
handlers; the rest are counted in :attr:`MavlinkLink.ignored` by reason (``other_system``,
``other_component``, ``own_echo``); undecodable frames count as ``bad_frame``, frames of a
message id outside the dialect as ``unknown_message`` (pymavlink cannot check their CRC nor name
their source: a corrupted message id looks the same), and frames
failing MAVLink 2 signing (when signing is on, unsigned ones included) as ``bad_signature``,
with the reason (``unsigned``, ``bad_signature``, ``replay``) in the ``signing`` stats
(:class:`auvftc.service.io.signing.Signing`, attached to the link's own ``MAVLink`` and to
every per-datagram parser, so they share one key, timestamp and stream table).
"""

from __future__ import annotations

import asyncio
import contextlib
import os
import termios
import tty
from collections import Counter
from collections.abc import Callable
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.connection import parse_connection
from auvftc.errors import CommandError
from auvftc.service.io.signing import Signing

Message = mavlink.MAVLink_message
Handler = Callable[[Message, int], None]
RawHook = Callable[[str, int, bytes, int, int, int], None]  # direction, t_ns, data, id, sys, comp
CONFIRMED = -1  # MavlinkLink.command_ack: no COMMAND_ACK, but the vehicle showed the command took effect


# ---------------------------------------------------------------------- transports
class _Udp(asyncio.DatagramProtocol):
    def __init__(self, on_bytes: Callable[[bytes, bool], None], reply_to_sender: bool):
        self.on_bytes = on_bytes
        self.reply_to_sender = reply_to_sender
        self.transport: asyncio.DatagramTransport | None = None
        self.peer: tuple[str, int] | None = None

    def connection_made(self, transport: asyncio.BaseTransport) -> None:
        self.transport = transport  # type: ignore[assignment]

    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        if self.reply_to_sender:
            self.peer = addr
        self.on_bytes(data, True)

    def error_received(self, exc: Exception) -> None:
        """ICMP port unreachable while the peer is not up yet: nothing to do."""

    def write(self, data: bytes) -> bool:
        if self.transport is None or self.transport.is_closing():
            return False
        if not self.reply_to_sender:
            self.transport.sendto(data)
        elif self.peer is not None:
            self.transport.sendto(data, self.peer)
        else:
            return False
        return True

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()


class _Tcp:
    def __init__(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter,
                 on_bytes: Callable[[bytes, bool], None]):
        self.writer = writer
        self.task = asyncio.create_task(self._read(reader, on_bytes))

    @staticmethod
    async def _read(reader: asyncio.StreamReader, on_bytes: Callable[[bytes, bool], None]) -> None:
        while data := await reader.read(4096):
            on_bytes(data, False)

    def write(self, data: bytes) -> bool:
        if self.writer.is_closing():
            return False
        self.writer.write(data)
        return True

    def close(self) -> None:
        self.task.cancel()
        self.writer.close()


class _Serial:
    def __init__(self, device: str, baud: int, on_bytes: Callable[[bytes, bool], None]):
        speed = getattr(termios, f"B{baud}", None)
        if speed is None:
            raise CommandError(f"unsupported serial baud rate {baud}")
        try:
            self.fd = os.open(device, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
        except OSError as exc:
            raise CommandError(f"cannot open serial port {device}: {exc.strerror or exc}") from None
        try:
            tty.setraw(self.fd)
            attrs = termios.tcgetattr(self.fd)
            attrs[4] = attrs[5] = speed
            termios.tcsetattr(self.fd, termios.TCSANOW, attrs)
        except termios.error as exc:
            os.close(self.fd)
            raise CommandError(f"{device} is not a serial port: {exc}") from None
        self.on_bytes = on_bytes
        self.loop = asyncio.get_running_loop()
        self.loop.add_reader(self.fd, self._readable)

    def _readable(self) -> None:
        with contextlib.suppress(BlockingIOError, InterruptedError):
            data = os.read(self.fd, 4096)
            if data:
                self.on_bytes(data, False)

    def write(self, data: bytes) -> bool:
        try:
            return os.write(self.fd, data) == len(data)
        except (BlockingIOError, InterruptedError):
            return False

    def close(self) -> None:
        self.loop.remove_reader(self.fd)
        os.close(self.fd)


# ---------------------------------------------------------------------- the link
class _Sink:
    """File-like target of ``MAVLink.send``: hands each packed frame to the transport."""

    def __init__(self, write: Callable[[bytes], None]):
        self.write = write


class MavlinkLink:
    """One MAVLink 2 connection to one vehicle.

    :param clock_ns: the service clock (stamps received messages and raw frames).
    :param on_raw: hook for every frame in and out (the recorder's ``write_raw``).
    :param signing: MAVLink 2 signing (``signing.open_signing``); None = off.
    """

    def __init__(self, connection: str, *, source_system: int, source_component: int,
                 vehicle_system: int, vehicle_component: int, clock_ns: Callable[[], int],
                 signing: Signing | None = None, on_raw: RawHook | None = None):
        self.endpoint = parse_connection(connection)
        self.connection = connection
        self.vehicle = (vehicle_system, vehicle_component)
        self.own = (source_system, source_component)
        self.clock_ns = clock_ns
        self.on_raw = on_raw
        self.handlers: list[Handler] = []
        self.on_foreign: Callable[[Message], None] | None = None  # every non-vehicle message
        self.ignored: Counter[str] = Counter()
        self.frames_in = 0
        self.frames_out = 0
        self.tx_dropped = 0
        self.mav = mavlink.MAVLink(_Sink(self._transmit), source_system, source_component)
        self.signing = signing
        if signing is not None:
            signing.attach(self.mav)
        self._transport: Any = None
        self._waiters: list[tuple[Callable[[Message], bool], asyncio.Future[Message]]] = []

    # ------------------------------------------------------------------ lifecycle
    async def open(self) -> None:
        """Open the transport (CommandError if it cannot be opened)."""
        ep = self.endpoint
        loop = asyncio.get_running_loop()
        try:
            if ep.kind == "udpout":
                _, self._transport = await loop.create_datagram_endpoint(
                    lambda: _Udp(self._on_bytes, False), remote_addr=(ep.host, ep.port))
            elif ep.kind == "udpin":
                _, self._transport = await loop.create_datagram_endpoint(
                    lambda: _Udp(self._on_bytes, True), local_addr=(ep.host, ep.port))
            elif ep.kind == "tcp":
                reader, writer = await asyncio.open_connection(ep.host, ep.port)
                self._transport = _Tcp(reader, writer, self._on_bytes)
            else:
                self._transport = _Serial(ep.device, ep.baud, self._on_bytes)
        except OSError as exc:
            raise CommandError(f"cannot open {self.connection}: {exc.strerror or exc}") from None

    def close(self) -> None:
        if self._transport is not None:
            self._transport.close()
            self._transport = None
        for _, fut in self._waiters:
            fut.cancel()
        self._waiters.clear()

    # ------------------------------------------------------------------ output
    def send(self, msg: Message) -> None:
        """Pack (sign), send and record one message. Never blocks."""
        self.mav.send(msg)

    def _transmit(self, data: bytes) -> None:
        if self._transport is None or not self._transport.write(data):
            self.tx_dropped += 1
            return
        self.frames_out += 1
        if self.on_raw is not None:
            msg_id = data[7] | data[8] << 8 | data[9] << 16 if data[0] == 0xFD else data[5]
            self.on_raw("out", self.clock_ns(), data, msg_id, *self.own)

    def command(self, command: int, *params: float, confirmation: int = 0) -> None:
        """Send a COMMAND_LONG to the vehicle (params padded to 7)."""
        p = [*params, *[0.0] * (7 - len(params))]
        self.send(self.mav.command_long_encode(*self.vehicle, command, confirmation, *p))

    async def command_ack(self, command: int, *params: float, timeout: float = 1.0, tries: int = 3,
                          confirm: Callable[[Message], bool] | None = None) -> int | None:
        """Send a command until its COMMAND_ACK arrives; the MAV_RESULT, None if never. ``confirm``:
        a vehicle message that shows the command took effect (a HEARTBEAT in the mode asked for)
        also ends the tries, as :data:`CONFIRMED` (a lossy link loses ACKs of applied commands)."""
        def is_ack(m: Message) -> bool:
            return m.get_type() == "COMMAND_ACK" and m.command == command and m.target_system in (0, self.own[0])

        for attempt in range(tries):
            self.command(command, *params, confirmation=attempt)
            got = await self.wait_for(lambda m: is_ack(m) or confirm is not None and confirm(m), timeout)
            if got is not None:
                return int(got.result) if is_ack(got) else CONFIRMED
        return None

    # ------------------------------------------------------------------ input
    async def wait_for(self, predicate: Callable[[Message], bool], timeout: float) -> Message | None:
        """The next vehicle message matching ``predicate``, None after ``timeout`` s."""
        fut: asyncio.Future[Message] = asyncio.get_running_loop().create_future()
        entry = (predicate, fut)
        self._waiters.append(entry)
        try:
            return await asyncio.wait_for(fut, timeout)
        except asyncio.TimeoutError:
            return None
        finally:
            with contextlib.suppress(ValueError):
                self._waiters.remove(entry)

    def _on_bytes(self, data: bytes, datagram: bool) -> None:
        """Parse bytes from the transport (a datagram holds whole frames: fresh parser)."""
        if datagram:
            parser = mavlink.MAVLink(None, *self.own)
            if self.signing is not None:
                self.signing.attach(parser)
        else:
            parser = self.mav
        parser.robust_parsing = True
        try:
            msgs = parser.parse_buffer(data) or []
        except Exception:  # pymavlink raises assorted errors on malformed input
            self.ignored["bad_frame"] += 1
            return
        if datagram and parser.buf_len() > 0:
            self.ignored["bad_frame"] += 1  # a frame cut short by the datagram's end
        t_ns = self.clock_ns()
        for m in msgs:
            self._dispatch(m, t_ns)

    def _dispatch(self, m: Message, t_ns: int) -> None:
        if m.get_type() == "BAD_DATA":
            self.ignored["bad_signature" if "signature" in str(m.reason) else "bad_frame"] += 1
            return
        if isinstance(m, mavlink.MAVLink_unknown):
            self.ignored["unknown_message"] += 1
            return
        self.frames_in += 1
        src = (m.get_srcSystem(), m.get_srcComponent())
        if self.on_raw is not None:
            self.on_raw("in", t_ns, bytes(m.get_msgbuf()), m.get_msgId(), *src)
        if src != self.vehicle:
            reason = ("own_echo" if src == self.own else
                      "other_system" if src[0] != self.vehicle[0] else "other_component")
            self.ignored[reason] += 1
            if self.on_foreign is not None:
                self.on_foreign(m)
            return
        for predicate, fut in list(self._waiters):
            if not fut.done() and predicate(m):
                fut.set_result(m)
        for handler in self.handlers:
            handler(m, t_ns)

    def stats(self) -> dict[str, Any]:
        return {"frames_in": self.frames_in, "frames_out": self.frames_out,
                "tx_dropped": self.tx_dropped, "ignored": dict(self.ignored),
                "signing": None if self.signing is None else self.signing.stats()}
