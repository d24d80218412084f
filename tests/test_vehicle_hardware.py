"""Hardware vehicle link: HardwareVehicle on a pty, the test playing the low-level controller."""

from __future__ import annotations

import asyncio
import contextlib
import math
import os
import random
import time
import tty
from collections.abc import Awaitable, Callable
from pathlib import Path

import pytest

from medusa_onboard.common.clock import Clock, MonotonicClock
from medusa_onboard.common.config import ConfigError, validate
from medusa_onboard.common.geo import LocalFrame
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.vehicle.base import MavParser, pack
from medusa_onboard.links.vehicle.hardware import HardwareConfig, HardwareVehicle

FRAME = LocalFrame()
SAC = mavlink.MAVLINK_MSG_ID_SET_ACTUATOR_CONTROL_TARGET


def run(coro: Awaitable[None], timeout: float = 15.0) -> None:
    asyncio.run(asyncio.wait_for(coro, timeout))


class FakeLLC:
    """The low-level controller on the master side of a pty (pymavlink encoder and parser)."""

    def __init__(self, sysid: int = 2, compid: int = 1) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)  # no echo, no CR/LF translation, before the driver opens it
        self.path = os.ttyname(self.slave)
        self.mav = mavlink.MAVLink(None, sysid, compid)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self.received: list[mavlink.MAVLink_message] = []
        self._hb_task: asyncio.Task | None = None
        asyncio.get_running_loop().add_reader(self.master, self._readable)

    def _readable(self) -> None:
        try:
            data = os.read(self.master, 4096)
        except OSError:
            asyncio.get_running_loop().remove_reader(self.master)
            return
        for m in self.parser.parse_buffer(data) or []:
            if not isinstance(m, mavlink.MAVLink_bad_data):
                self.received.append(m)

    def write(self, data: bytes) -> None:
        os.write(self.master, data)

    def frame(self, msg: mavlink.MAVLink_message) -> bytes:
        return pack(self.mav, msg)

    def send(self, *msgs: mavlink.MAVLink_message) -> None:
        self.write(b"".join(self.frame(m) for m in msgs))

    def heartbeat(self) -> mavlink.MAVLink_message:
        return self.mav.heartbeat_encode(mavlink.MAV_TYPE_SURFACE_BOAT, 0, 0, 0, 4)

    def attitude(self, yaw: float, yawspeed: float) -> mavlink.MAVLink_message:
        return self.mav.attitude_encode(0, 0.0, 0.0, yaw, 0.0, 0.0, yawspeed)

    def stw(self, u: float) -> mavlink.MAVLink_message:
        return self.mav.named_value_float_encode(0, b"STW", u)

    def position(self, x: float, y: float) -> mavlink.MAVLink_message:
        lat, lon = FRAME.to_latlon_e7(x, y)
        return self.mav.global_position_int_encode(0, lat, lon, 0, 0, 0, 0, 0, 0)

    def start_heartbeats(self, period: float = 0.05) -> None:
        async def beat() -> None:
            while True:
                self.send(self.heartbeat())
                await asyncio.sleep(period)

        self._hb_task = asyncio.create_task(beat())

    async def stop_heartbeats(self) -> None:
        if self._hb_task is not None:
            self._hb_task.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await self._hb_task
            self._hb_task = None

    def of_type(self, msgid: int) -> list[mavlink.MAVLink_message]:
        return [m for m in self.received if m.get_msgId() == msgid]

    async def wait(self, pred: Callable[[], bool], timeout: float = 2.0) -> None:
        for _ in range(int(timeout / 0.005)):
            if pred():
                return
            await asyncio.sleep(0.005)
        raise AssertionError("condition not met in time")

    async def close(self) -> None:
        await self.stop_heartbeats()
        asyncio.get_running_loop().remove_reader(self.master)
        for fd in (self.master, self.slave):
            with contextlib.suppress(OSError):
                os.close(fd)


async def opened(
    sysid: int = 2, **cfg: object
) -> tuple[FakeLLC, HardwareVehicle, MonotonicClock]:
    llc = FakeLLC(sysid=sysid)
    clock = MonotonicClock()
    veh = HardwareVehicle(HardwareConfig(port=llc.path, **cfg), sysid, clock=clock,
                          role="follower" if sysid == 1 else "leader")
    await veh.open()
    await llc.wait(lambda: veh.port_open)
    return llc, veh, clock


def with_llc(body: Callable[..., Awaitable[None]], sysid: int = 2, **cfg: object) -> None:
    async def main() -> None:
        llc, veh, clock = await opened(sysid, **cfg)
        try:
            await body(llc, veh, clock)
        finally:
            await veh.close()
            await llc.close()

    run(main())


async def next_sample(veh: HardwareVehicle, it=None):
    return await asyncio.wait_for(anext(it if it is not None else veh.samples()), 2.0)


# ---------------------------------------------------------------------- sensors


def test_sample_units_and_frames_for_a_leader() -> None:
    async def body(llc: FakeLLC, veh: HardwareVehicle, clock: MonotonicClock) -> None:
        it = veh.samples()
        llc.send(llc.stw(0.45), llc.position(30.0, -12.0))
        t0 = clock.now()
        llc.send(llc.attitude(-2.5, 0.1))  # yaw in MAVLink is already NED: 0 north, cw
        s = await next_sample(veh, it)
        assert t0 <= s.t <= clock.now()  # stamped on arrival, vehicle clock
        assert s.heading == pytest.approx(-2.5, abs=1e-6)
        assert s.yaw_rate == pytest.approx(0.1, rel=1e-6)
        assert s.surge == pytest.approx(0.45, rel=1e-6)
        assert s.x == pytest.approx(30.0, abs=0.006) and s.y == pytest.approx(-12.0, abs=0.005)
        llc.send(llc.attitude(math.pi / 2, -0.2))  # east
        s = await next_sample(veh, it)
        assert s.heading == pytest.approx(math.pi / 2, abs=1e-6) and s.yaw_rate < 0
        assert veh.truth is None and veh.report()["gnss_fixes"] == 1

    with_llc(body)


def test_yaw_rate_falls_back_to_scaled_imu_and_stale_values_give_no_sample() -> None:
    async def body(llc: FakeLLC, veh: HardwareVehicle, clock: MonotonicClock) -> None:
        it = veh.samples()
        llc.send(llc.attitude(0.3, 0.0))  # no speed through water yet: incomplete
        imu = llc.mav.scaled_imu_encode(0, 0, 0, -1000, 0, 0, 50, 0, 0, 0)  # zgyro 50 mrad/s
        llc.send(llc.stw(0.3), imu, llc.attitude(0.3, math.nan))
        s = await next_sample(veh, it)
        assert s.yaw_rate == pytest.approx(0.05)
        assert s.x is None  # no position received yet
        assert veh.report()["incomplete"] == 1
        await asyncio.sleep(0.25)  # sensor_timeout 0.2 s: the STW value is now too old
        llc.send(llc.attitude(0.3, 0.1))
        await llc.wait(lambda: veh.report()["incomplete"] == 2)
        assert veh.counters.samples == 1

    with_llc(body, sensor_timeout=0.2)


def test_follower_position_is_truth_only_and_gps_raw_int_needs_a_3d_fix() -> None:
    async def body(llc: FakeLLC, veh: HardwareVehicle, clock: MonotonicClock) -> None:
        it = veh.samples()
        lat, lon = FRAME.to_latlon_e7(-40.0, 25.0)
        raw = llc.mav.gps_raw_int_encode
        llc.send(raw(0, 2, lat, lon, 0, 100, 100, 0, 0, 8))  # 2D fix: not used
        assert veh.truth is None
        llc.send(raw(0, 3, lat, lon, 0, 100, 100, 0, 0, 8), llc.position(99.0, 99.0))
        llc.send(llc.stw(0.2), llc.attitude(1.0, 0.0))
        s = await next_sample(veh, it)
        assert s.x is None and s.y is None  # the follower never navigates on GNSS
        truth = veh.truth
        assert truth is not None  # ... but logs it; GLOBAL_POSITION_INT ignored (source)
        assert truth.x == pytest.approx(-40.0, abs=0.006)
        assert truth.y == pytest.approx(25.0, abs=0.005)
        rep = veh.report()
        assert rep["no_fix"] == 1 and rep["truth"]["x"] == pytest.approx(-40.0, abs=0.006)

    with_llc(body, sysid=1, position_source="gps_raw_int")


class ManualClock(Clock):
    """A vehicle clock the test sets (``t`` [s])."""

    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def now(self) -> float:
        return self.t

    async def sleep_until(self, t: float) -> None:
        self.t = max(self.t, t)


# ---------------------------------------------------------------------- common clock (GNSS time)
UTC_US = 1_800_000_000_000_000  # 2027-01-15 [us since the Unix epoch]


def test_gnss_time_from_system_time_sets_the_common_offset() -> None:
    """Before the first SYSTEM_TIME a sample has no common time (None); 0 (unknown) is not a
    time; a valid one gives common_offset = UTC - vehicle time of arrival [s]."""

    async def body(llc: FakeLLC, veh: HardwareVehicle, clock: MonotonicClock) -> None:
        it = veh.samples()
        llc.send(llc.stw(0.5), llc.attitude(0.0, 0.0))
        assert (await next_sample(veh, it)).common_offset is None
        llc.send(llc.mav.system_time_encode(0, 1000), llc.attitude(0.0, 0.0))  # 0: unknown
        assert (await next_sample(veh, it)).common_offset is None
        t0 = clock.now()
        llc.send(llc.mav.system_time_encode(UTC_US, 2000), llc.attitude(0.0, 0.0))
        s = await next_sample(veh, it)
        t1 = clock.now()
        assert UTC_US / 1e6 - t1 <= s.common_offset <= UTC_US / 1e6 - t0
        rep = veh.report()
        assert rep["time_source"] == "system_time" and rep["common_offset"] == s.common_offset
        assert rep["time_messages"] == 1 and rep["no_time"] == 1 and rep["time_steps"] == 0

    with_llc(body)


def _llc_bytes(*msgs: str | tuple) -> bytes:
    """Frames from the LLC (sysid 2, component 1), built from (encoder name, *args)."""
    mav = mavlink.MAVLink(None, 2, 1)
    return b"".join(pack(mav, getattr(mav, f"{m[0]}_encode")(*m[1:])) for m in msgs)


SAMPLE = (("named_value_float", 0, b"STW", 0.5), ("attitude", 0, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0))


def _offsets(veh: HardwareVehicle, clock: ManualClock, steps: list[tuple[float, tuple]]
             ) -> list[float | None]:
    """Feed (vehicle time [s], message) pairs, each followed by a sample; their offsets."""
    out = []
    for t, msg in steps:
        clock.t = t
        veh._on_bytes(_llc_bytes(msg, *SAMPLE))
        out.append(veh._queue.get_nowait().common_offset)
    return out


def test_system_time_transitions_on_a_manual_clock() -> None:
    clock = ManualClock()
    veh = HardwareVehicle(HardwareConfig(), 2, clock=clock, role="leader")
    utc = UTC_US / 1e6
    got = _offsets(veh, clock, [
        (1.0, ("heartbeat", 11, 0, 0, 0, 4)),  # no time yet
        (2.0, ("system_time", 1_000_000_000_000_000, 0)),  # 2001: not a GNSS time
        (3.0, ("system_time", UTC_US, 0)),  # first time: offset utc - 3
        (4.0, ("heartbeat", 11, 0, 0, 0, 4)),  # held between time messages
        (5.0, ("system_time", UTC_US + 2_000_500, 0)),  # 2.0005 s later at 2 s: jitter
        (6.0, ("system_time", UTC_US + 5_000_000, 0)),  # 3 s later at 1 s: a 2 s step
        (7.0, ("system_time", 5_000_000_000_000_000, 0)),  # 2128: garbage, offset kept
    ])
    assert got[:2] == [None, None]
    assert got[2:] == [utc - 3.0, utc - 3.0, pytest.approx(utc - 3.0 + 0.0005, abs=1e-6),
                       utc - 1.0, utc - 1.0]
    assert (veh.hw.time_messages, veh.hw.no_time, veh.hw.time_steps) == (3, 2, 1)


def test_gps_raw_int_time_only_as_a_unix_time_with_a_fix() -> None:
    clock = ManualClock()
    veh = HardwareVehicle(HardwareConfig(time_source="gps_raw_int"), 2, clock=clock,
                          role="leader")
    lat, lon = FRAME.to_latlon_e7(10.0, 20.0)

    def raw(usec: int, fix: int) -> tuple:
        return ("gps_raw_int", usec, fix, lat, lon, 0, 100, 100, 0, 0, 8)

    got = _offsets(veh, clock, [
        (1.0, raw(12_000_000, 3)),  # time since boot (ArduPilot, PX4): not a Unix time
        (2.0, raw(UTC_US, 1)),  # no fix: not trusted
        (3.0, raw(UTC_US, 2)),  # 2D fix: taken
        (4.0, ("system_time", UTC_US + 9_000_000_000, 0)),  # not the source: ignored
    ])
    assert got == [None, None, UTC_US / 1e6 - 3.0, UTC_US / 1e6 - 3.0]
    assert (veh.hw.time_messages, veh.hw.no_time) == (1, 2)
    assert veh.gnss is None  # position_source is still GLOBAL_POSITION_INT


def test_host_and_vehicle_time_sources() -> None:
    """'host': this computer's real-time clock at each sample; 'vehicle': offset 0 (the
    daemon's clock is the common clock, the behaviour before issue 9)."""
    clock = ManualClock(42.0)
    host = HardwareVehicle(HardwareConfig(time_source="host"), 2, clock=clock, role="leader")
    before = time.time()
    (off,) = _offsets(host, clock, [(42.0, ("system_time", UTC_US, 0))])  # SYSTEM_TIME unused
    assert before - 42.0 - 1e-3 <= off <= time.time() - 42.0 + 1e-3
    own = HardwareVehicle(HardwareConfig(time_source="vehicle"), 2, clock=clock, role="leader")
    assert own.common_offset == 0.0
    assert _offsets(own, clock, [(43.0, ("system_time", UTC_US, 0))]) == [0.0]


# ---------------------------------------------------------------------- commands, heartbeats


def test_commands_arrive_as_set_actuator_control_target() -> None:
    async def body(llc: FakeLLC, veh: HardwareVehicle, clock: MonotonicClock) -> None:
        await veh.command(0.5, 20.0, 20.0)  # no LLC heartbeat yet: link down, sent as zero
        llc.send(llc.heartbeat())
        await llc.wait(lambda: veh.link_up)
        await veh.command(12.25, 50.0, -30.0)
        await veh.command(12.35, 180.0, math.inf)  # clamped / sanitised
        await llc.wait(lambda: len(llc.of_type(SAC)) >= 3)
        first, m, clamp = llc.of_type(SAC)[:3]
        assert first.controls[:2] == [0.0, 0.0]
        assert m.time_usec == 12_250_000 and m.group_mlx == 0
        assert (m.target_system, m.target_component) == (2, 1)
        assert m.controls[0] == pytest.approx(0.5) and m.controls[1] == pytest.approx(-0.3)
        assert m.controls[2:] == [0.0] * 6
        assert clamp.controls[:2] == [1.0, 0.0]
        assert m.get_srcSystem() == 2 and m.get_srcComponent() == 191
        rep = veh.report()
        assert rep["commands_zeroed"] == 1 and rep["bad_commands"] == 1

    with_llc(body)


def test_own_heartbeat_identity_and_rate() -> None:
    async def body(llc: FakeLLC, veh: HardwareVehicle, clock: MonotonicClock) -> None:
        hb_id = mavlink.MAVLINK_MSG_ID_HEARTBEAT
        await llc.wait(lambda: len(llc.of_type(hb_id)) >= 3, timeout=2.0)
        hb = llc.of_type(hb_id)[0]
        assert hb.type == mavlink.MAV_TYPE_SUBMARINE and hb.autopilot == 0
        assert (hb.get_srcSystem(), hb.get_srcComponent()) == (1, 191)
        assert veh.report()["heartbeats_tx"] >= 3

    with_llc(body, sysid=1, heartbeat_period=0.2)


def test_watchdog_zeroes_thrust_until_heartbeats_return() -> None:
    async def body(llc: FakeLLC, veh: HardwareVehicle, clock: MonotonicClock) -> None:
        llc.start_heartbeats(0.05)
        await llc.wait(lambda: veh.link_up)
        await veh.command(1.0, 40.0, 40.0)
        await llc.wait(lambda: any(m.controls[0] == pytest.approx(0.4) for m in llc.of_type(SAC)))
        n = len(llc.of_type(SAC))
        await asyncio.sleep(0.5)  # longer than watchdog_timeout, with heartbeats: stays up
        assert veh.link_up and veh.report()["watchdog_trips"] == 0
        await llc.stop_heartbeats()
        await llc.wait(lambda: not veh.link_up, timeout=2.0)
        await llc.wait(lambda: len(llc.of_type(SAC)) > n)  # zero sent unprompted
        assert llc.of_type(SAC)[n].controls[:2] == [0.0, 0.0]
        await veh.command(2.0, 60.0, 60.0)  # while down: still zero
        await llc.wait(lambda: len(llc.of_type(SAC)) > n + 1)
        assert llc.of_type(SAC)[n + 1].controls[:2] == [0.0, 0.0]
        llc.start_heartbeats(0.05)
        await llc.wait(lambda: veh.link_up)
        await veh.command(3.0, 60.0, 60.0)
        await llc.wait(lambda: len(llc.of_type(SAC)) > n + 2)
        assert llc.of_type(SAC)[-1].controls[:2] == [pytest.approx(0.6)] * 2
        rep = veh.report()
        assert rep["watchdog_trips"] == 1 and rep["link_ups"] == 2 and rep["commands_zeroed"] == 1

    with_llc(body, watchdog_timeout=0.3)


def test_watchdog_threshold_on_a_manual_clock() -> None:
    clock = ManualClock(10.0)
    veh = HardwareVehicle(HardwareConfig(watchdog_timeout=1.0), 2, clock=clock, role="leader")
    llc = mavlink.MAVLink(None, 2, 1)
    veh._on_bytes(pack(llc, llc.heartbeat_encode(11, 0, 0, 0, 4)))
    assert veh.link_up
    clock.t = 10.99
    veh.check_watchdog()
    assert veh.link_up
    clock.t = 11.01
    veh.check_watchdog()
    assert not veh.link_up and veh.report()["watchdog_trips"] == 1
    veh._on_bytes(pack(llc, llc.heartbeat_encode(11, 0, 0, 0, 4)))
    assert veh.link_up and veh.report()["link_ups"] == 2


# ---------------------------------------------------------------------- robustness


def test_garbage_on_the_line_is_survived_and_counted() -> None:
    async def body(llc: FakeLLC, veh: HardwareVehicle, clock: MonotonicClock) -> None:
        rng = random.Random(7)
        it = veh.samples()
        llc.send(llc.stw(0.5))
        n = 40
        for k in range(n):
            junk = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 40)))
            if k % 4 == 0:  # junk that starts like a frame: marker, length, known msgid
                junk = b"\xfd\x1c\x00\x00\x07\x02\x01\x1e\x00\x00" + junk
            good = llc.frame(llc.attitude(0.01 * k, 0.0))
            if k % 5 == 0:  # a corrupted copy of a frame right before the good one
                bad = bytearray(llc.frame(llc.attitude(9.0, 9.0)))
                bad[12] ^= 0x40
                junk += bytes(bad)
            llc.write(junk + good)
        llc.send(llc.stw(0.5))  # completes any candidate still waiting for bytes
        llc.write(bytes(300))
        got = [await next_sample(veh, it) for _ in range(n)]
        assert [s.heading for s in got] == pytest.approx([0.01 * k for k in range(n)], abs=1e-6)
        rep = veh.report()
        assert rep["malformed"] >= n and rep["garbage_bytes"] > 0
        # the link still works both ways
        await veh.command(5.0, 10.0, 10.0)
        await llc.wait(lambda: len(llc.of_type(SAC)) >= 1)

    with_llc(body)


def test_foreign_frames_are_ignored() -> None:
    async def body(llc: FakeLLC, veh: HardwareVehicle, clock: MonotonicClock) -> None:
        other = mavlink.MAVLink(None, 9, 1)  # another system on the same wire
        llc.write(pack(other, other.heartbeat_encode(11, 0, 0, 0, 4)))
        llc.write(pack(other, other.attitude_encode(0, 0, 0, 1.0, 0, 0, 0)))
        gps = mavlink.MAVLink(None, 2, 220)  # heartbeat from another component of the LLC
        llc.write(pack(gps, gps.heartbeat_encode(11, 0, 0, 0, 4)))
        await llc.wait(lambda: veh.counters.foreign == 3)
        assert not veh.link_up and veh.counters.samples == 0

    with_llc(body)


def test_port_disappears_and_is_reopened(tmp_path: Path) -> None:
    async def main() -> None:
        link = tmp_path / "ttyLLC"
        llc = FakeLLC()
        link.symlink_to(llc.path)
        veh = HardwareVehicle(
            HardwareConfig(port=str(link), reopen_initial=0.05, reopen_max=0.2), 2, role="leader"
        )
        await veh.open()
        llc2: FakeLLC | None = None
        try:
            await llc.wait(lambda: veh.port_open)
            llc.send(llc.heartbeat())
            await llc.wait(lambda: veh.link_up)
            # Unplugged: the name goes first, as udev removes it, so the driver's retries
            # never open the freed pty (which the kernel may hand to another process).
            link.unlink()
            await llc.close()
            await llc.wait(lambda: not veh.port_open and not veh.link_up)
            await llc.wait(lambda: veh.report()["open_failures"] >= 2)  # retrying meanwhile
            llc2 = FakeLLC()  # plugged back in, under the same name
            link.symlink_to(llc2.path)
            await llc2.wait(lambda: veh.port_open, timeout=3.0)
            llc2.send(llc2.heartbeat(), llc2.stw(0.1), llc2.attitude(0.2, 0.0))
            s = await next_sample(veh)
            assert s.heading == pytest.approx(0.2, abs=1e-6) and veh.link_up
            await veh.command(9.0, 25.0, 25.0)
            await llc2.wait(lambda: any(m.controls[0] == pytest.approx(0.25)
                                        for m in llc2.of_type(SAC)))  # fmt: skip
            rep = veh.report()
            assert rep["reopens"] >= 1 and rep["reopens"] == rep["port_losses"]
        finally:
            await veh.close()
            await llc.close()
            if llc2 is not None:
                await llc2.close()

    run(main())


def test_close_zeroes_thrust() -> None:
    async def main() -> None:
        llc, veh, _ = await opened()
        try:
            llc.send(llc.heartbeat())
            await llc.wait(lambda: veh.link_up)
            await veh.command(1.0, 70.0, 70.0)
            await veh.close()
            await llc.wait(lambda: len(llc.of_type(SAC)) >= 2)
            assert llc.of_type(SAC)[-1].controls[:2] == [0.0, 0.0]
            assert not veh.port_open
        finally:
            await llc.close()

    run(main())


# ---------------------------------------------------------------------- frame splitter


def _frames(n: int) -> list[bytes]:
    mav = mavlink.MAVLink(None, 2, 1)
    return [pack(mav, mav.attitude_encode(k, 0, 0, 0.1 * k, 0, 0, 0)) for k in range(n)]


def test_stream_parser_any_chunking() -> None:
    frames = _frames(10)
    data = b"".join(frames)
    for chunk in (1, 3, 7, 64):
        p = MavParser()
        out = []
        for i in range(0, len(data), chunk):
            out += p.feed(data[i : i + chunk])
        assert [m.yaw for m in out] == pytest.approx([0.1 * k for k in range(10)])
        assert p.stats.garbage_bytes == 0 and p.stats.bad_frames == 0


def test_parser_never_loses_a_frame_behind_a_false_start() -> None:
    frames = _frames(3)
    # a marker whose declared length swallows the next two frames in pymavlink's parser
    false_start = b"\xfd\xff\x00\x00\x00\x02\x01\x1e\x00\x00"
    data = false_start + b"".join(frames) + bytes(300)
    ref = mavlink.MAVLink(None)
    ref.robust_parsing = True
    ref_ok = [m for m in ref.parse_buffer(data) or [] if m.get_type() == "ATTITUDE"]
    assert len(ref_ok) < 3  # pymavlink's stream parser loses frames here
    for feed in ("stream", "packet"):
        p = MavParser()
        out = p.feed(data) if feed == "stream" else p.parse_packet(data)
        assert len(out) == 3
        assert p.stats.bad_frames == 1


def test_parser_survives_random_bytes() -> None:
    rng = random.Random(1)
    p = MavParser()
    for _ in range(300):
        p.feed(bytes(rng.randrange(256) for _ in range(rng.randrange(0, 200))))
        p.parse_packet(bytes(rng.randrange(256) for _ in range(rng.randrange(0, 200))))
    good = _frames(1)[0]
    assert len(p.feed(bytes(300) + good)) == 1  # flush any partial candidate, then a frame


def test_config_validation() -> None:
    with pytest.raises(ConfigError, match="reopen_max"):
        validate(HardwareConfig, {"reopen_initial": 5.0, "reopen_max": 1.0}, "v.toml", "vehicle")
    with pytest.raises(ConfigError, match="stw_name"):
        validate(HardwareConfig, {"stw_name": "SPEED_THROUGH_WATER"}, "v.toml", "vehicle")
