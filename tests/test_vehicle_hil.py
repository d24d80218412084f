"""SITL vehicle link: HilVehicle against a real HilWorldLink over UDP on loopback."""

from __future__ import annotations

import asyncio
import math
import socket
import threading
from collections.abc import AsyncIterator, Awaitable, Callable

import pytest
from pydantic import TypeAdapter, ValidationError

from medusa_onboard.common.clock import LockstepClock, MonotonicClock
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.vehicle import HardwareVehicle, VehicleConfig, make_vehicle
from medusa_onboard.links.vehicle.base import pack
from medusa_onboard.links.vehicle.hil import (
    HilConfig,
    HilVehicle,
    heading_to_mag,
    hil_ports,
    mag_to_heading,
    pressure_to_surge,
    surge_to_pressure,
)
from medusa_onboard.roles.core_io import NavSample
from sitl.multiprocess.hil_world import ActuatorAnswer, HilWorldLink

F32 = 1e-6  # float32 round trip of O(1) values, relative


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(coro: Awaitable[None], timeout: float = 10.0) -> None:
    asyncio.run(asyncio.wait_for(coro, timeout))


Body = Callable[
    [LockstepClock, HilVehicle, HilWorldLink, AsyncIterator[NavSample]], Awaitable[None]
]


def with_link(sysid: int, body: Body, cfg: HilConfig | None = None,
              role: str | None = None) -> None:
    """Run ``body`` with an open vehicle end and a world end talking to each other
    (``role``: default the paper's, the follower 1 and leaders 2, 3)."""

    async def main() -> None:
        wport, vport = free_udp_port(), free_udp_port()
        clock = LockstepClock()
        veh = HilVehicle(clock, sysid, ("127.0.0.1", wport), vport, cfg=cfg,
                         role=role or ("follower" if sysid == 1 else "leader"))
        await veh.open()
        world = HilWorldLink(sysid, ("127.0.0.1", vport), wport)
        try:
            await body(clock, veh, world, veh.samples())
        finally:
            await veh.close()
            world.close()

    run(main())


async def next_sample(it: AsyncIterator[NavSample]) -> NavSample:
    return await asyncio.wait_for(anext(it), 2.0)


async def answer_for(world: HilWorldLink, stamp: int) -> ActuatorAnswer:
    """Poll the (non-blocking) world end until the answer to ``stamp`` arrives."""
    for _ in range(2000):
        a = world.poll_actuators()
        if a is not None and a.time_usec >= stamp:
            return a
        await asyncio.sleep(0.001)
    raise AssertionError(f"no answer for {stamp}")


# ---------------------------------------------------------------------- encodings


def test_ports_derive_from_base_and_sysid() -> None:
    assert hil_ports(14600, 1) == (14610, 14611)
    assert hil_ports(14600, 3) == (14630, 14631)
    blocks = [set(range(hil_ports(20000, s)[0], hil_ports(20000, s)[0] + 10)) for s in (1, 2, 3)]
    assert not (blocks[0] & blocks[1]) and not (blocks[1] & blocks[2])


@pytest.mark.parametrize("psi", [0.0, 0.5, math.pi / 2, 3.0, -math.pi, -2.0, -math.pi / 2])
def test_heading_as_magnetic_field(psi: float) -> None:
    x, y, z = heading_to_mag(psi)
    assert mag_to_heading(x, y) == pytest.approx(psi, abs=1e-12)
    assert z > 0  # field points down in the northern hemisphere
    if psi == math.pi / 2:  # nose east: north (the field) is to port, -y in the body frame
        assert x == pytest.approx(0.0, abs=1e-12) and y < 0


@pytest.mark.parametrize("u", [0.0, 0.5, 1.6, -0.3, 1e-4])
def test_speed_as_signed_dynamic_pressure(u: float) -> None:
    q = surge_to_pressure(u)
    assert math.copysign(1.0, q) == math.copysign(1.0, u)
    assert pressure_to_surge(q) == pytest.approx(u, rel=1e-12, abs=1e-15)
    assert surge_to_pressure(0.5) == pytest.approx(0.5 * 1025 * 0.25 / 100)  # 1.28 hPa


def test_world_end_is_loopback_only() -> None:
    with pytest.raises(ValueError, match="loopback"):
        HilVehicle(LockstepClock(), 2, ("10.0.0.1", 14620), 0, role="leader")
    with pytest.raises(ValueError, match="loopback"):
        HilWorldLink(2, ("example.com", 14621), 0)


# ---------------------------------------------------------------------- lockstep round trip


def test_leader_round_trip_sensors_clock_and_answer() -> None:
    async def body(clock, veh, world, it) -> None:
        stamp = world.send_sensors(12.3, heading=-2.2, yaw_rate=0.07, surge=0.48,
                                   x=35.5, y=-60.25, vn=0.3, ve=-0.2)  # fmt: skip
        assert stamp == 12_300_000
        s = await next_sample(it)
        assert clock.now() == s.t == stamp / 1e6  # lockstep: exactly the stamp
        assert s.heading == pytest.approx(-2.2, abs=F32)
        assert s.yaw_rate == pytest.approx(0.07, rel=F32)
        assert s.surge == pytest.approx(0.48, rel=F32)
        assert s.x == pytest.approx(35.5, abs=0.006)  # 1e-7 deg quantisation
        assert s.y == pytest.approx(-60.25, abs=0.005)
        assert veh.truth is None  # a leader's fix is navigation, not truth

        await veh.command(s.t, 42.0, -17.5)
        a = await answer_for(world, stamp)
        assert a.time_usec == stamp
        assert a.port == pytest.approx(42.0, rel=F32)
        assert a.stbd == pytest.approx(-17.5, rel=F32)
        assert world.latest_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert world.latest_mode & mavlink.MAV_MODE_FLAG_HIL_ENABLED
        rep = veh.report()
        assert rep["answered"] == 1 and rep["samples"] == 1 and rep["commands"] == 1
        assert rep["link_up"] and not rep["pending"]

    with_link(2, body)


def test_follower_never_gets_a_position() -> None:
    async def body(clock, veh, world, it) -> None:
        for k in range(3):
            stamp = world.send_sensors(0.1 * k, 0.4, 0.0, 0.5, x=-10.0 - k, y=7.0, vn=0.5)
            s = await next_sample(it)
            assert s.x is None and s.y is None
            await veh.command(s.t, 10.0, 10.0)
            await answer_for(world, stamp)
        truth = veh.truth
        assert truth is not None and truth.t == pytest.approx(0.2)
        assert truth.x == pytest.approx(-12.0, abs=0.006)
        assert truth.y == pytest.approx(7.0, abs=0.005)
        rep = veh.report()
        assert rep["truth"]["x"] == pytest.approx(-12.0, abs=0.006) and not rep["uses_gnss"]
        assert rep["gnss_fixes"] == 3

    with_link(1, body)


@pytest.mark.parametrize(("sysid", "role", "kind"), [
    (4, "follower", mavlink.MAV_TYPE_SUBMARINE), (1, "leader", mavlink.MAV_TYPE_SURFACE_BOAT)])
def test_the_heartbeat_type_and_gnss_come_from_the_role_not_the_id(
        sysid: int, role: str, kind: int) -> None:
    async def body(clock, veh, world, it) -> None:
        stamp = world.send_sensors(0.0, 0.0, 0.0, 0.0, x=5.0, y=6.0)
        nav = await next_sample(it)
        await veh.command(0.0, 0.0, 0.0)
        await answer_for(world, stamp)
        assert world.last_heartbeat.type == kind
        assert world.last_heartbeat.get_srcSystem() == sysid
        assert veh.uses_gnss == (role == "leader")  # a follower never navigates on GNSS
        assert (nav.x is None) == (role == "follower")
        assert veh.report()["role"] == role

    with_link(sysid, body, role=role)


def test_an_unknown_role_is_refused() -> None:
    with pytest.raises(ValueError, match="role"):
        HilVehicle(LockstepClock(), 2, ("127.0.0.1", 1), 0, role="boat")


def test_leader_position_held_then_dropped_when_stale() -> None:
    async def body(clock, veh, world, it) -> None:
        ts = [0.0, 0.5, 1.0, 1.1]  # one fix at t = 0; gnss_timeout 1.0 s
        xs = []
        for k, t in enumerate(ts):
            kw = {"x": 5.0, "y": 6.0} if k == 0 else {}
            stamp = world.send_sensors(t, 0.0, 0.0, 0.0, **kw)
            s = await next_sample(it)
            xs.append(s.x)
            await veh.zero()
            await answer_for(world, stamp)
        assert xs[0] == xs[1] == xs[2] == pytest.approx(5.0, abs=0.006)
        assert xs[3] is None

    with_link(3, body)


def test_blocking_world_in_lockstep_with_clock_sleepers_and_heartbeats() -> None:
    """The world as it will run: its own thread, blocking wait_actuators per step."""
    n = 25
    period_us = 100_000

    async def body(clock, veh, world, it) -> None:
        answers: list[ActuatorAnswer | None] = []

        def world_loop() -> None:
            for k in range(n):
                stamp = world.send_sensors(k * period_us / 1e6, 0.1 * k, 0.0, 0.5, x=1.0, y=2.0)
                answers.append(world.wait_actuators(stamp, 2.0))

        seen: list[tuple[str, float]] = []

        async def sleeper() -> None:  # a control task sleeping on the lockstep clock
            await clock.sleep_until(1.5)
            seen.append(("woke", clock.now()))

        th = threading.Thread(target=world_loop)
        th.start()
        task = asyncio.create_task(sleeper())
        try:
            async for s in it:
                seen.append(("sample", s.t))
                assert clock.now() == s.t
                await veh.command(s.t, s.t, -s.t)  # answer; echo t so the world can check it
                if veh.counters.samples == n:
                    break
        finally:
            await asyncio.to_thread(th.join, 5.0)
        await asyncio.wait_for(task, 1.0)

        assert [a.time_usec if a else None for a in answers] == [k * period_us for k in range(n)]
        assert all(a.port == pytest.approx(a.time_usec / 1e6, abs=1e-6) for a in answers if a)
        # the sample for t = 1.5 is handed over before the sleeper wakes, and it wakes at 1.5
        i = seen.index(("woke", 1.5))
        assert seen[i - 1] == ("sample", 1.5)
        rep = world.report()
        assert rep["heartbeats"] == 3  # t = 0, 1, 2 s of simulated time
        assert rep["vehicle_type"] == mavlink.MAV_TYPE_SURFACE_BOAT
        assert veh.report()["answered"] == n and veh.report()["missed"] == 0

    with_link(2, body)


def test_follower_heartbeat_is_a_submarine() -> None:
    async def body(clock, veh, world, it) -> None:
        stamp = world.send_sensors(0.0, 0.0, 0.0, 0.0)
        await next_sample(it)
        await veh.command(0.0, 0.0, 0.0)
        await answer_for(world, stamp)
        hb = world.last_heartbeat
        assert hb is not None
        assert hb.type == mavlink.MAV_TYPE_SUBMARINE
        assert hb.autopilot == mavlink.MAV_AUTOPILOT_GENERIC
        assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1

    with_link(1, body)


# ---------------------------------------------------------------------- robustness


def test_repeated_and_stale_frames() -> None:
    async def body(clock, veh, world, it) -> None:
        stamp = world.send_sensors(1.0, 0.0, 0.0, 0.0)
        s = await next_sample(it)
        await veh.command(s.t, 30.0, 30.0)
        await answer_for(world, stamp)
        world.send_sensors(1.0, 0.0, 0.0, 0.0)  # the world retries the same step
        a = await answer_for(world, stamp)
        assert a == (stamp, pytest.approx(30.0), pytest.approx(30.0), 0.0)
        world.send_sensors(0.5, 0.0, 0.0, 0.0)  # older than the last frame
        stamp2 = world.send_sensors(1.1, 0.0, 0.0, 0.0)
        s2 = await next_sample(it)
        assert s2.t == 1.1 and clock.now() == 1.1
        rep = veh.report()
        assert rep["repeats"] == 1 and rep["stale"] == 1
        assert world.answers == 2  # the first answer, its repetition; 1.1 not answered yet
        await veh.command(s2.t, 0.0, 0.0)
        await answer_for(world, stamp2)

    with_link(2, body)


def test_commands_clamped_and_sanitised_and_zero_disarms() -> None:
    async def body(clock, veh, world, it) -> None:
        stamp = world.send_sensors(0.0, 0.0, 0.0, 0.0)
        await next_sample(it)
        await veh.command(0.0, 150.0, math.nan)
        a = await answer_for(world, stamp)
        assert (a.port, a.stbd) == (100.0, 0.0)
        assert veh.report()["bad_commands"] == 1
        await veh.zero()
        for _ in range(1000):
            world.poll_actuators()
            if world.answers == 2:
                break
            await asyncio.sleep(0.001)
        assert world.latest == (stamp, 0.0, 0.0, 0.0)
        assert not world.latest_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert not world.report()["armed"]

    with_link(2, body)


def test_garbage_and_foreign_datagrams_are_counted_and_dropped() -> None:
    async def body(clock, veh, world, it) -> None:
        vaddr = world.vehicle_addr
        # garbage from the world's own address
        world._udp.send_to(b"\xfd\x09garbage-not-a-frame" * 3, vaddr)
        world._udp.send_to(bytes(range(256)), vaddr)
        # a valid HIL_SENSOR from the right address but the wrong system id
        rogue = mavlink.MAVLink(None, 42, 1)
        msg = rogue.hil_sensor_encode(5, 0, 0, 0, 0, 0, 0, 0.2, 0, 0, 0, 0, 0, 0, 0xFFFF)
        world._udp.send_to(pack(rogue, msg), vaddr)
        # a HIL_SENSOR without the fields we need
        w = world._mav
        bad = w.hil_sensor_encode(6, 0, 0, 0, 0, 0, 0, 0.2, 0, 0, 0, 0, 0, 0, 0)
        world._udp.send_to(pack(w, bad), vaddr)
        # valid frames from a stranger's socket: the connected socket never queues them
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
            other.sendto(world.gps_frame(7, 0.0, 0.0, 0.0, 0.0), vaddr)
        stamp = world.send_sensors(2.0, 1.0, 0.0, 0.3)
        s = await next_sample(it)  # the link still works, and only this frame got through
        assert s.t == 2.0 and s.heading == pytest.approx(1.0, abs=F32)
        rep = veh.report()
        assert rep["malformed"] == 3 and rep["foreign"] == 1  # the rogue sysid only
        await veh.command(s.t, 1.0, 1.0)
        await answer_for(world, stamp)
        # and the world end survives garbage too
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
            other.sendto(b"\x00" * 10, ("127.0.0.1", world._udp.local_address[1]))
        veh._transport.sendto(b"\xfd\xfd\xfd")
        await asyncio.sleep(0.05)
        assert world.poll_actuators() is None
        assert world.foreign == 0 and world.malformed == 1  # the stranger never queued

    with_link(2, body)


def test_from_config_and_for_vehicle_agree_on_ports() -> None:
    base = free_udp_port() // 100 * 100 - 2000  # some block below a free port
    base = max(base, 20000)

    async def main() -> None:
        clock = LockstepClock()
        veh = HilVehicle.from_config(HilConfig(base_port=base), clock, 3, role="leader")
        await veh.open()
        world = HilWorldLink.for_vehicle(3, base)
        try:
            stamp = world.send_sensors(0.25, 0.0, 0.0, 0.0)
            s = await next_sample(veh.samples())
            assert s.t == 0.25
            await veh.command(s.t, 5.0, 5.0)
            assert (await answer_for(world, stamp)).time_usec == stamp
        finally:
            await veh.close()
            world.close()

    run(main())


def test_samples_end_on_close() -> None:
    async def main() -> None:
        veh = HilVehicle(LockstepClock(), 2, ("127.0.0.1", free_udp_port()), free_udp_port(),
                         role="leader")
        await veh.open()
        it = veh.samples()
        nxt = asyncio.ensure_future(anext(it))
        await asyncio.sleep(0.01)
        await veh.close()
        with pytest.raises(StopAsyncIteration):
            await asyncio.wait_for(nxt, 1.0)
        await veh.close()  # idempotent
        await veh.command(0.0, 10.0, 10.0)  # after close: dropped, not raised
        assert veh.report()["dropped"] >= 1

    run(main())


def test_config_selects_the_implementation() -> None:
    adapter = TypeAdapter(VehicleConfig)
    hil = adapter.validate_python({"kind": "hil", "base_port": 30000})
    hw = adapter.validate_python({"kind": "hardware", "port": "/dev/ttyS9"})
    veh = make_vehicle(hil, 2, LockstepClock(), role="leader")
    assert isinstance(veh, HilVehicle)
    assert (veh.world_addr[1], veh.local_port) == hil_ports(30000, 2)
    assert isinstance(make_vehicle(hw, 1, MonotonicClock(), role="follower"), HardwareVehicle)
    with pytest.raises(TypeError, match="LockstepClock"):
        make_vehicle(hil, 2, MonotonicClock(), role="leader")
    with pytest.raises(ValidationError):
        adapter.validate_python({"kind": "hil", "base_port": 80})
