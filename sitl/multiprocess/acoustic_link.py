"""World side of the SITL acoustic modem: a UDP endpoint on loopback for the vehicles.

The vehicles run ``medusa_onboard.links.modem.simulated.SimulatedModem``; the wire format is
described there (hello ``'<B'``, transmission ``'<Bd'`` + frame, delivery ``'<dd'`` +
frame, welcome = delivery header without a frame). A plain non-blocking socket, called
from the world's lockstep loop, so the world decides exactly when datagrams are read:

    for sysid, t_send, frame in link.submissions():   # drained each frame
        channel.transmit(t_send, sysid, frame, positions)
    for d in channel.poll(t):
        link.deliver(d)

(:meth:`AcousticLinkServer.pump` does exactly that.) Without a run token a vehicle's
address is learnt from its hello or from any of its transmissions. With one (``token``,
``medusa-sitl run`` gives every daemon it starts the same fresh one), only a hello holding
the token binds a sysid to an address (``bad_hello`` otherwise), and a transmission is
taken only from the address its sysid is bound to (``not_bound`` otherwise): another local
process can no longer claim a vehicle and receive its deliveries. At most
:data:`MAX_DATAGRAMS_PER_CALL` datagrams are read per :meth:`AcousticLinkServer.submissions`
(a flood waits in the socket, and the kernel drops what does not fit); malformed datagrams
(wrong size, unknown sysid, non-finite time) are counted and dropped, never raised.

Emulated modems (:mod:`sitl.emulator`, ``[sitl] modem = "evologics"``) join with their own
hello (:mod:`sitl.emulator.wire`) and are lockstep participants: :meth:`AcousticLinkServer.
phase` sends them a TICK or a COLLECT and waits for every ack (datagrams read meanwhile are
kept for :meth:`~AcousticLinkServer.submissions`); their deliveries and transmissions are
in world time (the modem keeps its own clock), and :meth:`~AcousticLinkServer.is_emulator`
tells the world which nodes they are. A mission with simulated modems only never sees any
of this: no phase is sent and the path of a datagram is the one it always was.
"""

from __future__ import annotations

import hmac
import logging
import math
import select
import struct
import time
from collections.abc import Callable, Collection, Mapping
from dataclasses import dataclass, fields

from medusa_onboard.links.datagram import DatagramEndpoint
from medusa_onboard.links.modem.simulated import TOKEN_HELLO
from sitl.emulator import wire
from sitl.physics.channel import AcousticChannel, Delivery

log = logging.getLogger(__name__)

HELLO = struct.Struct("<B")  # sysid
TX_HEADER = struct.Struct("<Bd")  # sysid, t_send [s]
RX_HEADER = struct.Struct("<dd")  # t_rx_start [s], t_deliver [s]
_WELCOME = RX_HEADER.pack(0.0, 0.0)
MAX_DATAGRAMS_PER_CALL = 1024


@dataclass(slots=True)
class LinkServerStats:
    """Counters of the world's acoustic endpoint."""

    hellos: int = 0
    submissions: int = 0
    deliveries: int = 0
    malformed: int = 0  # dropped: wrong size, unknown sysid, non-finite time
    bad_hello: int = 0  # hellos without the run's token (a token is set): ignored
    not_bound: int = 0  # transmissions from an address no good hello bound: dropped
    rejected: int = 0  # submissions the channel refused (pump only)
    phases: int = 0  # TICK / COLLECT exchanges with the emulated modems
    stray_acks: int = 0  # acks of an emulator for no phase being waited for
    undeliverable: int = 0  # deliveries to a vehicle whose address is unknown
    send_errors: int = 0

    def as_dict(self) -> dict[str, int]:
        return {f.name: getattr(self, f.name) for f in fields(self)}


class AcousticLinkServer:
    """UDP endpoint of the world's acoustic channel on ``127.0.0.1:port`` (0: ephemeral,
    see :attr:`port`). Only sysids that are nodes of ``channel`` are accepted; ``token``:
    the run's token (None: any hello is taken, see the module docstring)."""

    def __init__(self, channel: AcousticChannel, port: int, host: str = "127.0.0.1",
                 token: bytes | None = None) -> None:
        if host != "127.0.0.1":
            raise ValueError("the SITL acoustic link listens on 127.0.0.1 only")
        self.token = token
        self.channel = channel
        self.stats = LinkServerStats()
        self._nodes = frozenset(channel.nodes)
        self._addr: dict[int, tuple[str, int]] = {}
        self._emulators: set[int] = set()
        self._held: list[tuple[bytes, tuple[str, int]]] = []  # read while waiting for acks
        self._acks: set[tuple[int, int, int]] = set()  # (sysid, phase code, seq)
        self._udp = DatagramEndpoint((host, port), name="acoustic link").open()

    @property
    def port(self) -> int:
        """The UDP port actually bound."""
        return self._udp.local_address[1]

    def fileno(self) -> int:
        """The socket, e.g. for ``loop.add_reader`` in a real-time world."""
        return self._udp.fileno()

    def addresses(self) -> dict[int, tuple[str, int]]:
        """Known vehicle addresses by sysid."""
        return dict(self._addr)

    def is_emulator(self, sysid: int) -> bool:
        """True when ``sysid``'s modem is an emulator (it said so in its hello)."""
        return sysid in self._emulators

    def close(self) -> None:
        self._udp.close()

    def _datagrams(self):
        """The datagrams kept while waiting for acks, then those in the socket now."""
        held, self._held = self._held, []
        yield from held
        yield from self._udp.datagrams()

    # ------------------------------------------------------------------ vehicle -> world
    def submissions(self) -> list[tuple[int, float, bytes]]:
        """Every transmission received since the last call, as (sysid, t_send, frame),
        sorted by (t_send, sysid) so the channel sees the same order whatever order the
        vehicles' datagrams arrived in. Hellos are answered with a welcome here."""
        out: list[tuple[int, int, float, bytes]] = []  # (sysid, arrival, t_send, frame)
        for k, (data, addr) in enumerate(self._datagrams()):
            if k >= MAX_DATAGRAMS_PER_CALL:
                break
            n = len(data)
            if data[:1] == b"\0" and (wire.is_emu_hello(data) or wire.is_ack(data)):
                self._control(data, addr)
                continue
            if n == HELLO.size or (n == TOKEN_HELLO.size and data[0] == 0):
                self._hello(data, addr)
                continue
            if n <= TX_HEADER.size:
                self.stats.malformed += 1
                continue
            sysid, t_send = TX_HEADER.unpack_from(data)
            if sysid not in self._nodes or not math.isfinite(t_send):
                self.stats.malformed += 1
                continue
            if self.token is not None:
                if self._addr.get(sysid) != addr:
                    self.stats.not_bound += 1
                    continue
            else:
                self._learn(sysid, addr)
            self.stats.submissions += 1
            out.append((sysid, len(out), t_send, data[TX_HEADER.size :]))
        out.sort(key=lambda s: (s[2], s[0], s[1]))
        return [(sysid, t_send, frame) for sysid, _, t_send, frame in out]

    def _hello(self, data: bytes, addr: tuple[str, int]) -> None:
        """A hello (``'<B'``, or ``TOKEN_HELLO``): bind its sysid to ``addr`` and welcome it,
        if its sysid is a node and (with a run token) it holds the token."""
        if len(data) == HELLO.size:
            sysid, token = data[0], None
        else:
            _, sysid, token = TOKEN_HELLO.unpack(data)
        if sysid not in self._nodes:
            self.stats.malformed += 1
            return
        if self.token is not None and (token is None
                                       or not hmac.compare_digest(token, self.token)):
            self.stats.bad_hello += 1
            return
        self._learn(sysid, addr)
        self.stats.hellos += 1
        self._send(_WELCOME, addr)

    def _control(self, data: bytes, addr: tuple[str, int]) -> None:
        """An emulator's hello (as :meth:`_hello`, and the node becomes an emulator) or an
        ack (remembered for :meth:`phase`; from an unbound address: ``not_bound``)."""
        if wire.is_ack(data):
            _, sysid, code, seq = wire.ACK.unpack(data)
            if self._addr.get(sysid) != addr:
                self.stats.not_bound += 1
            else:
                self._acks.add((sysid, code, seq))
            return
        _, sysid, token, _ = wire.EMU_HELLO.unpack(data)
        if sysid not in self._nodes:
            self.stats.malformed += 1
            return
        if self.token is not None and not hmac.compare_digest(token, self.token):
            self.stats.bad_hello += 1
            return
        self._emulators.add(sysid)
        self._learn(sysid, addr)
        self.stats.hellos += 1
        self._send(_WELCOME, addr)

    def wait_emulators(self, sysids: set[int], timeout: float,
                       idle: Callable[[], None] | None = None) -> set[int]:
        """Read hellos until every one of ``sysids`` has joined as an emulator or
        ``timeout`` [s, wall] passed; the sysids still missing. Transmissions read
        meanwhile are kept for :meth:`submissions`. ``idle`` is called every 0.25 s."""
        deadline = time.monotonic() + timeout
        while not sysids <= self._emulators:
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            self._read_control(min(remaining, 0.25))
            if idle is not None:
                idle()
        return sysids - self._emulators

    def phase(self, which: bytes, seq: int, t: float, t_next: float, sysids: Collection[int],
              timeout: float, idle: Callable[[], None] | None = None) -> set[int]:
        """Send phase ``which`` (:data:`~sitl.emulator.wire.TICK` or ``COLLECT``) of frame
        ``t`` [s] to the emulators ``sysids`` and wait for their acks, at most ``timeout``
        [s, wall]; the sysids that did not ack. ``idle`` is called every 0.25 s of waiting."""
        code = wire.PHASE_CODES[which]
        msg = wire.phase(which, seq, t, t_next)
        waiting = {i for i in sysids if i in self._emulators}
        for i in waiting:
            self._send(msg, self._addr[i])
        self.stats.phases += 1
        t0 = last_idle = time.monotonic()
        while True:
            waiting = {i for i in waiting if (i, code, seq) not in self._acks}
            now = time.monotonic()
            if not waiting or now >= t0 + timeout:
                break
            self._read_control(min(t0 + timeout - now, 0.25))
            if idle is not None and time.monotonic() - last_idle >= 0.25:
                last_idle = time.monotonic()
                idle()
        self.stats.stray_acks += sum(1 for a in self._acks if a[2] != seq)
        self._acks.clear()
        return waiting

    def _read_control(self, timeout: float) -> None:
        """Wait up to ``timeout`` [s] for the socket, then take its hellos and acks and
        keep every other datagram (in order) for :meth:`submissions`."""
        ready, _, _ = select.select([self._udp.fileno()], [], [], max(0.0, timeout))
        if not ready:
            return
        for data, addr in self._udp.datagrams():
            if data[:1] == b"\0" and (wire.is_emu_hello(data) or wire.is_ack(data)):
                self._control(data, addr)
            else:
                self._held.append((data, addr))

    def _learn(self, sysid: int, addr: tuple[str, int]) -> None:
        if self._addr.get(sysid) != addr:
            if sysid in self._addr:
                log.info("acoustic link: vehicle %d moved to %s:%d", sysid, *addr)
            self._addr[sysid] = addr

    # ------------------------------------------------------------------ world -> vehicle
    def deliver(self, delivery: Delivery, clock_offset: float = 0.0) -> bool:
        """Send ``delivery`` to its dst vehicle, its times on that vehicle's clock (world
        time plus ``clock_offset`` [s], a ``clock_jump``); False (counted) if its address
        is unknown or the send failed."""
        addr = self._addr.get(delivery.dst)
        if addr is None:
            self.stats.undeliverable += 1
            return False
        if delivery.dst in self._emulators:
            clock_offset = 0.0  # an emulated modem keeps its own clock: world time to it
        header = RX_HEADER.pack(delivery.t_rx_start + clock_offset,
                                delivery.t_deliver + clock_offset)
        ok = self._send(header + delivery.frame, addr)
        if ok:
            self.stats.deliveries += 1
        return ok

    def _send(self, datagram: bytes, addr: tuple[str, int]) -> bool:
        if self._udp.send_to(datagram, addr):
            return True
        self.stats.send_errors += 1
        return False

    # ------------------------------------------------------------------ one lockstep frame
    def pump(self, t: float, positions: Mapping[int, tuple[float, float]]) -> list[Delivery]:
        """One world frame at simulated time ``t`` [s]: put every submission on the
        channel (vehicle positions NED [m] now), then deliver what the channel has for
        ``t``. A submission the channel refuses (too late) is counted in ``rejected``."""
        for sysid, t_send, frame in self.submissions():
            try:
                self.channel.transmit(t_send, sysid, frame, positions)
            except ValueError as e:
                self.stats.rejected += 1
                log.warning("acoustic link: transmission of %d at %.3f s refused: %s",
                            sysid, t_send, e)
        out = self.channel.poll(t)
        for d in out:
            self.deliver(d)
        return out
