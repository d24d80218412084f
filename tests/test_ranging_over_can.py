"""The TDMA ranging protocol runs unchanged on a real driver: a python-can virtual bus with
ISO-TP (the CAN modem driver), real asyncio timing, the vehicle's monotonic clock."""

from __future__ import annotations

import asyncio
import math
import os

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing, RangeReply
from medusa_onboard.acoustics.ranging import RangingConfig, RangingMaster, RangingResponder
from medusa_onboard.common.clock import MonotonicClock
from medusa_onboard.links.modem import CanModemConfig, make_driver

CFG = RangingConfig(leaders=(2,), slot=1.0, turnaround=0.3, reply_timeout=0.9)


def test_pings_over_can_become_ranges_with_the_piggybacked_heading():
    async def main() -> list:
        clock = MonotonicClock()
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
                        await lm.send(s.t_send, lambda t, r=reply: l_codec.encode(r))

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
            await asyncio.wait_for(follower(), 20.0)
        finally:
            task.cancel()
            await fm.close()
            await lm.close()
        return got

    got = asyncio.run(main())
    assert len(got) == 5  # every exchange answered, none lost on a quiet bus
    for m in got:
        # no sound to travel through: the range is the timing error of the stack,
        # c * (jitter) / 2; 20 ms of asyncio/CAN jitter is 15 m
        assert abs(m.range) < 15.0
        assert abs(math.degrees(m.heading) - 123.0) <= 360 / 512 + 1e-9
