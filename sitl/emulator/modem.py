"""One EvoLogics S2C modem, emulated: a pure state machine on a given (world) time.

Commands in (typed items of the one AT grammar, ``medusa_onboard.links.modem.evologics``,
with the world time they arrived at), answers and notifications out (items, each due at a
world time), transmissions out (:mod:`sitl.emulator.air` frames with their world start
time), receptions in (frames the channel delivered, with their world reception start).
No I/O: the shells (:mod:`sitl.emulator.lockstep`, :mod:`sitl.emulator.realtime`) move the
bytes. Every time the host reads is on the modem's own clock (:mod:`sitl.emulator.clock`),
in microseconds:

* as the grammar defines them (``medusa_onboard.links.modem.evologics.at``): ``RECVIMS``'
  and ``RECVEND``'s ``timestamp`` is the START of the reception, ``duration`` its length;
  ``AT*SENDIMS,..,<usec>,..`` STARTS the transmission when the clock reads ``usec`` (an
  empty field: now), and ``SENDEND`` reports that start and the airtime;
* ``AT?CLOCK`` reads the clock; ``AT?T`` the one-way propagation time of the last
  acknowledged IM [µs] (the ack is acoustic: the addressed modem answers over the channel,
  and tells in it how long it held the IM, so that the sender can take that off).

Modelled misuse: ``BUSY DELIVERING`` for a send while an acknowledged IM waits for its ack,
``BUSY TRANSMITTING`` while a transmission is on the air or an IMS is scheduled; ``ERROR
WRONG FORMAT`` for a bad value (address, source level, sound speed, an unknown setting);
``ERROR IMS TIME PASSED`` for an ``AT*SENDIMS`` whose time has passed; ``ERROR OUT OF
CONTEXT`` for ``AT?T`` before any acknowledged exchange and for ``ATO`` in command-only
mode. Data mode (the power-up mode with ``data_mode``, as a real S2C ships; never with
``command_only``): commands come escaped (the grammar frames them); ``ATC`` switches to
command mode, ``ATO`` back; raw burst data is counted and dropped (bursts are not
emulated). Resets: ``ATZ0`` reboots (the
connection drops, the clock starts again from 0, nothing is heard or answered for
``boot_time``), ``ATZ1`` drops everything queued (IMs, a scheduled IMS, the propagation
time), ``ATZ2``..``ATZ4`` drop the queued instant messages (bursts are not emulated).
"""

from __future__ import annotations

import heapq
import math
import struct
from collections.abc import Callable
from dataclasses import dataclass, field, replace

from medusa_onboard.links.modem.evologics import at
from medusa_onboard.links.modem.evologics import at_items as it
from sitl.emulator import air
from sitl.emulator.clock import ModemClock

HOLD = struct.Struct("<I")  # an ack's payload: how long the IM was held [µs, its clock]
RSSI_AT_1M = -40  # [dB] RSSI at 1 m at the highest source level (level 0)
LEVEL_STEP = 6  # [dB] per source level step (AT!L 0..3, 0 the loudest)
INTEGRITY_OK, INTEGRITY_BAD = 100, 30
SETTINGS = ("AL", "CA", "L", "ZX")


@dataclass
class ModemSettings:
    """What ``AT!``/``AT@`` set and ``AT?`` reads back."""

    address: int = 1  # AL
    sound_speed: int = 1500  # CA [m/s]
    source_level: int = 3  # L: 0 (loudest) .. 3
    extended: bool = False  # ZX: extended notifications (SENDSTART, SENDEND, RECV*)


@dataclass
class ModemStats:
    commands: int = 0
    busy: int = 0
    errors: int = 0
    sent: int = 0
    heard: int = 0
    not_for_us: int = 0  # addressed to another modem
    burst_dropped: int = 0  # raw data-mode bytes (bursts are not emulated)
    reboots: int = 0


@dataclass(order=True)
class _Event:
    t: float
    n: int
    run: Callable[[], None] = field(compare=False)


class S2CModem:
    """One emulated modem (see the module docstring). ``airtime(n)`` [s] of an ``n``-byte
    payload (the channel's); ``boot_time`` and ``ack_timeout`` [s, world]."""

    def __init__(self, settings: ModemSettings, clock: ModemClock,
                 airtime: Callable[[int], float], *, command_only: bool = True,
                 data_mode: bool = False, boot_time: float = 3.0,
                 ack_timeout: float = 3.0) -> None:
        self.defaults = ModemSettings(**vars(settings))
        self.s = settings
        self.clock = clock
        self.airtime = airtime
        self.command_only = command_only
        self.boot_time = boot_time
        self.ack_timeout = ack_timeout
        self.stats = ModemStats()
        self.generation = 0  # +1 at every reboot: the shell drops the host's connection
        self.power_up_data_mode = data_mode and not command_only
        self.data_mode = self.power_up_data_mode
        self._out: list[tuple[float, int, it.OutputItem]] = []  # (due, n, item)
        self._tx: list[tuple[float, bytes]] = []  # (world start, frame) not yet taken
        self._events: list[_Event] = []
        self._n = 0
        self._on_air_until = -math.inf  # [s, world]
        self._ims_at: float | None = None  # [s, world] a scheduled IMS's start
        self._awaiting: tuple[int, float, int] | None = None  # (dst, tx start, timeout n)
        self._ptime_us: int | None = None
        self._booting_until = -math.inf
        self._now = -math.inf

    # ------------------------------------------------------------------ host side
    def command(self, t: float, cmd: it.CommandItem | str) -> None:
        """The host's command ``cmd`` arrived at world time ``t`` [s]; a ``str`` is a line
        the grammar rejected (its reason): answered ``ERROR WRONG FORMAT``."""
        self.advance(t)
        if self.booting(t):
            return  # nobody listens while it boots (the shell has dropped the host anyway)
        if isinstance(cmd, str):
            self.stats.errors += 1
            self._say(t, it.Error("WRONG FORMAT"))
            return
        if isinstance(cmd, it.RawData):
            self.stats.burst_dropped += len(cmd.data)
            return
        if isinstance(cmd, it.GuardEscape):
            self.data_mode = False
            self._say(t, it.Ok())
            return
        self.stats.commands += 1
        answer = self._answer(t, cmd)
        if answer is not None:  # data mode echoes the request it answers
            answer = replace(answer, request=at.request_tag(cmd))
        if isinstance(answer, it.Busy):
            self.stats.busy += 1
        elif isinstance(answer, it.Error):
            self.stats.errors += 1
        if answer is not None:
            self._say(t, answer)

    def _answer(self, t: float, cmd: it.CommandItem) -> it.AnswerItem | None:
        if isinstance(cmd, it.SendIm | it.SendIms):
            return self._send(t, cmd)
        if isinstance(cmd, it.Read):
            return self._read(t, cmd.key)
        if isinstance(cmd, it.Write):
            return self._write(cmd)
        if isinstance(cmd, it.Reset):
            return self._reset(t, cmd.level)
        if isinstance(cmd, it.Command):
            if cmd.name == "C":
                self.data_mode = False
            elif cmd.name == "O":
                if self.command_only:
                    return it.Error("OUT OF CONTEXT")
                self.data_mode = True
            return it.Ok()
        return it.Error("NOT SUPPORTED")  # PBM and bursts are not emulated

    def _read(self, t: float, key: str) -> it.AnswerItem:
        s = self.s
        if key == "CLOCK":
            return it.Value(str(self.clock.us(t)))
        if key == "T":
            if self._ptime_us is None:
                return it.Error("OUT OF CONTEXT")
            return it.Value(str(self._ptime_us))
        values = {"AL": s.address, "CA": s.sound_speed, "L": s.source_level,
                  "ZX": int(s.extended)}
        if key not in values:
            return it.Error("WRONG FORMAT")
        return it.Value(str(values[key]))

    def _write(self, cmd: it.Write) -> it.AnswerItem:
        s, v = self.s, cmd.value
        if not v.isdigit():
            return it.Error("WRONG FORMAT")
        n = int(v)
        if cmd.key == "AL" and cmd.sigil == "!" and 1 <= n <= 254:
            s.address = n
        elif cmd.key == "CA" and cmd.sigil == "!" and 1300 <= n <= 1700:
            s.sound_speed = n
        elif cmd.key == "L" and cmd.sigil == "!" and 0 <= n <= 3:
            s.source_level = n
        elif cmd.key == "ZX" and n in (0, 1):
            s.extended = bool(n)
        else:
            return it.Error("WRONG FORMAT")
        return it.Ok()

    def _reset(self, t: float, level: int) -> it.AnswerItem:
        if level == 0:
            self.reboot(t)  # its OK is the last line the host gets before the link drops
            return it.Ok()
        self._drop_queued()
        if level == 1:
            self._ptime_us = None
        return it.Ok()

    def _drop_queued(self) -> None:
        """Forget the scheduled IMS and an IM awaiting its ack (nothing on the air)."""
        if self._ims_at is not None:
            self._tx = [tx for tx in self._tx if tx[0] != self._ims_at]
            self._ims_at = None
        self._awaiting = None

    # ------------------------------------------------------------------ sending
    def _send(self, t: float, cmd: it.SendIm | it.SendIms) -> it.AnswerItem:
        if self._awaiting is not None:
            return it.Busy("DELIVERING")
        if t < self._on_air_until or self._ims_at is not None:
            return it.Busy("TRANSMITTING")
        if not cmd.data or len(cmd.data) > it.IM_MAX_PAYLOAD or cmd.dst == self.s.address:
            return it.Error("WRONG FORMAT")
        if isinstance(cmd, it.SendIms):
            start = t if cmd.usec is None else self.clock.world_of_us(cmd.usec)
            if start < t - 1e-9:
                return it.Error("IMS TIME PASSED")
            self._ims_at = max(start, t)
            self._transmit(self._ims_at, air.IMS, cmd.dst, False, cmd.data, cmd.usec)
        else:
            ack = cmd.flag == "ack"
            self._transmit(t, air.IM, cmd.dst, ack and cmd.dst != air.BROADCAST, cmd.data)
        return it.Ok()

    def _transmit(self, start: float, kind: int, dst: int, ack: bool, data: bytes,
                  start_us: int | None = None) -> None:
        """Put a frame on the air at world time ``start`` [s] (``start_us`` on our clock
        when the host gave it): queued for the shell, its notifications scheduled, an ack
        awaited when asked."""
        level = self.s.source_level
        frame = air.AirFrame(kind, self.s.address, dst, ack, start, data, level=level).encode()
        self._tx.append((start, frame))
        dur = self.airtime(len(data))
        end = start + dur
        name = air.KINDS[kind]
        dur_us = round(dur * 1e6)
        self.stats.sent += 1

        def started() -> None:
            self._on_air_until = end
            if kind == air.IMS:
                self._ims_at = None
            if self.s.extended:
                self._say(start, it.SendStart(dst, name, dur_us, 0))

        self._at(start, started)
        if self.s.extended:
            stamp = self.clock.us(start) if start_us is None else start_us
            self._at(end, lambda: self._say(end, it.SendEnd(dst, name, stamp, dur_us)))
        if ack:
            n = self._at(end + self.ack_timeout, lambda: self._ack_timeout(dst))
            self._awaiting = (dst, start, n)

    def _ack_timeout(self, dst: int) -> None:
        if self._awaiting is not None and self._awaiting[0] == dst:
            self._awaiting = None
            self._say(self._now, it.ImReport("FAILED", "IM", dst))

    def transmissions(self, before: float) -> list[tuple[float, bytes]]:
        """Every frame (world start [s], bytes) that starts before ``before``, taken."""
        due = sorted(tx for tx in self._tx if tx[0] < before)
        self._tx = [tx for tx in self._tx if tx[0] >= before]
        return due

    # ------------------------------------------------------------------ receiving
    def heard(self, t: float, t_rx_start: float, frame: bytes) -> None:
        """The shell hands the modem ``frame`` at world time ``t`` [s] (when the channel
        delivered it, or the first step after); its reception started at ``t_rx_start``
        [s, world]. Its lines are due at ``t``, an ack it asks for starts at ``t``.
        Frames of other kinds of sender are ignored."""
        self.advance(t)
        f = air.decode(frame)
        if f is None or self.booting(t):
            return
        if f.dst not in (self.s.address, air.BROADCAST):
            self.stats.not_for_us += 1
            return
        self.stats.heard += 1
        dur = self.airtime(len(f.payload))
        dist = max(1.0, (t_rx_start - f.t_tx) * self.s.sound_speed)
        rssi = round(RSSI_AT_1M - LEVEL_STEP * f.level - 20.0 * math.log10(dist))
        integrity = INTEGRITY_OK if f.intact else INTEGRITY_BAD
        dur_us, start_us = round(dur * 1e6), self.clock.us(t_rx_start)
        if f.kind == air.ACK:
            self._acked(t_rx_start, f)
            return
        if self.s.extended:
            self._say(t, it.RecvStart())
            self._say(t, it.RecvEnd(start_us, dur_us, rssi, integrity))
        if f.kind == air.IMS:
            self._say(t, it.RecvIms(f.src, f.dst, start_us, dur_us, rssi, integrity, 0.0,
                                    f.payload))
        else:
            flag = "ack" if f.ack else "noack"
            self._say(t, it.RecvIm(f.src, f.dst, flag, dur_us, rssi, integrity, 0.0,
                                   f.payload))
        if f.ack and f.dst == self.s.address and f.intact:
            self._send_ack(t, t_rx_start, f.src)

    def _send_ack(self, t: float, t_rx_start: float, to: int) -> None:
        """Answer an acknowledged IM over the channel now, saying how long we held it."""
        hold = self.clock.us(t) - self.clock.us(t_rx_start)
        frame = air.AirFrame(air.ACK, self.s.address, to, False, t, HOLD.pack(hold),
                             level=self.s.source_level).encode()
        self._tx.append((t, frame))

    def _acked(self, t_rx_start: float, f: air.AirFrame) -> None:
        if self._awaiting is None or f.src != self._awaiting[0] or not f.intact:
            return
        dst, start, _ = self._awaiting
        self._awaiting = None
        (hold,) = HOLD.unpack(f.payload[:HOLD.size]) if len(f.payload) >= HOLD.size else (0,)
        round_us = self.clock.us(t_rx_start) - self.clock.us(start)
        self._ptime_us = max(0, (round_us - hold) // 2)
        self._say(self._now, it.ImReport("DELIVERED", "IM", dst))

    # ------------------------------------------------------------------ time and reboot
    def booting(self, t: float) -> bool:
        return t < self._booting_until

    def reboot(self, t: float) -> None:
        """Restart at world time ``t``: everything queued is lost, the clock reads 0 at
        ``t`` and the modem is deaf and mute until ``t + boot_time``."""
        self.stats.reboots += 1
        self.generation += 1
        self._out.clear()
        self._tx.clear()
        self._events.clear()
        self._ims_at = self._awaiting = self._ptime_us = None
        self._on_air_until = -math.inf
        self.s = ModemSettings(**vars(self.defaults))
        self.data_mode = self.power_up_data_mode
        self._booting_until = t + self.boot_time
        self.clock.reboot(t)

    def _at(self, t: float, run: Callable[[], None]) -> int:
        self._n += 1
        heapq.heappush(self._events, _Event(t, self._n, run))
        return self._n

    def _say(self, t: float, item: it.OutputItem) -> None:
        self._n += 1
        heapq.heappush(self._out, (t, self._n, item))

    def advance(self, t: float) -> None:
        """Run every internal event due by world time ``t`` [s], in time order."""
        while self._events and self._events[0].t <= t:
            ev = heapq.heappop(self._events)
            self._now = ev.t
            ev.run()
        self._now = max(self._now, t)

    def output(self, t: float) -> list[it.OutputItem]:
        """Advance to ``t`` [s, world] and take every answer and notification due by then,
        in order."""
        self.advance(t)
        out = []
        while self._out and self._out[0][0] <= t:
            out.append(heapq.heappop(self._out)[2])
        return out

    def next_due(self) -> float | None:
        """The world time [s] of the next event or output, None when there is none (the
        real-time shell sleeps until then)."""
        times = [q[0].t for q in (self._events,) if q] + [q[0][0] for q in (self._out,) if q]
        return min(times) if times else None
