"""Surface radio between the leaders: MAVLink 2 ``MEDUSA_COORDINATION`` frames over UDP.

Wire format: one MAVLink 2 frame per datagram, signed with the fleet key when the link has
one (below), message ``MEDUSA_COORDINATION``
(id 43002, ``dialect/medusa.xml``) from system id = the sending leader, component 1:
``time_usec`` = the time of the value on the leaders' common clock [us] (``round(t * 1e6)``;
simulated time in SITL, GNSS time as UTC since the Unix epoch on hardware: see
:class:`~medusa_onboard.roles.core_io.NavSample`), ``gamma`` = the sender's centre-path
parameter [m, float32], ``pause_vote`` (extension, uint8) = 1 while the sender finds the
follower lost (:class:`~medusa_onboard.roles.leader_modes.LeaderModes`). A frame is 24 bytes (25
with a vote; 13 when every field is zero, MAVLink 2 truncating trailing zeros), 13 more
signed.

Who talks to whom:

- sim profile: each leader binds ``127.0.0.1:B + 10 sysid + 3`` and sends only to the
  world's radio relay at ``127.0.0.1:B + 3``; the relay forwards the datagram, unchanged,
  to the other leaders' radio ports after the mission's radio latency (or drops it with its
  loss probability), *before* sending the HIL_SENSOR of the frame at which it is due, so
  the receiver reads it in that frame;
- hardware profile: each leader sends straight to the other leaders' addresses.

Signing (``key``, the fleet key: :mod:`medusa_onboard.links.signing`): every frame sent is
signed by pymavlink's signer with link id = our sysid, its timestamps continuing across a
restart from ``tx_state`` (:meth:`RadioLink.save_signing_state`, called about once a second,
saves it); every frame received goes through our
:class:`~medusa_onboard.links.signing.FrameVerifier` (signature first, then its stream's
timestamp, kept in ``rx_state`` across restarts), and only an OK one is used: unsigned,
wrongly signed and replayed frames are counted and dropped, and a forged one never makes a
later good one fail. Without a key the link sends and takes unsigned frames (the daemon warns).

Reception is non-blocking and polled: :meth:`RadioLink.ready` reads every datagram waiting
in the socket and returns the coordination messages in arrival order. Only datagrams from
one of the ``peers`` (the addresses we send to, resolved at :meth:`RadioLink.open`; in SITL
the world's relay) are read further: any other sender is counted in ``not_peer`` and
dropped unparsed. Then the *frame* decides: a MEDUSA_COORDINATION frame from one of the
``accept`` system ids, validly signed when the link has a key, with finite values.
Everything else is counted and dropped, never raised: ``malformed`` (datagrams with bytes
that are not a valid MAVLink frame: garbage, bad CRC, truncation), ``foreign`` (valid frames
of another message), ``wrong_sysid`` (coordination frames from a system id not accepted),
``own_echo`` (our own frames heard back), ``unsigned`` / ``bad_signature`` / ``replay``
(refused by the verifier), ``invalid`` (non-finite gamma).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Collection, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.datagram import DatagramEndpoint, resolve
from medusa_onboard.links.signing import (
    FrameVerifier,
    Verdict,
    save_tx_timestamp,
    setup_signing,
)
from medusa_onboard.links.vehicle.base import MavParser, pack
from medusa_onboard.roles.core_io import RadioMessage

COORDINATION_MSGID: int = mavlink.MAVLINK_MSG_ID_MEDUSA_COORDINATION
RADIO_COMPID = 1
_UINT64_MAX = 2**64 - 1

Tap = Callable[[bytes], None]
"""Called with every valid MAVLink frame sent or received (e.g. the .tlog writer)."""


def time_to_usec(t: float) -> int:
    """Common-clock time [s] -> MAVLink ``time_usec`` [us], rounded; ValueError if not in
    range."""
    if not math.isfinite(t) or t < 0.0:
        raise ValueError(f"coordination time must be finite and >= 0, got {t!r}")
    us = round(t * 1e6)
    if us > _UINT64_MAX:
        raise ValueError(f"coordination time {t!r} s does not fit uint64 us")
    return us


def encode_coordination(mav: mavlink.MAVLink, msg: RadioMessage) -> bytes:
    """One MAVLink 2 frame for ``msg``, sent as ``mav``'s system (which must be ``msg.src``).

    Raises ValueError for a foreign ``src``, a negative or non-finite time, a non-finite
    gamma.
    """
    if msg.src != mav.srcSystem:
        raise ValueError(f"message src {msg.src} is not this link's sysid {mav.srcSystem}")
    if not math.isfinite(msg.gamma):
        raise ValueError(f"gamma must be finite, got {msg.gamma!r}")
    return pack(mav, mav.medusa_coordination_encode(time_to_usec(msg.t), float(msg.gamma),
                                                    int(msg.pause_vote)))


@dataclass(slots=True)
class RadioStats:
    """Counters of a :class:`RadioLink`, one increment per event."""

    sent: int = 0  # messages encoded and sent (each to every peer)
    datagrams_out: int = 0  # datagrams handed to the OS
    send_errors: int = 0  # sendto failures (no route, peer not up: ICMP)
    datagrams_in: int = 0  # datagrams read
    received: int = 0  # coordination messages returned by ready()
    not_peer: int = 0  # datagrams from an address that is not one of the peers
    malformed: int = 0  # datagrams holding bytes that are not a valid frame
    foreign: int = 0  # valid frames of other messages
    wrong_sysid: int = 0  # coordination frames from a system id not accepted
    own_echo: int = 0  # our own frames heard back
    signed_ok: int = 0  # coordination frames whose signature and timestamp passed
    unsigned: int = 0  # coordination frames refused: no signature (link with a key)
    bad_signature: int = 0  # ... refused: not signed with the fleet key (or altered)
    replay: int = 0  # ... refused: timestamp not newer than its stream's last one
    future: int = 0  # ... refused: timestamp more than 60 s ahead of our clock
    invalid: int = 0  # coordination frames with a non-finite gamma


class RadioLink:
    """The surface radio of leader ``sysid``: UDP socket bound to ``local``, sending every
    message to each of ``peers``.

    ``accept``: system ids whose coordination messages are returned (default: any but our
    own). ``tap`` receives every valid frame sent or received from a peer. ``key``: the
    fleet key (None: unsigned), ``rx_state`` / ``tx_state``: the verifier's and the
    signer's state files (None: kept in memory only). Call :meth:`open` first; it raises
    OSError if the socket cannot be bound, ValueError for a peer's host that cannot be
    resolved or a broken state file.
    """

    def __init__(
        self,
        sysid: int,
        local: tuple[str, int],
        peers: Sequence[tuple[str, int]],
        accept: Collection[int] | None = None,
        tap: Tap | None = None,
        key: bytes | None = None,
        rx_state: Path | None = None,
        tx_state: Path | None = None,
    ) -> None:
        if not 1 <= sysid <= 255:
            raise ValueError(f"sysid must be in 1..255, got {sysid}")
        self.sysid = sysid
        self.local = (local[0], int(local[1]))
        self.peers = tuple((h, int(p)) for h, p in peers)
        self.accept = None if accept is None else frozenset(accept)
        self.tap = tap
        self.stats = RadioStats()
        self.t_last_rx: float | None = None  # stamp of the last accepted message [s, common]
        self._mav = mavlink.MAVLink(None, sysid, RADIO_COMPID)
        self._parser = MavParser()
        self._udp = DatagramEndpoint(self.local, name="radio")
        self.key = key
        self.rx_state = rx_state
        self.tx_state = tx_state
        self.verifier: FrameVerifier | None = None  # built at open() when signed
        self._peer_addrs: frozenset[tuple[str, int]] = frozenset()

    @property
    def signed(self) -> bool:
        """True when the link signs and verifies (it has a key)."""
        return self.key is not None

    # ------------------------------------------------------------------ lifecycle
    def open(self) -> None:
        """Resolve the peers, load the signing state, bind the socket (non-blocking).
        Raises OSError (address in use, bad local host), ValueError (a peer that cannot be
        resolved, a broken state file)."""
        self._peer_addrs = frozenset(a for h, p in self.peers for a in resolve(h, p))
        if self.key is not None:
            # rewritten from a thread: an fsync per accepted frame (milliseconds) would
            # otherwise sit in the control frame (medusa_onboard.links.state_writer)
            self.verifier = FrameVerifier(self.key, self.rx_state, background=True)
            setup_signing(self._mav, self.key, self.sysid, self.tx_state)
        self._udp.open()

    def save_signing_state(self) -> bool:
        """Save the outgoing signing timestamp (about once a second; see
        :func:`~medusa_onboard.links.signing.save_tx_timestamp`). False if it could not be
        written; True, doing nothing, when there is nothing to save."""
        if self.key is None or self.tx_state is None or self.verifier is None:
            return True
        return save_tx_timestamp(self._mav, self.tx_state)

    def close(self) -> None:
        self._udp.close()
        if self.verifier is not None:
            self.verifier.close()  # the last accepted stamps on disk before the daemon ends

    @property
    def is_open(self) -> bool:
        return self._udp.is_open

    @property
    def local_address(self) -> tuple[str, int] | None:
        """(host, port) actually bound, once open."""
        return self._udp.local_address

    # ------------------------------------------------------------------ sending
    def send(self, msg: RadioMessage) -> int:
        """Send ``msg`` to every peer; returns the datagrams handed to the OS.

        Raises ValueError for a message this link cannot encode (see
        :func:`encode_coordination`); socket errors are counted, never raised.
        """
        frame = encode_coordination(self._mav, msg)
        self.stats.sent += 1
        if self.tap is not None:
            self.tap(frame)
        n = sum(self._udp.send_to(frame, peer) for peer in self.peers)
        self.stats.send_errors += len(self.peers) - n
        self.stats.datagrams_out += n
        return n

    # ------------------------------------------------------------------ receiving
    def ready(self) -> list[RadioMessage]:
        """Every coordination message waiting in the socket now (non-blocking)."""
        out: list[RadioMessage] = []
        for data, addr in self._udp.datagrams():
            self._on_datagram(data, addr, out)
        return out

    def _on_datagram(self, data: bytes, addr: tuple, out: list[RadioMessage]) -> None:
        st = self.stats
        st.datagrams_in += 1
        if (addr[0], addr[1]) not in self._peer_addrs:
            st.not_peer += 1
            return
        msgs, malformed = self._parser.parse_datagram(data)
        if malformed:
            st.malformed += 1
        for m in msgs:
            if self.tap is not None:
                self.tap(bytes(m.get_msgbuf()))
            src = m.get_srcSystem()
            if src == self.sysid:
                st.own_echo += 1
                continue
            if m.get_msgId() != COORDINATION_MSGID:
                st.foreign += 1
                continue
            if self.accept is not None and src not in self.accept:
                st.wrong_sysid += 1
                continue
            if self.verifier is not None:
                verdict = self.verifier.check(bytes(m.get_msgbuf()))
                if verdict is not Verdict.OK:
                    field = verdict.value  # unsigned, bad_signature, replay, malformed
                    setattr(st, field, getattr(st, field) + 1)
                    continue
                st.signed_ok += 1
            if not math.isfinite(m.gamma):
                st.invalid += 1
                continue
            msg = RadioMessage(src=src, gamma=float(m.gamma), t=m.time_usec / 1e6,
                               pause_vote=bool(m.pause_vote))
            self.t_last_rx = msg.t
            st.received += 1
            out.append(msg)

    def report(self) -> dict:
        """Counters and addresses (JSON-serialisable)."""
        rep: dict = asdict(self.stats)
        rep["local"] = list(self.local_address or self.local)
        rep["peers"] = [list(p) for p in self.peers]
        rep["signed"] = self.signed
        if self.verifier is not None:
            rep["state_save_errors"] = self.verifier.save_errors
        return rep
