"""Serial acoustic modem driver over a real pty whose modem end is another process.

The modem end (tests/_peer_pty_modem.py, driven through tests/modem_peers.PtyPeer) holds
the pty master, non-blocking, in its own process and stamps every chunk it reads with
CLOCK_MONOTONIC, the clock of the driver's MonotonicClock. Timing is asserted as orderings
in that one clock and as bounds that follow from what the driver must do (bit-rate pacing,
the inter-byte gap, the start time it was given); where a bound needs the test process's
own scheduling delay, it is measured while the test runs (modem_peers.LoopLag), not
guessed. Stalls of the test process (this VM's host stops one for ~100 ms at times) only
ever make things later, so every lower bound holds whatever the load.
"""

from __future__ import annotations

import asyncio
from collections.abc import Coroutine
from pathlib import Path
from typing import Any

import pytest
from modem_peers import EPS, LoopLag, PtyPeer, wait_until

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing, RangeReply
from medusa_onboard.common.clock import MonotonicClock
from medusa_onboard.links.modem import ReceivedPacket, SerialModemConfig, make_driver
from medusa_onboard.links.modem.serial import MavlinkPacketizer, SerialModem

# Inter-byte gap [s] that ends a received packet. The driver is right to split a packet if
# it sees the line silent for the gap, so the gap must outlast any stall of the test process
# between two pieces of one packet: 0.5 s is five times the ~100 ms stalls of this VM's host
# (and 70 times the worst event-loop lag measured under two busy processes on two cores).
GAP = 0.5
LAT = 0.2  # rx_latency of the receive test [s]
TX_LAT = 0.5  # tx_latency of the timed-transmission test [s]: same reasoning as GAP


def run(coro: Coroutine[Any, Any, Any], timeout: float = 30.0) -> Any:
    return asyncio.run(asyncio.wait_for(coro, timeout))


def frames() -> list[bytes]:
    c2 = AcousticCodec(2, [1, 3])
    c3 = AcousticCodec(3, [1, 2])
    return [
        c2.encode(RangeReply(2, 1, 5, 0.5)),
        c3.encode(RangeReply(3, 1, 6, -1.0)),
        c2.encode(RangeReply(2, 1, 7, 2.0)),
        c3.encode(RangePing(3, 2, 8)),
        c2.encode(RangeReply(2, 1, 9, 3.0)),
        c3.encode(RangeReply(3, 1, 10, 0.0)),
    ]


async def take(it: Any, n: int, timeout: float = 5.0) -> list[ReceivedPacket]:
    return [await asyncio.wait_for(it.__anext__(), timeout) for _ in range(n)]


def cfg(port: str, **kw: Any) -> SerialModemConfig:
    base: dict[str, Any] = {"port": port, "inter_byte_gap": GAP}
    base.update(kw)
    return SerialModemConfig(**base)


# ---------------------------------------------------------------- packetizer (pure)


def test_packetizer_splits_frames_garbage_and_keeps_every_byte() -> None:
    f = frames()
    p = MavlinkPacketizer()
    out = p.feed(f[0] + f[1] + b"\x01\x02junk" + f[2][:5], 1.0)
    assert [d for _, d in out] == [f[0], f[1], b"\x01\x02junk"]
    assert p.pending == 5
    out = p.feed(f[2][5:] + b"\xfd\x05", 2.0)  # rest of f2, then a marker
    assert out == [(1.0, f[2])]  # dated by its first byte
    assert p.flush() == [(2.0, b"\xfd\x05")]
    assert p.pending == 0


def test_packetizer_rejects_implausible_markers() -> None:
    f = frames()[0]
    p = MavlinkPacketizer()
    # 0xFD with an unknown incompatibility flag, then one with an unknown message id
    bogus = b"\xfd\x03\x80abc" + b"\xfd\x01\x00\x00\x00\x01\x01\xff\xff\xff\x00\x00\x00"
    out = p.feed(bogus + f, 0.0)
    assert [d for _, d in out] == [bogus, f]


def test_packetizer_caps_endless_garbage() -> None:
    p = MavlinkPacketizer()
    out = p.feed(bytes(1000), 0.0)
    assert sum(len(d) for _, d in out) + p.pending == 1000
    assert p.pending <= 280


# ---------------------------------------------------------------- receive


def test_receive_splits_packets_and_dates_them_by_first_byte() -> None:
    async def main() -> None:
        clock = MonotonicClock()
        peer = await PtyPeer.start(clock)
        drv = make_driver(cfg(peer.slave, rx_latency=LAT), clock, 1)
        assert isinstance(drv, SerialModem)
        f = frames()
        try:
            await drv.open()
            assert drv.report().up
            it = drv.packets()
            # back-to-back frames in one write: two packets, split by their framing. Each is
            # dated by the read that brought its first byte (minus rx_latency): not before
            # the modem wrote it, not after the driver had the packet.
            tw = await peer.write(f[0] + f[1])
            a, b = await take(it, 2)
            assert (a.data, b.data) == (f[0], f[1])
            for p in (a, b):
                assert tw - EPS <= p.t_rx_start + LAT <= p.t_available
            # a frame arriving in two pieces is dated by its first piece: the second piece
            # is written only once the driver holds the first (an ordering, whatever the load)
            tw1 = await peer.write(f[2][:7])
            await wait_until(lambda: drv._packetizer.pending == 7, what="first piece held")
            tw2 = await peer.write(f[2][7:])
            (c,) = await take(it, 1)
            assert c.data == f[2]
            assert tw1 - EPS <= c.t_rx_start + LAT < tw2
            # the next frame, written after c was delivered, gets its own (later) time
            tw3 = await peer.write(f[3])
            (d,) = await take(it, 1)
            assert d.data == f[3]
            assert tw3 - EPS <= d.t_rx_start + LAT <= d.t_available
            # garbage before a frame: its own packet, then the frame
            await peer.write(b"\x00\x13noise" + f[4])
            g, e = await take(it, 2)
            assert (g.data, e.data) == (b"\x00\x13noise", f[4])
            # a truncated frame ends at the gap: the line silent for GAP after its last
            # (here: only) read, on the loop's clock, which is CLOCK_MONOTONIC too
            t_cut = await peer.write(f[5][:9])
            (cut,) = await take(it, 1, timeout=GAP + 5.0)
            assert cut.data == f[5][:9]
            assert t_cut - EPS <= cut.t_rx_start + LAT
            assert cut.t_available - (cut.t_rx_start + LAT) >= GAP - EPS  # ended by the gap
            # the next frame is whole
            await peer.write(f[0])
            (whole,) = await take(it, 1)
            assert whole.data == f[0]
            # garbage alone ends at the gap too
            await peer.write(b"just noise")
            (n,) = await take(it, 1, timeout=GAP + 5.0)
            assert n.data == b"just noise"
            assert n.t_available - (n.t_rx_start + LAT) >= GAP - EPS
        finally:
            await drv.close()
            await peer.close()
        rep = drv.report()
        assert rep.packets_in == 9
        assert rep.bytes_in == sum(map(len, f[:5])) + len(f[0]) + 7 + 9 + 10
        # the codec gets everything and counts the garbage and the truncated frame
        codec = AcousticCodec(1, [2, 3])
        got = [m for p in (a, b, c, d, g, e, cut, whole, n) for m in codec.decode(p.data)]
        assert len(got) == 6  # f0, f1, f2, f3, f4 and f0 again; f5 was cut
        assert codec.stats.truncated == 1
        assert codec.stats.garbage_bytes == 7 + 10

    run(main())


# ---------------------------------------------------------------- transmit


def test_transmit_is_paced_to_the_acoustic_bit_rate() -> None:
    async def main() -> None:
        clock = MonotonicClock()
        peer = await PtyPeer.start(clock)
        drv = SerialModem(cfg(peer.slave, bit_rate=300.0, tx_buffer=1), clock)
        bt = 8.0 / 300.0  # one byte of airtime [s]
        data = bytes(range(1, 16))  # 15 bytes: 0.4 s of airtime at 300 bit/s
        starts: list[float] = []

        def build(t: float) -> bytes:
            starts.append(t)
            return data

        try:
            await drv.open()
            async with LoopLag() as lag:
                t0 = clock.now() + 0.05
                await drv.send(t0, build)
                await drv.send(t0, build)  # due at once too: must wait for the first one
                await peer.wait_received(30, timeout=10.0)
        finally:
            await drv.close()
            await peer.close()
        assert peer.received() == data + data
        assert drv.report().packets_out == 2
        assert drv.report().bytes_out == 30
        times = peer.byte_times()
        # With a 1-byte modem buffer, byte k may be written once the modem has sent k - 1
        # bytes: k byte-times after the start the driver gave build(). The peer's time of a
        # byte is never before it was written, and stalls only delay it, so this lower
        # bound holds under any load; without pacing all 15 bytes would leave within a few
        # ms of the start, 0.37 s before the last one may.
        for i, start in enumerate(starts):
            for k in range(15):
                assert times[15 * i + k] >= start + k * bt - EPS, (i, k)
        # the first starts when due: one timer of this loop
        assert t0 <= starts[0] <= t0 + lag.late + EPS
        # half duplex: the second starts once the first one's airtime is over, and no later
        # than the loop takes to run that timer and then the waiting transmission
        assert 15 * bt - EPS <= starts[1] - starts[0] <= 15 * bt + 2 * lag.late + EPS

    run(main())


def test_timed_transmission_starts_at_t_send() -> None:
    async def main() -> None:
        clock = MonotonicClock()
        peer = await PtyPeer.start(clock)
        drv = SerialModem(cfg(peer.slave, bit_rate=9600.0, tx_buffer=64), clock)
        drv_lat = SerialModem(
            cfg(peer.slave, bit_rate=9600.0, tx_buffer=64, tx_latency=TX_LAT), clock
        )
        built: list[float] = []
        try:
            await drv.open()
            async with LoopLag() as lag:
                t_send = clock.now() + 0.25
                await drv.send(t_send, lambda t: built.append(t) or b"ping-frame")
                await peer.wait_received(10)
            await drv.close()  # the same port is opened again below, by drv_lat
            assert peer.received() == b"ping-frame"
            # build() is called at t_send (its timer, at most one loop delay late), and no
            # byte reaches the line before it: one that left at once would be 0.25 s early
            assert t_send <= built[0] <= t_send + lag.late + EPS
            assert peer.rx[0][0] >= built[0] - EPS

            # with tx_latency, writing starts tx_latency early so that the acoustic start
            # (what build() is given) is t_send
            n0 = len(peer.rx)
            built.clear()
            await drv_lat.open()
            async with LoopLag() as lag:
                t_send = clock.now() + TX_LAT + 0.25
                await drv_lat.send(t_send, lambda t: built.append(t) or b"x")
                await peer.wait_received(11)
            assert peer.received()[10:] == b"x"
            t_first = peer.rx[n0][0]
            assert t_send <= built[0] <= t_send + lag.late + EPS
            # the byte leaves when the driver builds, tx_latency ahead of the acoustic start:
            # not earlier, and before t_send (the peer's stamp trails the write by its own
            # scheduling delay, which TX_LAT outlasts; a driver ignoring tx_latency would
            # write at t_send or later)
            assert built[0] - TX_LAT - EPS <= t_first < t_send
        finally:
            await drv.close()
            await drv_lat.close()
            await peer.close()

    run(main())


def test_failing_build_is_counted_and_the_driver_goes_on() -> None:
    async def main() -> None:
        clock = MonotonicClock()
        peer = await PtyPeer.start(clock)
        drv = SerialModem(cfg(peer.slave, bit_rate=9600.0, tx_buffer=64), clock)

        def bad(t: float) -> bytes:
            raise RuntimeError("boom")

        try:
            await drv.open()
            await drv.send(clock.now(), bad)
            await drv.send(clock.now(), lambda t: b"ok")
            await peer.wait_received(2)
            assert peer.received() == b"ok"
        finally:
            await drv.close()
            await drv.close()  # idempotent
            await peer.close()
        rep = drv.report()
        assert rep.tx_dropped == 1 and rep.errors == 1 and "boom" in (rep.last_error or "")
        assert rep.packets_out == 1

    run(main())


# ---------------------------------------------------------------- port loss


def test_unplug_and_replug_under_the_same_name(tmp_path: Path) -> None:
    async def main() -> None:
        clock = MonotonicClock()
        link = tmp_path / "modem"
        peer = await PtyPeer.start(clock)
        link.symlink_to(peer.slave)
        c = cfg(str(link), bit_rate=9600.0, tx_buffer=64, reopen_initial=0.05, reopen_max=0.2)
        drv = make_driver(c, clock, 1)
        f = frames()
        try:
            await drv.open()
            assert drv.report().up
            it = drv.packets()
            await peer.write(f[0])
            assert (await take(it, 1))[0].data == f[0]

            # the device disappears, its name first: no reopen attempt may find the name
            # still pointing at the freed pty number, which another process may get next
            link.unlink()
            await peer.unplug()
            await wait_until(lambda: not drv.report().up, what="loss noticed")
            await drv.send(clock.now(), lambda t: b"lost")
            await wait_until(lambda: drv.report().tx_dropped == 1, what="send dropped")
            # the loss, the dropped send and (at least) two failed reopen attempts
            await wait_until(lambda: drv.report().errors >= 4, what="reopens failing")
            down = drv.report()
            assert not down.up and down.reopens == 0

            peer = await PtyPeer.start(clock)  # a new device under the same name
            link.symlink_to(peer.slave)
            await wait_until(lambda: drv.report().up, what="reopened")
            await peer.write(f[1])
            assert (await take(it, 1))[0].data == f[1]
            await drv.send(clock.now(), lambda t: b"back")
            await peer.wait_received(4)
            assert peer.received() == b"back"
        finally:
            await drv.close()
            await peer.close()
        rep = drv.report()
        assert rep.reopens == 1
        assert rep.packets_in == 2 and rep.packets_out == 1 and rep.tx_dropped == 1
        assert not rep.up

    run(main())


def test_open_of_a_missing_port_does_not_raise_and_retries(tmp_path: Path) -> None:
    async def main() -> None:
        clock = MonotonicClock()
        link = tmp_path / "later"
        drv = make_driver(cfg(str(link), reopen_initial=0.05, reopen_max=0.1), clock, 1)
        peer = None
        try:
            await drv.open()
            rep = drv.report()
            assert not rep.up and rep.errors == 1 and "later" in (rep.last_error or "")
            peer = await PtyPeer.start(clock)
            link.symlink_to(peer.slave)
            await wait_until(lambda: drv.report().up, what="opened once the port exists")
        finally:
            await drv.close()
            if peer is not None:
                await peer.close()
        assert drv.report().reopens == 0  # a first open is not a re-open

    run(main())


# ---------------------------------------------------------------- configuration


def test_modem_config_union_defaults_and_validation() -> None:
    from pydantic import ValidationError

    from medusa_onboard.links.modem import CanModemConfig, SimulatedModemConfig, parse_modem_config
    from medusa_onboard.links.modem.can import CanModem
    from medusa_onboard.links.modem.simulated import SimulatedModem

    slow = parse_modem_config({"kind": "serial", "port": "/dev/ttyX", "bit_rate": 300})
    assert isinstance(slow, SerialModemConfig)
    assert slow.gap == pytest.approx(3 * 8 / 300)  # 3 byte-times
    assert SerialModemConfig(bit_rate=9600).gap == 0.02  # at least 20 ms
    sim = parse_modem_config({"kind": "simulated", "world_port": 17000})
    assert isinstance(sim, SimulatedModemConfig) and sim.frame_period == 0.1
    assert isinstance(parse_modem_config({"kind": "can"}), CanModemConfig)
    for bad in (
        {"port": "/dev/ttyX"},  # no kind
        {"kind": "serial", "prot": "/dev/ttyX"},  # typo
        {"kind": "serial", "reopen_initial": 2.0, "reopen_max": 1.0},
        {"kind": "simulated", "world_port": 17000, "world_host": "10.0.0.1"},
        {"kind": "simulated"},  # the world port has no default
        {"kind": "can", "txid": 0x800},  # not 11-bit
        {"kind": "can", "txid": 5, "rxid": 5},
    ):
        with pytest.raises(ValidationError):
            parse_modem_config(bad)
    clock = MonotonicClock()
    assert type(make_driver(slow, clock, 1)) is SerialModem
    assert type(make_driver(sim, clock, 1)) is SimulatedModem
    assert type(make_driver(CanModemConfig(), clock, 1)) is CanModem
