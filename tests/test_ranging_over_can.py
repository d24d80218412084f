"""The TDMA ranging protocol runs unchanged on a real driver: a python-can virtual bus with
ISO-TP (the CAN modem driver), real asyncio timing, the vehicle's monotonic clock."""

from __future__ import annotations

import asyncio
import math
import os

from modem_peers import EPS, LoopLag

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing, RangeReply
from medusa_onboard.acoustics.ranging import RangingConfig, RangingMaster, RangingResponder
from medusa_onboard.common.clock import MonotonicClock
from medusa_onboard.links.modem import CanModemConfig, make_driver

CFG = RangingConfig(leaders=(2,), slot=1.0, turnaround=0.3, reply_timeout=0.9)


def test_pings_over_can_become_ranges_with_the_piggybacked_heading():
    clock = MonotonicClock()
    reply_late: list[float] = []  # how late each reply started: t_tx - its due time [s]
    call_late: list[float] = []  # how late each reply was handed to the driver [s]

    async def main() -> tuple[list, LoopLag]:
        ch = f"ranging-{os.getpid()}"
        f_cfg = CanModemConfig(interface="virtual", channel=ch, txid=0x101, rxid=0x102)
        l_cfg = CanModemConfig(interface="virtual", channel=ch, txid=0x102, rxid=0x101)
        fm, lm = make_driver(f_cfg, clock, 1), make_driver(l_cfg, clock, 2)
        await fm.open()
        await lm.open()
        master = RangingMaster(CFG, 1, t_start=clock.now() + 0.1)
        responder = RangingResponder(CFG, 2)
        f_codec, l_codec = AcousticCodec(1, (2,)), AcousticCodec(2, (1,))
        heading = math.radians(123.0)
        got = []

        async def leader() -> None:
            async for p in lm.packets():
                for msg in l_codec.decode(p.data):
                    s = responder.on_ping(p.t_rx_start, msg) if isinstance(msg, RangePing) else None
                    if s is not None:
                        reply = RangeReply(src=2, target=s.target, seq=s.seq, heading=heading)
                        call_late.append(max(0.0, clock.now() - s.t_send))

                        def build(t: float, r: RangeReply = reply, due: float = s.t_send) -> bytes:
                            reply_late.append(t - due)
                            return l_codec.encode(r)

                        await lm.send(s.t_send, build)

        async def follower() -> None:
            while len(got) + master.stats.timeouts < 5:
                ping = master.poll(clock.now())
                if ping is not None:
                    def build(t, ping=ping):
                        master.on_transmitted(ping.seq, t)
                        return f_codec.encode(ping)

                    await fm.send(clock.now(), build)
                await asyncio.sleep(0.005)
                for p in fm.ready():
                    for msg in f_codec.decode(p.data):
                        if isinstance(msg, RangeReply):
                            m = master.on_reply(p.t_rx_start, msg)
                            if m is not None:
                                got.append(m)

        task = asyncio.create_task(leader())
        try:
            async with LoopLag() as lag:
                await asyncio.wait_for(follower(), 20.0)
        finally:
            task.cancel()
            await fm.close()
            await lm.close()
        return got, lag

    got, lag = asyncio.run(main())
    assert len(got) == 5  # every exchange answered, none lost on a quiet bus
    assert len(reply_late) == len(call_late) == 5
    for m, late, called in zip(got, reply_late, call_late, strict=True):
        # The reply starts at its due time: never early, and late by at most one loop
        # delay after it was handed over (it is handed over late only if the ping reached
        # the leader after the turnaround).
        assert 0.0 <= late <= called + lag.late + EPS
        # No sound to travel through: the range is c/2 times the stack's delays, which are
        # that lateness plus two first frames each sent one pump run after its build
        # (the ping's, the reply's; bus time stamps date them). A reply sent at once
        # rather than after the turnaround would give a negative range (rejected: fewer
        # than 5); one that trails by more than the loop's lateness gives too long a one.
        bound = CFG.sound_speed / 2.0 * (late + 2.0 * lag.late + EPS)
        assert 0.0 <= m.range <= bound, (m.range, bound, late, lag.max)
        assert abs(math.degrees(m.heading) - 123.0) <= 360 / 512 + 1e-9
