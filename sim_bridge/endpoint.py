"""The plant's MAVLink 2 / UDP endpoint: socket, peers, link impairments, framing and signing.

Binds ``sim.bind:sim.port`` (only that address) and learns peers from the datagrams it receives:
every peer that has sent a frame gets every frame sent afterwards, like a MAVLink UDP server (at
most :data:`MAX_PEERS`; the oldest is forgotten). Each datagram is parsed on its own (a frame cut
short by the datagram's end is a bad frame, never glued to the next datagram). Frames are packed
as ``sim.system_id``/``sim.component_id`` in the ardupilotmega dialect.

Impairments (``sim.impair_in``/``impair_out``, ``impair.py``) act on datagrams per peer, on wall
time. Frames sent inside :meth:`Endpoint.batch` (the bridge's plant advance, a lockstep step and
its re-send) leave as few datagrams as fit (up to :data:`MAX_DATAGRAM` bytes, frames whole, in
order) when ``impair_out`` does nothing; with an output impairment every frame stays its own
datagram (the impairment acts per message).

MAVLink 2 signing when ``sim.signing_key_file`` is set (``service/io/signing.py``: key file
checked, outgoing signed, timestamp persisted in ``sim.signing_state_dir`` or next to the key as
``KEYNAME.sim.timestamp``; incoming frames with a wrong signature or a replayed timestamp always
rejected, unsigned ones too when ``sim.require_signing``). Nothing here knows what a message means:
decoded messages go to ``on_message``.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable, Iterator
from dataclasses import asdict
from typing import Any

from pymavlink.dialects.v20 import ardupilotmega as mavlink

from auvftc.errors import CommandError
from auvftc.schema import SimConfig
from auvftc.service.io.signing import Signing, open_signing
from auvftc.sim_bridge.impair import DatagramDelayLine

MAX_PEERS = 16
MAX_DATAGRAM = 1472  # bytes of one batched datagram (an Ethernet MTU's UDP payload)


class _Writer:
    """File-like sink for pymavlink's ``MAVLink.send``: hands each packed frame on."""

    def __init__(self, sink: Callable[[bytes], None]):
        self.write = sink


class Endpoint(asyncio.DatagramProtocol):
    """UDP socket + MAVLink framing; ``send(msg)`` to every peer, ``on_message(msg)`` for each frame in."""

    def __init__(self, sc: SimConfig, on_message: Callable[[mavlink.MAVLink_message], None],
                 clock: Callable[[], float]):
        self.sc = sc
        self.on_message = on_message
        self.clock = clock
        self.frames_in = 0
        self.frames_out = 0  # frames packed (sent to every peer, or to none before the first peer)
        self.bad_frames = 0  # undecodable datagrams or frames
        self.peers: dict[tuple[str, int], int] = {}  # peer -> datagrams received from it
        self.impair_in = DatagramDelayLine(sc.impair_in, [sc.seed, 0])
        self.impair_out = DatagramDelayLine(sc.impair_out, [sc.seed, 1])
        if sc.require_signing and not sc.signing_key_file:
            raise CommandError("sim.require_signing is set but sim.signing_key_file is not")
        # one Signing for what we send and every per-datagram parser; its own timestamp file
        # (role "sim") so a service sharing the key file on this host keeps its own
        self.signing: Signing | None = None if not sc.signing_key_file else open_signing(
            sc.signing_key_file, state_dir=sc.signing_state_dir, allow_unsigned=not sc.require_signing,
            role="sim")
        self.tx = mavlink.MAVLink(_Writer(self._transmit), sc.system_id, sc.component_id)
        if self.signing is not None:
            self.signing.attach(self.tx)
        self.transport: asyncio.DatagramTransport | None = None
        self._batching = 0  # nesting depth of batch()
        self._pending: list[bytes] = []  # frames packed inside batch(), not yet sent

    async def open(self) -> tuple[str, int]:
        """Bind ``sim.bind:sim.port``; returns the bound address."""
        loop = asyncio.get_running_loop()
        try:
            self.transport, _ = await loop.create_datagram_endpoint(
                lambda: self, local_addr=(self.sc.bind, self.sc.port))
        except OSError as exc:
            raise CommandError(f"cannot bind udp {self.sc.bind}:{self.sc.port}: {exc.strerror or exc}") from None
        return self.address

    @property
    def address(self) -> tuple[str, int]:
        assert self.transport is not None
        host, port = self.transport.get_extra_info("sockname")[:2]
        return host, port

    def close(self) -> None:
        if self.transport is not None:
            self.transport.close()
        if self.signing is not None:
            self.signing.close()

    @property
    def signature_rejects(self) -> int:
        """Frames the signing check rejected (unsigned, bad signature, replay)."""
        return 0 if self.signing is None else sum(self.signing.rejects.values())

    def refresh_signing(self) -> None:
        """Persist the signing timestamp reservation (called at 1 Hz)."""
        if self.signing is not None:
            self.signing.refresh()

    def stats(self) -> dict[str, Any]:
        return {
            "frames_in": self.frames_in, "frames_out": self.frames_out,
            "peers": {f"{h}:{p}": count for (h, p), count in self.peers.items()},
            "impair_in": asdict(self.impair_in.stats), "impair_out": asdict(self.impair_out.stats),
            "signing": None if self.signing is None else self.signing.stats(),
        }

    # ------------------------------------------------------------------ output
    def send(self, msg: mavlink.MAVLink_message) -> None:
        self.tx.send(msg)  # packs (and signs), then calls _transmit

    @contextlib.contextmanager
    def batch(self) -> Iterator[None]:
        """Frames sent inside leave together at the end (module docstring); nests."""
        self._batching += 1
        try:
            yield
        finally:
            self._batching -= 1
            if not self._batching and self._pending:
                frames, self._pending = self._pending, []
                start, size = 0, 0
                for i, f in enumerate(frames):
                    if size + len(f) > MAX_DATAGRAM and i > start:
                        self._push(b"".join(frames[start:i]))
                        start, size = i, 0
                    size += len(f)
                self._push(b"".join(frames[start:]))

    def _transmit(self, buf: bytes) -> None:
        self.frames_out += 1
        if self._batching and self.impair_out.passthrough:
            self._pending.append(bytes(buf))
        else:
            self._push(bytes(buf))

    def _push(self, datagram: bytes) -> None:
        now = self.clock()
        for peer in self.peers:
            self.impair_out.push(now, (datagram, peer))
        self._drain_out(now)

    def _drain_out(self, now: float) -> None:
        if self.transport is None or self.transport.is_closing():
            return
        for buf, peer in self.impair_out.pop_due(now):
            self.transport.sendto(buf, peer)

    def drain(self, now: float) -> None:
        """Handle the datagrams the impairment lets through by now, send what is due."""
        for data, addr in self.impair_in.pop_due(now):
            self.handle_datagram(data, addr)
        self._drain_out(now)

    # ------------------------------------------------------------------ input
    def datagram_received(self, data: bytes, addr: tuple[str, int]) -> None:
        now = self.clock()
        self.impair_in.push(now, (data, addr))
        self.drain(now)

    def error_received(self, exc: Exception) -> None:
        """ICMP errors (a peer went away): nothing to do, peers stay until restart."""

    def handle_datagram(self, data: bytes, addr: tuple[str, int]) -> None:
        """Parse one datagram (its own parser: no state carried between datagrams)."""
        if addr not in self.peers and len(self.peers) >= MAX_PEERS:
            self.peers.pop(next(iter(self.peers)))
        self.peers[addr] = self.peers.get(addr, 0) + 1
        rx = mavlink.MAVLink(None, self.sc.system_id, self.sc.component_id)
        rx.robust_parsing = True
        if self.signing is not None:
            self.signing.attach(rx)
        try:
            msgs = rx.parse_buffer(data) or []
        except Exception:  # pymavlink raises various errors on malformed input: count, go on
            msgs = [mavlink.MAVLink_bad_data(bytearray(data), "unparseable")]
        if rx.buf_len() > 0:  # a frame cut short by the datagram's end
            self.bad_frames += 1
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                if "signature" not in str(m.reason):
                    self.bad_frames += 1
                continue
            self.frames_in += 1
            self.on_message(m)
