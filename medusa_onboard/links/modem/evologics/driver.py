"""The EvoLogics S2C driver: packets as instant messages, timed on the modem's clock.

Connection. TCP to the modem's Ethernet port (9200) or its serial line
(:mod:`.transport`); at every (re)connection the driver writes and reads back the local
address, sound speed, source level and extended notifications (:mod:`.settings`), then
reads the modem clock (``AT?CLOCK``). A mismatch at the first connection is a
configuration error: :meth:`EvologicsModem.open` raises
:class:`~.settings.ModemSettingsError` (the daemon exits with the config code); on a
later reconnection it is logged, counted and retried with the back-off. A lost connection
(modem reboot, cable) is reopened with the back-off of ``reopen_initial``..``reopen_max``
and configured again; transmissions due meanwhile are dropped and counted.

Timing ``modem`` (``modem_clock``). The host <-> modem clock map (:mod:`.clock_map`) is
kept by an ``AT?CLOCK`` read every ``clock_period`` s. ``send(t_send, build,
t_send_modem=T)`` sends ``AT*SENDIMS`` for modem time ``T``: the modem starts the
transmission at exactly ``T``; without ``T`` it is the modem time of ``t_send`` by the
map, but never earlier than ``ims_lead`` after now. The command is written ``ims_lead``
before ``T``, with the payload of ``build(t_tx, T)`` (``t_tx`` = ``T`` on the host clock).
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
from dataclasses import asdict, dataclass, field

from medusa_onboard.common.clock import Clock
from medusa_onboard.links.modem.base import BuildFn, LinkReport, ReopeningDriver
from medusa_onboard.links.modem.configs import EvologicsModemConfig
from medusa_onboard.links.modem.evologics import at
from medusa_onboard.links.modem.evologics.clock_map import ClockMap
from medusa_onboard.links.modem.evologics.session import AtSession, CommandFailed
from medusa_onboard.links.modem.evologics.settings import (
    ModemSettingsError,
    configure,
    read_int,
)
from medusa_onboard.links.modem.evologics.transport import Transport, make_transport

log = logging.getLogger(__name__)

ON_TIME_US = 1000
"""A SENDEND within this of the IMS time asked is on time [µs]."""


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
        self.session.fail_all("driver closed")

    def drain(self) -> int:
        tr = self._transport
        return tr.read_now() if tr is not None else 0

    async def _supervise(self) -> None:
        cfg = self.cfg
        backoff = cfg.backoff()
        attempted = self._first_attempt
        assert attempted is not None
        ever_up = False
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
        while not lost.is_set():
            # on the vehicle clock: in lockstep SITL a read then goes out inside a frame,
            # as the driver's other commands do, and its round trip is one the host sees
            await self.clock.sleep_until(self.clock.now() + self.cfg.clock_period)
            try:
                await self._read_clock()
            except CommandFailed as e:
                self.counts["clock_read_failed"] += 1
                log.debug("EvoLogics clock read failed: %s", e)

    # ------------------------------------------------------------------ transmit
    async def send(self, t_send: float, build: BuildFn, *,
                   t_send_modem: float | None = None) -> None:
        """Schedule a transmission (see the module docstring); returns at once."""
        if self._closed:
            self._drop_tx("driver closed")
            return
        self._spawn(self._transmit(t_send, build, t_send_modem), "evologics-tx")

    async def _transmit(self, t_send: float, build: BuildFn, t_modem: float | None) -> None:
        cfg = self.cfg
        if not self.modem_clock:
            await self.clock.sleep_until(t_send)
            data = self._build(build, self.clock.now())
            flag = "noack" if cfg.destination == 255 else "ack"
            if data is not None and await self._command(at.SendIm(cfg.destination, data, flag)):
                self.counts["im_sent"] += 1
                self._sent(len(data))
            return
        cmap = self.clock_map
        if not cmap.known or self._transport is None:
            self._drop_tx(f"the modem at {cfg.where} is down")
            return
        floor = cmap.to_modem(self.clock.now()) + cfg.ims_lead
        t_ims = max(cmap.to_modem(t_send), floor) if t_modem is None else t_modem
        await self.clock.sleep_until(cmap.to_host(t_ims) - cfg.ims_lead)
        if t_ims <= cmap.to_modem(self.clock.now()):
            self._drop_tx(f"IMS for modem time {t_ims:.6f} s asked after that time")
            return
        data = self._build(lambda t: build(t, t_ims), cmap.to_host(t_ims))
        usec = at.s_to_us(t_ims)
        if data is not None and await self._command(at.SendIms(cfg.destination, data, usec)):
            self._ims_asked.append(usec)
            self.counts["ims_sent"] += 1
            self._sent(len(data))

    async def _command(self, cmd: at.CommandItem) -> bool:
        try:
            await self.session.request(cmd)
        except CommandFailed as e:
            self._drop_tx(str(e))
            return False
        return True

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

