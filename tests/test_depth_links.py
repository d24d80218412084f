"""Depth and the vertical command over the vehicle links: the pressure conversion, the
HIL link (real UDP on loopback, both ends) and the hardware link (a real pty, the test
playing an ArduSub-style LLC)."""

from __future__ import annotations

import asyncio
import math

import pytest
from test_vehicle_hardware import SAC, FakeLLC, HardwareVehicle, MonotonicClock, with_llc
from test_vehicle_hil import answer_for, next_sample, with_link

from medusa_onboard.common.config import ConfigError, validate
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.vehicle.base import pack
from medusa_onboard.links.vehicle.config import HardwareConfig
from medusa_onboard.links.vehicle.pressure import (
    SURFACE_HPA,
    depth_to_pressure,
    pressure_to_depth,
)


def test_pressure_is_hydrostatic_sea_water():
    assert depth_to_pressure(0.0) == SURFACE_HPA == 1013.25
    # 10 m of sea water: rho g h = 1025 * 9.80665 * 10 Pa = 1005.18 hPa, i.e. 1 dbar ~ 0.995 m
    assert depth_to_pressure(10.0) - SURFACE_HPA == pytest.approx(1005.18, abs=0.01)
    assert pressure_to_depth(SURFACE_HPA + 100.0) == pytest.approx(0.9948, abs=1e-4)
    for z in (-0.05, 0.0, 3.7, 99.0):
        assert pressure_to_depth(depth_to_pressure(z, 1020.0), 1020.0) == pytest.approx(z)


# ---------------------------------------------------------------------- HIL


def test_hil_carries_the_depth_reading_and_the_vertical_command():
    async def body(clock, veh, world, it) -> None:
        stamp = world.send_sensors(1.0, 0.3, 0.0, 0.5, depth=12.345)
        s = await next_sample(it)
        assert s.depth == pytest.approx(12.345, abs=1e-4)  # float32 hPa: ~1e-6 m
        await veh.command(s.t, 10.0, 20.0, 37.5)
        a = await answer_for(world, stamp)
        assert (a.port, a.stbd) == pytest.approx((10.0, 20.0))
        assert a.vert == pytest.approx(37.5, rel=1e-6)
        stamp = world.send_sensors(1.1, 0.3, 0.0, 0.5)  # no reading: no pressure bit
        s = await next_sample(it)
        assert s.depth is None
        await veh.command(s.t, 10.0, 20.0, -250.0)  # clamped like the others
        assert (await answer_for(world, stamp)).vert == -100.0
        stamp = world.send_sensors(1.2, 0.3, 0.0, 0.5, depth=0.0)
        s = await next_sample(it)
        assert s.depth == pytest.approx(0.0, abs=1e-4)
        await veh.command(s.t, 0.0, 0.0)  # a surface vehicle's command: vertical 0
        assert (await answer_for(world, stamp)).vert == 0.0

    with_link(1, body)


def test_hil_a_flagged_bad_pressure_is_a_malformed_frame():
    async def body(clock, veh, world, it) -> None:
        from medusa_onboard.links.vehicle.hil import SENSOR_FIELDS
        for p in (math.nan, -5.0):
            msg = world._mav.hil_sensor_encode(
                2_000_000, 0, 0, 0, 0, 0, 0.0, 0.27, 0.0, 0.35, p, 0.0, 0, 0,
                SENSOR_FIELDS | mavlink.HIL_SENSOR_UPDATED_ABS_PRESSURE)
            world._send(pack(world._mav, msg))
        await asyncio.sleep(0.1)
        assert veh.counters.malformed == 2 and veh.counters.samples == 0
        world.send_sensors(2.1, 0.0, 0.0, 0.0, depth=4.0)  # the link goes on
        assert (await next_sample(it)).depth == pytest.approx(4.0, abs=1e-4)

    with_link(1, body)


def test_hil_world_drops_a_non_finite_vertical_command():
    async def body(clock, veh, world, it) -> None:
        stamp = world.send_sensors(3.0, 0.0, 0.0, 0.0, depth=1.0)
        s = await next_sample(it)
        controls = [0.1, 0.1, math.nan] + [0.0] * 13
        bad = veh._mav.hil_actuator_controls_encode(stamp, controls, 0, 1)
        veh._send(pack(veh._mav, bad))
        await asyncio.sleep(0.1)
        assert world.poll_actuators() is None and world.malformed == 1
        await veh.command(s.t, 0.0, 0.0, 5.0)
        assert (await answer_for(world, stamp)).vert == pytest.approx(5.0, rel=1e-6)

    with_link(1, body)


# ---------------------------------------------------------------------- hardware


def _pressure(llc: FakeLLC, hpa: float, second: bool = True) -> mavlink.MAVLink_message:
    enc = llc.mav.scaled_pressure2_encode if second else llc.mav.scaled_pressure_encode
    return enc(0, hpa, 0.0, 1500)


def test_hardware_depth_from_scaled_pressure2_and_vertical_command_in_controls_2():
    async def body(llc: FakeLLC, veh: HardwareVehicle, clock: MonotonicClock) -> None:
        it = veh.samples()
        llc.send(llc.stw(0.4), llc.attitude(0.1, 0.0))
        s = await next_sample_hw(veh, it)
        assert s.depth is None  # no pressure yet
        llc.send(_pressure(llc, 1020.0 + 100.5 * 7.5, second=False))  # not the configured one
        llc.send(_pressure(llc, 1020.0 + 100.5 * 7.5), llc.stw(0.4), llc.attitude(0.1, 0.0))
        s = await next_sample_hw(veh, it)
        assert s.depth == pytest.approx(pressure_to_depth(1020.0 + 100.5 * 7.5, 1020.0))
        assert s.depth == pytest.approx(7.5, abs=0.01)
        llc.send(_pressure(llc, math.nan), llc.stw(0.4), llc.attitude(0.1, 0.0))
        await next_sample_hw(veh, it)
        rep = veh.report()
        assert rep["depth_readings"] == 1 and rep["bad_pressure"] == 1
        await asyncio.sleep(0.25)  # sensor_timeout 0.2 s: the depth reading is stale now
        llc.send(llc.stw(0.4), llc.attitude(0.1, 0.0))
        assert (await next_sample_hw(veh, it)).depth is None

        llc.send(llc.heartbeat())
        await llc.wait(lambda: veh.link_up)
        await veh.command(5.0, 10.0, 10.0, -40.0)
        await llc.wait(lambda: any(m.controls[2] != 0.0 for m in llc.of_type(SAC)))
        m = [m for m in llc.of_type(SAC) if m.controls[2] != 0.0][0]
        assert m.controls[2] == pytest.approx(-0.4) and m.controls[3:] == [0.0] * 5

    with_llc(body, sysid=1, sensor_timeout=0.2, surface_pressure=1020.0)


def test_hardware_depth_from_scaled_pressure_or_none():
    async def first(llc: FakeLLC, veh: HardwareVehicle, clock: MonotonicClock) -> None:
        it = veh.samples()
        llc.send(_pressure(llc, 5000.0), _pressure(llc, depth_to_pressure(3.0), second=False),
                 llc.stw(0.4), llc.attitude(0.1, 0.0))
        assert (await next_sample_hw(veh, it)).depth == pytest.approx(3.0, abs=1e-4)

    async def none(llc: FakeLLC, veh: HardwareVehicle, clock: MonotonicClock) -> None:
        it = veh.samples()
        llc.send(_pressure(llc, 1500.0), llc.stw(0.4), llc.attitude(0.1, 0.0))
        assert (await next_sample_hw(veh, it)).depth is None
        assert veh.report()["depth_readings"] == 0

    with_llc(first, sysid=1, pressure_source="scaled_pressure")
    with_llc(none, sysid=2, pressure_source="none")


def test_hardware_pressure_config_is_checked(tmp_path):
    with pytest.raises(ConfigError, match="pressure_source"):
        validate(HardwareConfig, {"pressure_source": "bar30"}, tmp_path / "v.toml")
    with pytest.raises(ConfigError, match="surface_pressure"):
        validate(HardwareConfig, {"surface_pressure": 0.0}, tmp_path / "v.toml")


async def next_sample_hw(veh: HardwareVehicle, it):
    return await asyncio.wait_for(anext(it), 2.0)
