"""Serial acoustic modem driver over a real pty: the test plays the modem on the master fd."""

from __future__ import annotations

import asyncio
import os
import tty
from collections.abc import Coroutine
from pathlib import Path
from typing import Any

import pytest

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing, RangeReply
from medusa_onboard.common.clock import MonotonicClock
from medusa_onboard.links.modem import ReceivedPacket, SerialModemConfig, make_driver
from medusa_onboard.links.modem.serial import MavlinkPacketizer, SerialModem

GAP = 0.05  # inter-byte gap used by these tests [s]
SLACK = 0.15  # timing tolerance [s]: this VM stalls a process for up to ~100 ms at times


def run(coro: Coroutine[Any, Any, Any], timeout: float = 10.0) -> Any:
    return asyncio.run(asyncio.wait_for(coro, timeout))


class FakeModem:
    """The modem end of a pty: write what it 'received acoustically', read what the
    driver sends, with the arrival time of each chunk."""

    def __init__(self, clock: MonotonicClock) -> None:
        self.clock = clock
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.slave_name = os.ttyname(slave)
        os.close(slave)
        self.rx: list[tuple[float, bytes]] = []
        self._reading = False

    def write(self, data: bytes) -> float:
        t = self.clock.now()
        os.write(self.master, data)
        return t

    def start_reading(self) -> None:
        asyncio.get_running_loop().add_reader(self.master, self._on_readable)
        self._reading = True

    def _on_readable(self) -> None:
        try:
            data = os.read(self.master, 4096)
        except OSError:  # no slave open (EIO): look again in 20 ms rather than spin
            loop = asyncio.get_running_loop()
            loop.remove_reader(self.master)
            loop.call_later(0.02, self._resume)
            return
        self.rx.append((self.clock.now(), data))

    def _resume(self) -> None:
        if self._reading:
            asyncio.get_running_loop().add_reader(self.master, self._on_readable)

    def received(self) -> bytes:
        return b"".join(d for _, d in self.rx)

    def unplug(self) -> None:
        if self._reading:
            asyncio.get_running_loop().remove_reader(self.master)
            self._reading = False
        os.close(self.master)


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


async def wait_for(cond: Any, timeout: float = 3.0) -> None:
    loop = asyncio.get_running_loop()
    end = loop.time() + timeout
    while not cond():
        if loop.time() > end:
            raise AssertionError("condition not met in time")
        await asyncio.sleep(0.005)


async def take(it: Any, n: int, timeout: float = 2.0) -> list[ReceivedPacket]:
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
        modem = FakeModem(clock)
        drv = make_driver(cfg(modem.slave_name, rx_latency=0.2), clock, 1)
        await drv.open()
        assert drv.report().up
        it = drv.packets()
        f = frames()
        try:
            # back-to-back frames in one burst: two packets, same first-byte time
            tw = modem.write(f[0] + f[1])
            a, b = await take(it, 2)
            assert (a.data, b.data) == (f[0], f[1])
            for p in (a, b):
                assert p.t_rx_start == pytest.approx(tw - 0.2, abs=SLACK)
                assert p.t_available >= p.t_rx_start + 0.2 - 1e-3
            # frames separated by gaps
            tw2 = modem.write(f[2])
            await asyncio.sleep(3 * GAP)
            tw3 = modem.write(f[3])
            c, d = await take(it, 2)
            assert (c.data, d.data) == (f[2], f[3])
            assert c.t_rx_start == pytest.approx(tw2 - 0.2, abs=SLACK)
            assert d.t_rx_start == pytest.approx(tw3 - 0.2, abs=SLACK)
            # garbage before a frame: its own packet, then the frame
            modem.write(b"\x00\x13noise" + f[4])
            g, e = await take(it, 2)
            assert (g.data, e.data) == (b"\x00\x13noise", f[4])
            # a truncated frame ends at the gap; the next frame is whole
            t_cut = modem.write(f[5][:9])
            await asyncio.sleep(3 * GAP)
            modem.write(f[0])
            cut, whole = await take(it, 2)
            assert cut.data == f[5][:9]
            assert cut.t_available - cut.t_rx_start >= 0.2 + GAP * 0.9  # ended by the gap
            assert cut.t_rx_start == pytest.approx(t_cut - 0.2, abs=SLACK)
            assert whole.data == f[0]
            # garbage alone ends at the gap too
            modem.write(b"just noise")
            (n,) = await take(it, 1)
            assert n.data == b"just noise"
        finally:
            await drv.close()
            modem.unplug()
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
        modem = FakeModem(clock)
        drv = SerialModem(cfg(modem.slave_name, bit_rate=300.0, tx_buffer=1), clock)
        await drv.open()
        modem.start_reading()
        bt = 8.0 / 300.0
        data = bytes(range(1, 16))  # 15 bytes: 0.4 s of airtime at 300 bit/s
        starts: list[float] = []

        def build(t: float) -> bytes:
            starts.append(t)
            return data

        try:
            t0 = clock.now() + 0.05
            await drv.send(t0, build)
            await drv.send(t0, build)  # due at once too: must wait for the first one
            await wait_for(lambda: len(modem.received()) == 30, timeout=3.0)
        finally:
            await drv.close()
            modem.unplug()
        assert modem.received() == data + data
        times = [t for t, chunk in modem.rx for _ in chunk]
        first = times[:15]
        # byte k leaves no earlier than k byte-times after the first one
        for k, t in enumerate(first):
            assert t - first[0] >= k * bt - 0.003
        assert first[-1] - first[0] >= 14 * bt - 0.003
        # half duplex: the second transmission starts after the first one's airtime
        assert starts[1] - starts[0] >= 15 * bt - 1e-3
        assert times[15] - first[0] >= 15 * bt - 0.003
        assert drv.report().packets_out == 2
        assert drv.report().bytes_out == 30

    run(main())


def test_timed_transmission_starts_at_t_send() -> None:
    async def main() -> None:
        clock = MonotonicClock()
        modem = FakeModem(clock)
        drv = SerialModem(cfg(modem.slave_name, bit_rate=9600.0, tx_buffer=64), clock)
        drv_lat = SerialModem(cfg(modem.slave_name, tx_latency=0.4), clock)
        await drv.open()
        modem.start_reading()
        built: list[float] = []
        try:
            t_send = clock.now() + 0.25
            await drv.send(t_send, lambda t: built.append(t) or b"ping-frame")
            assert built == []  # nothing before t_send
            await wait_for(lambda: modem.rx, timeout=2.0)
        finally:
            await drv.close()
        t_first = modem.rx[0][0]
        assert t_send <= built[0] <= t_send + SLACK
        assert t_send <= t_first <= t_send + SLACK
        assert modem.received() == b"ping-frame"

        # with tx_latency, writing starts early so that the acoustic start is t_send
        modem.rx.clear()
        built.clear()
        await drv_lat.open()
        try:
            t_send = clock.now() + 0.6
            await drv_lat.send(t_send, lambda t: built.append(t) or b"x")
            await wait_for(lambda: modem.rx, timeout=2.0)
        finally:
            await drv_lat.close()
            modem.unplug()
        assert built[0] == pytest.approx(t_send, abs=SLACK)
        # the bytes leave tx_latency = 0.4 s early, so the acoustic start is t_send
        assert t_send - 0.4 - 0.01 <= modem.rx[0][0] <= t_send - 0.4 + SLACK

    run(main())


def test_failing_build_is_counted_and_the_driver_goes_on() -> None:
    async def main() -> None:
        clock = MonotonicClock()
        modem = FakeModem(clock)
        drv = SerialModem(cfg(modem.slave_name, bit_rate=9600.0, tx_buffer=64), clock)
        await drv.open()
        modem.start_reading()

        def bad(t: float) -> bytes:
            raise RuntimeError("boom")

        try:
            await drv.send(clock.now(), bad)
            await drv.send(clock.now(), lambda t: b"ok")
            await wait_for(lambda: modem.received() == b"ok")
        finally:
            await drv.close()
            await drv.close()  # idempotent
            modem.unplug()
        rep = drv.report()
        assert rep.tx_dropped == 1 and rep.errors == 1 and "boom" in (rep.last_error or "")
        assert rep.packets_out == 1

    run(main())


# ---------------------------------------------------------------- port loss


def test_unplug_and_replug_under_the_same_name(tmp_path: Path) -> None:
    async def main() -> None:
        clock = MonotonicClock()
        link = tmp_path / "modem"
        modem = FakeModem(clock)
        link.symlink_to(modem.slave_name)
        c = cfg(str(link), bit_rate=9600.0, tx_buffer=64, reopen_initial=0.05, reopen_max=0.2)
        drv = make_driver(c, clock, 1)
        await drv.open()
        it = drv.packets()
        f = frames()
        try:
            assert drv.report().up
            modem.start_reading()
            modem.write(f[0])
            assert (await take(it, 1))[0].data == f[0]

            modem.unplug()  # the device disappears
            link.unlink()
            await wait_for(lambda: not drv.report().up)
            await drv.send(clock.now(), lambda t: b"lost")
            await wait_for(lambda: drv.report().tx_dropped == 1)
            await asyncio.sleep(0.3)  # some reopen attempts fail meanwhile
            down = drv.report()
            assert not down.up and down.reopens == 0 and down.errors >= 3

            modem = FakeModem(clock)  # a new device under the same name
            link.symlink_to(modem.slave_name)
            await wait_for(lambda: drv.report().up, timeout=2.0)
            modem.start_reading()
            modem.write(f[1])
            assert (await take(it, 1))[0].data == f[1]
            await drv.send(clock.now(), lambda t: b"back")
            await wait_for(lambda: modem.received() == b"back")
        finally:
            await drv.close()
            modem.unplug()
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
        await drv.open()
        rep = drv.report()
        assert not rep.up and rep.errors == 1 and "later" in (rep.last_error or "")
        modem = FakeModem(clock)
        link.symlink_to(modem.slave_name)
        try:
            await wait_for(lambda: drv.report().up, timeout=2.0)
        finally:
            await drv.close()
            modem.unplug()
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
