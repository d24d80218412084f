"""SITL modem against a real AcousticLinkServer + AcousticChannel on loopback, in lockstep."""

from __future__ import annotations

import asyncio
import math
import socket
import struct
from collections.abc import Coroutine
from typing import Any

import pytest

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing
from medusa_onboard.common.clock import LockstepClock
from medusa_onboard.links.modem import SimulatedModemConfig
from medusa_onboard.links.modem.simulated import SimulatedModem
from sitl.multiprocess.acoustic_link import AcousticLinkServer
from sitl.physics.channel import AcousticChannel, ChannelConfig, Delivery

DT = 0.1  # lockstep sensor period [s]
POS = {1: (0.0, 0.0), 2: (150.0, 0.0), 3: (0.0, 300.0)}  # NED [m]


def run(coro: Coroutine[Any, Any, Any], timeout: float = 10.0) -> Any:
    return asyncio.run(asyncio.wait_for(coro, timeout))


class Sitl:
    """A world (channel + link server) and one simulated modem per vehicle, each with its
    own lockstep clock, stepped the way a lockstep world and its daemons would be."""

    def __init__(self) -> None:
        self.channel = AcousticChannel(ChannelConfig(), POS, seed=1)
        self.server = AcousticLinkServer(self.channel, 0)
        self.clocks = {i: LockstepClock() for i in POS}
        cfg = SimulatedModemConfig(world_port=self.server.port, frame_period=DT)
        self.modems: dict[int, SimulatedModem] = {
            i: SimulatedModem(cfg, self.clocks[i], i) for i in POS
        }
        self.k = 0
        self.received: dict[int, list[tuple[int, Any]]] = {i: [] for i in POS}

    @property
    def t(self) -> float:
        return self.k * DT

    async def open(self) -> None:
        for m in self.modems.values():
            await m.open()
        await asyncio.sleep(0.01)  # hellos on their way
        self.server.pump(0.0, POS)  # answers them
        await self._settle()
        assert all(m.report().up for m in self.modems.values())

    async def _settle(self) -> None:
        await asyncio.sleep(0.005)  # loopback datagrams are in the sockets by now
        for i, m in self.modems.items():
            m.drain()
            self.received[i] += [(self.k, p) for p in m.ready()]

    async def step(self, drain: bool = True) -> None:
        """One lockstep frame: vehicles' clocks move to t, they hand over what is due,
        the world runs its channel for t, the vehicles read their deliveries."""
        self.k += 1
        for c in self.clocks.values():
            c.advance(self.t)
        if drain:
            for m in self.modems.values():
                m.drain()
        else:
            await asyncio.sleep(0)  # the modems' clock-woken tasks run
        self.server.pump(self.t, POS)
        await self._settle()

    async def close(self) -> None:
        for m in self.modems.values():
            await m.close()
        self.server.close()


def test_ping_reaches_the_other_vehicles_with_the_channels_t_rx_start() -> None:
    async def main() -> None:
        sim = Sitl()
        await sim.open()
        codec1, codec2 = AcousticCodec(1, [2, 3]), AcousticCodec(2, [1, 3])
        frame = codec1.encode(RangePing(1, 2, 42))
        try:
            await sim.modems[1].send(1.0, lambda t: frame)
            while sim.t < 2.0 - 1e-9:
                await sim.step()
        finally:
            await sim.close()
        (k2, p2), = sim.received[2]
        (k3, p3), = sim.received[3]
        assert sim.received[1] == []  # no echo of our own transmission
        airtime = sim.channel.airtime(len(frame))
        assert p2.t_rx_start == pytest.approx(1.0 + 150.0 / 1500.0, abs=1e-12)
        assert p2.t_available == pytest.approx(p2.t_rx_start + airtime + 0.05, abs=1e-12)
        assert p3.t_rx_start == pytest.approx(1.0 + 300.0 / 1500.0, abs=1e-12)
        # handed to the vehicle in the first frame at or after t_deliver
        assert k2 == math.ceil(p2.t_available / DT - 1e-9)
        assert p2.data == frame
        assert codec2.decode(p2.data) == [RangePing(1, 2, 42)]
        assert sim.modems[1].report().packets_out == 1
        assert sim.modems[2].report().packets_in == 1
        assert sim.server.stats.deliveries == 2 and sim.server.stats.malformed == 0

    run(main())


@pytest.mark.parametrize("drain", [True, False], ids=["drain", "clock-task"])
def test_timed_send_is_built_with_t_send_at_the_last_step_before_it(drain: bool) -> None:
    async def main() -> None:
        sim = Sitl()
        await sim.open()
        calls: list[tuple[str, float, float]] = []  # (name, clock at build, t_tx)
        clock = sim.clocks[1]

        def builder(name: str) -> Any:
            def build(t_tx: float) -> bytes:
                calls.append((name, clock.now(), t_tx))
                return name.encode()

            return build

        subs: list[tuple[int, float, bytes]] = []
        orig = sim.server.submissions

        def spy() -> list[tuple[int, float, bytes]]:
            out = orig()
            subs.extend(out)
            return out

        sim.server.submissions = spy  # type: ignore[method-assign]
        m = sim.modems[1]
        try:
            await m.send(1.05, builder("mid"))  # between steps 1.0 and 1.1
            await m.send(1.0, builder("on"))  # exactly on the step grid
            assert calls == []  # nothing built early
            while sim.t < 2.0 - 1e-9:
                await sim.step(drain=drain)
            await m.send(2.03, builder("soon"))  # within one period: at once
            await m.send(1.95, builder("late"))  # already past: built with now
            assert [c[0] for c in calls[-2:]] == ["soon", "late"]
            await sim.step(drain=drain)
        finally:
            await sim.close()
        t_of = {name: (now, t_tx) for name, now, t_tx in calls}
        assert t_of["on"] == pytest.approx((1.0, 1.0))
        assert t_of["mid"] == pytest.approx((1.0, 1.05))
        assert t_of["soon"] == pytest.approx((2.0, 2.03))
        assert t_of["late"] == pytest.approx((2.0, 2.0))
        assert [(s, t, f) for s, t, f in subs] == [
            (1, pytest.approx(1.0), b"on"),
            (1, pytest.approx(1.05), b"mid"),
            (1, pytest.approx(2.0), b"late"),
            (1, pytest.approx(2.03), b"soon"),
        ]

    run(main())


def test_server_orders_submissions_and_drops_malformed_datagrams() -> None:
    async def main() -> None:
        sim = Sitl()
        await sim.open()
        raw = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        dst = ("127.0.0.1", sim.server.port)
        try:
            for c in sim.clocks.values():
                c.advance(0.5)
            await sim.modems[3].send(0.5, lambda t: b"from 3")  # arrives first
            await sim.modems[2].send(0.5, lambda t: b"from 2")
            for junk in (
                b"\x01\x02",  # neither a hello nor a transmission
                struct.pack("<B", 99),  # hello from an unknown sysid
                struct.pack("<Bd", 2, 0.5),  # transmission without a frame
                struct.pack("<Bd", 2, math.nan) + b"x",  # non-finite time
                struct.pack("<Bd", 77, 0.5) + b"x",  # unknown sysid
            ):
                raw.sendto(junk, dst)
            await asyncio.sleep(0.01)
            subs = sim.server.submissions()
            assert [(s, f) for s, _, f in subs] == [(2, b"from 2"), (3, b"from 3")]
            assert sim.server.stats.malformed == 5
            # a delivery for a vehicle the world has never heard of is counted, not raised
            assert not sim.server.deliver(Delivery(1.0, 4, 1, 0.9, b"x"))
            assert sim.server.stats.undeliverable == 1
        finally:
            raw.close()
            await sim.close()

    run(main())


def test_send_before_open_or_after_close_is_dropped() -> None:
    async def main() -> None:
        clock = LockstepClock()
        m = SimulatedModem(SimulatedModemConfig(world_port=9), clock, 1)
        await m.send(0.0, lambda t: b"x")
        await m.open()
        await m.close()
        await m.close()
        await m.send(0.0, lambda t: b"x")
        rep = m.report()
        assert rep.tx_dropped == 2 and rep.packets_out == 0 and not rep.up

    run(main())
