"""The EvoLogics S2C driver: packets as instant messages, timed on the modem's clock.

Connection. TCP to the modem's Ethernet port (9200) or its serial line
(:mod:`.transport`), tried with the back-off for ``connect_timeout`` at start (a modem
still booting) before ``open`` returns with the link down; at every (re)connection the
driver writes and reads back the local address, sound speed, source level and extended
notifications (:mod:`.settings`), then reads the modem clock (``AT?CLOCK``). A mismatch
at the first connection is a configuration error: :meth:`EvologicsModem.open` raises
:class:`~.settings.ModemSettingsError` (the daemon exits with the config code); on a
later reconnection it is logged, counted and retried with the back-off. A lost connection
(modem reboot, cable), or a modem that fails three clock reads in a row on a connection
still open, is reopened with the back-off of ``reopen_initial``..``reopen_max`` and
configured again; transmissions due meanwhile are dropped and counted.

Timing ``modem`` (``modem_clock``). The host <-> modem clock map (:mod:`.clock_map`) is
kept by an ``AT?CLOCK`` read every ``clock_period`` s. ``send(t_send, build,
t_send_modem=T)`` sends ``AT*SENDIMS`` for modem time ``T``: the modem starts the
transmission at exactly ``T``; without ``T`` it is the modem time of ``t_send`` by the
map, but never earlier than ``ims_lead`` after now. ``ims_lead`` before ``T`` (at once,
inside ``send``, when that is already past: so in lockstep SITL the command leaves in the
frame that handed it over) the payload is built, ``build(t_tx, T)`` with ``t_tx`` = ``T``
on the host clock, and the command queued (written at once when no other is outstanding).
A ``RECVIMS`` becomes a packet with ``t_rx_modem`` = its reception start (the timestamp,
:func:`.at.reception_start_us`) and ``t_rx_start`` = the same on the host clock; a
``RECVIM`` uses the ``RECVEND`` that came just before it (same duration), or is dated
like in host timing. Each ``SENDEND`` of an IMS is checked against the time asked
(``ims_on_time`` / ``ims_off_time``, 1 ms), an ``EXPIREDIMS`` (asked too late) or a
``CANCELEDIMS`` is a dropped transmission.

Timing ``host`` (for comparison; ``modem_clock`` False). ``AT*SENDIM`` at ``t_send``
(with ``ack`` unless to broadcast); packets dated ``arrival - duration``, no
``t_rx_modem``; after each ``DELIVEREDIM`` the one-way propagation time ``AT?T`` is read
(``propagation_us`` in the report: a cross-check of the range).

The report (:class:`EvologicsReport`) adds the last RSSI and integrity, the clock map and
every counter (commands BUSY, retried and dropped, ERROR, OUT OF CONTEXT, timeouts, bad
lines by reason).
"""

from __future__ import annotations

import asyncio
import logging
from collections import Counter, deque
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

from medusa_onboard.common.clock import Clock
from medusa_onboard.links.modem.base import BuildFn, LinkReport, ReopeningDriver
from medusa_onboard.links.modem.configs import EvologicsModemConfig
from medusa_onboard.links.modem.evologics import at
from medusa_onboard.links.modem.evologics.clock_map import ClockMap
from medusa_onboard.links.modem.evologics.session import Answered, AtSession, CommandFailed
from medusa_onboard.links.modem.evologics.settings import (
    ModemSettingsError,
    configure,
    read_int,
)
from medusa_onboard.links.modem.evologics.transport import Transport, make_transport

log = logging.getLogger(__name__)

ON_TIME_US = 1000
"""A SENDEND within this of the IMS time asked is on time [µs]."""
SILENT_READS = 3
"""Clock reads failed in a row after which the connection is dropped and reopened."""


@dataclass
class EvologicsReport(LinkReport):
    """:class:`LinkReport` and what the S2C tells: ``rssi`` [dB] and ``integrity`` of the
    last reception, ``propagation_us`` of the last ``AT?T``, the clock map (``clock_offset``
    modem - host [s], ``clock_drift_ppm``, ``clock_uncertainty`` [s]) and ``counters``."""

    rssi: int | None = None
    integrity: int | None = None
    propagation_us: int | None = None
    clock_offset: float | None = None
    clock_drift_ppm: float | None = None
    clock_uncertainty: float | None = None
    counters: dict[str, int] = field(default_factory=dict)


class EvologicsModem(ReopeningDriver):
    """EvoLogics S2C modem in its AT command set (see the module docstring)."""

    cfg: EvologicsModemConfig
    modem_clock = True

    def __init__(self, cfg: EvologicsModemConfig, clock: Clock) -> None:
        super().__init__(cfg, clock)
        self.modem_clock = cfg.timing == "modem"
        self.clock_map = ClockMap()
        self.counts: Counter[str] = Counter()
        self.session = AtSession(cfg, clock, self._write, self._on_notification)
        self.settings_error: ModemSettingsError | None = None
        self._transport: Transport | None = None
        self._lost_exc: Exception | None = None
        self._rssi: int | None = None
        self._integrity: int | None = None
        self._propagation_us: int | None = None
        self._last_recv_end: at.RecvEnd | None = None
        self._ims_asked: deque[int] = deque(maxlen=32)

    # ------------------------------------------------------------------ lifecycle
    async def open(self) -> None:
        await super().open()
        if self.settings_error is not None:
            raise self.settings_error

    async def _release(self) -> None:
        tr, self._transport = self._transport, None
        if tr is not None:
            tr.close()
        self.session.fail_all("driver closed", cancel=self._closed)

    def drain(self) -> int:
        tr = self._transport
        return tr.read_now() if tr is not None else 0

    async def _supervise(self) -> None:
        cfg = self.cfg
        backoff = cfg.backoff()
        attempted = self._first_attempt
        assert attempted is not None
        ever_up = False
        loop = asyncio.get_running_loop()
        give_up = loop.time() + cfg.connect_timeout  # the first attempt's patience
        while not self._closed:
            lost = asyncio.Event()
            try:
                await self._connect(lost)
            except ModemSettingsError as e:
                await self._release()
                # at start the daemon reports it (and exits); later it is retried
                self._error(str(e), level=logging.DEBUG if not ever_up else logging.ERROR)
                if not ever_up:  # a configuration problem: the daemon stops
                    self.settings_error = e
                    attempted.set()
                    return
                attempted.set()
                await asyncio.sleep(backoff.next())
                continue
            except (OSError, ValueError, CommandFailed) as e:
                await self._release()
                self._error(f"cannot open the modem at {cfg.where}: {e}")
                if ever_up or loop.time() >= give_up:  # (at start: a modem still booting)
                    attempted.set()
                await asyncio.sleep(backoff.next())
                continue
            if ever_up:
                self._report.reopens += 1
                log.info("EvoLogics modem at %s: reconnected and configured", cfg.where)
            ever_up = True
            backoff.reset()
            self._report.up = True
            attempted.set()
            poll = self._spawn(self._poll_clock(lost), "evologics-clock")
            await lost.wait()
            poll.cancel()
            self._report.up = False
            if not self._closed:
                self._error(f"lost the modem at {cfg.where}: {self._lost_exc}")
                await asyncio.sleep(backoff.next())

    async def _connect(self, lost: asyncio.Event) -> None:
        def on_lost(exc: Exception | None) -> None:
            self._lost_exc = exc
            self._transport = None
            self.session.fail_all(f"connection lost: {exc}")
            lost.set()

        tr = make_transport(self.cfg, self._on_data, on_lost)
        await tr.open()
        self._transport = tr
        self.session.framer.clear()
        self.clock_map.reset()
        await configure(self.session, self.cfg)
        await self._read_clock()

    def _write(self, data: bytes) -> None:
        tr = self._transport
        if tr is None:
            raise CommandFailed("not connected")
        tr.write(data)

    def _on_data(self, data: bytes) -> None:
        self.session.feed(data, self.clock.now())

    # ------------------------------------------------------------------ the clock
    async def _read_clock(self) -> None:
        value, text, t_sent, t_recv = await read_int(self.session, "CLOCK")
        if value is None or value < 0:
            self.counts["clock_bad"] += 1
            raise CommandFailed(f"AT?CLOCK answered {text!r}, not microseconds")
        if self.clock_map.add(t_sent, t_recv, at.us_to_s(value)):
            self.counts["clock_reads"] += 1

    async def _poll_clock(self, lost: asyncio.Event) -> None:
        """Read the clock every ``clock_period``; :data:`SILENT_READS` failed reads in a
        row (a modem that stopped answering on a connection still open) drop the
        connection, which the supervisor then reopens."""
        failed = 0
        while not lost.is_set():
            # on the vehicle clock: in lockstep SITL a read then goes out inside a frame,
            # as the driver's other commands do, and its round trip is one the host sees
            await self.clock.sleep_until(self.clock.now() + self.cfg.clock_period)
            try:
                await self._read_clock()
                failed = 0
            except CommandFailed as e:
                failed += 1
                self.counts["clock_read_failed"] += 1
                log.debug("EvoLogics clock read failed: %s", e)
                tr = self._transport
                if failed >= SILENT_READS and tr is not None:
                    tr.fail(OSError(f"{failed} clock reads in a row failed ({e})"))

    # ------------------------------------------------------------------ transmit
    async def send(self, t_send: float, build: BuildFn, *,
                   t_send_modem: float | None = None) -> None:
        """Schedule a transmission (see the module docstring). One that is due now is
        built and its command queued before this returns (lockstep determinism); a later
        one waits in a task."""
        if self._closed:
            self._drop_tx("driver closed")
            return
        if not self.modem_clock:
            if t_send <= self.clock.now():
                self._hand_im(build)
            else:
                self._spawn(self._later(t_send, lambda: self._hand_im(build)), "evologics-tx")
            return
        cmap = self.clock_map
        if not cmap.known or self._transport is None:
            self._drop_tx(f"the modem at {self.cfg.where} is down")
            return
        lead = self.cfg.ims_lead
        floor = cmap.to_modem(self.clock.now()) + lead
        t_ims = max(cmap.to_modem(t_send), floor) if t_send_modem is None else t_send_modem
        t_hand = cmap.to_host(t_ims) - lead
        if t_hand <= self.clock.now():
            self._hand_ims(t_ims, build)
        else:
            self._spawn(self._later(t_hand, lambda: self._hand_ims(t_ims, build)),
                        "evologics-tx")

    async def _later(self, t: float, hand: Callable[[], None]) -> None:
        await self.clock.sleep_until(t)
        hand()

    def _hand_ims(self, t_ims: float, build: BuildFn) -> None:
        """Build now and queue ``AT*SENDIMS`` for modem time ``t_ims`` [s]."""
        cmap = self.clock_map
        if t_ims < cmap.to_modem(self.clock.now()) - cmap.uncertainty:  # past for certain
            self._drop_tx(f"IMS for modem time {t_ims:.6f} s asked after that time")
            return
        data = self._build(lambda t: build(t, t_ims), cmap.to_host(t_ims))
        if data is None:
            return
        usec = at.s_to_us(t_ims)
        cmd = at.SendIms(self.cfg.destination, data, usec)
        first = self.session.submit(cmd)  # written now if the modem is idle
        self._spawn(self._complete(cmd, first, "ims_sent", usec), "evologics-tx")

    def _hand_im(self, build: BuildFn) -> None:
        """Build now and queue ``AT*SENDIM`` (host timing)."""
        data = self._build(build, self.clock.now())
        if data is None:
            return
        dst = self.cfg.destination
        cmd = at.SendIm(dst, data, "noack" if dst == 255 else "ack")
        first = self.session.submit(cmd)  # written now if the modem is idle
        self._spawn(self._complete(cmd, first, "im_sent", None), "evologics-tx")

    async def _complete(self, cmd: at.SendIm | at.SendIms, first: asyncio.Future[Answered],
                        what: str, usec: int | None) -> None:
        try:
            await self.session.request(cmd, first)
        except CommandFailed as e:
            self._drop_tx(str(e))
            return
        if usec is not None:
            self._ims_asked.append(usec)
        self.counts[what] += 1
        self._sent(len(cmd.data))

    # ------------------------------------------------------------------ receive
    def _on_notification(self, item: at.OutputItem, t: float) -> None:
        c = self.counts
        if isinstance(item, at.RecvIms):
            c["rx_ims"] += 1
            self._rx(item.data, item.duration_us, item.rssi, item.integrity, t,
                     at.reception_start_us(item))
        elif isinstance(item, at.RecvIm | at.RecvPbm):
            c["rx_im" if isinstance(item, at.RecvIm) else "rx_pbm"] += 1
            end = self._last_recv_end
            start = (at.reception_start_us(end)
                     if end is not None and end.duration_us == item.duration_us else None)
            self._rx(item.data, item.duration_us, item.rssi, item.integrity, t, start)
        elif isinstance(item, at.RecvEnd):
            self._last_recv_end = item
            self._rssi, self._integrity = item.rssi, item.integrity
        elif isinstance(item, at.ImReport):
            self._im_report(item)
        elif isinstance(item, at.SendEnd):
            c["send_end"] += 1
            if item.kind == "ims":
                off = min((abs(item.timestamp_us - u) for u in self._ims_asked), default=None)
                c["ims_on_time" if off is not None and off <= ON_TIME_US else "ims_off_time"] += 1
        else:
            c[type(item).__name__.lower()] += 1

    def _rx(self, data: bytes, duration_us: int, rssi: int, integrity: int, t: float,
            start_us: int | None) -> None:
        self._rssi, self._integrity = rssi, integrity
        self._last_recv_end = None
        if self.modem_clock and start_us is not None and self.clock_map.known:
            t_rx_modem: float | None = at.us_to_s(start_us)
            t_rx_start = min(t, self.clock_map.to_host(at.us_to_s(start_us)))
        else:
            t_rx_modem = None
            t_rx_start = t - at.us_to_s(duration_us)
        self._received(t_rx_start, data, t_available=t, t_rx_modem=t_rx_modem)

    def _im_report(self, item: at.ImReport) -> None:
        self.counts[f"{item.event}{item.kind}".lower()] += 1
        if item.event in ("EXPIRED", "CANCELED"):
            self._drop_tx(f"the modem reported {item.event}{item.kind},{item.dst}")
        elif item.event == "DELIVERED" and item.kind == "IM":
            self._spawn(self._read_propagation(), "evologics-ptime")

    async def _read_propagation(self) -> None:
        try:
            value, text, _, _ = await read_int(self.session, "T")
        except CommandFailed as e:
            self.counts["ptime_failed"] += 1
            log.debug("EvoLogics AT?T failed: %s", e)
            return
        if value is None:
            self.counts["ptime_bad"] += 1
            return
        self.counts["ptime_reads"] += 1
        self._propagation_us = value
        log.debug("EvoLogics AT?T: %d us (%.2f m at %d m/s)", value,
                  at.us_to_s(value) * self.cfg.sound_speed, self.cfg.sound_speed)

    # ------------------------------------------------------------------ report
    def report(self) -> EvologicsReport:
        cmap = self.clock_map
        counters: Counter[str] = Counter(self.counts)
        counters.update(self.session.stats)
        counters.update({f"bad_line_{k}": v for k, v in self.session.framer.dropped.items()})
        counters["bad_lines"] = sum(self.session.framer.dropped.values())
        known = cmap.known
        return EvologicsReport(
            **asdict(super().report()), rssi=self._rssi, integrity=self._integrity,
            propagation_us=self._propagation_us,
            clock_offset=cmap.offset if known else None,
            clock_drift_ppm=cmap.drift * 1e6 if known else None,
            clock_uncertainty=cmap.uncertainty if known else None,
            counters=dict(counters),
        )

