"""A leader's clock stepping back (issue 16) in the multi-process SITL: the HIL link takes a
step back of the vehicle clock as at sea, a datagram the network repeats is still no step,
and ``medusa-sitl run`` of a -30 s step completes with the formation kept (truth.csv).

The link tests put a real UDP relay (the "network") between a real HilWorldLink and a real
HilVehicle on loopback, so that a datagram can be repeated exactly as it went by."""

from __future__ import annotations

import asyncio
import json
import logging
import secrets
import socket
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import VEHICLES, free_udp_port, medusa_sitl_argv, short_mission

from medusa_onboard.common.clock import LockstepClock
from medusa_onboard.links.run_token import RUN_TOKEN_ENV
from medusa_onboard.links.vehicle.hil import HilVehicle
from sitl.multiprocess.hil_world import HilWorldLink
from sitl.multiprocess.tables import read_modes, read_table
from sitl.results.metrics import true_errors
from sitl.world import TRUTH_COLUMNS

D = 13.0  # formation side of the improved paper mission [m]
STEP_AT, OFFSET = 40.0, -30.0  # the run test's clock_jump: world time [s], step [s]


class Relay:
    """The network between the world end (``world_port``) and the vehicle end: two
    connected loopback sockets; every world -> vehicle datagram is kept, so that
    :meth:`repeat` can send one of them to the vehicle again, byte for byte, and every
    vehicle -> world one too (:meth:`repeat_answer`)."""

    def __init__(self, world_port: int, vehicle_port: int) -> None:
        self.to_vehicle = self._socket(vehicle_port)  # the vehicle's "world"
        self.to_world = self._socket(world_port)  # the world's "vehicle"
        self.down: list[bytes] = []  # world -> vehicle, in order
        self.up: list[bytes] = []  # vehicle -> world, in order

    @staticmethod
    def _socket(peer: int) -> socket.socket:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        s.bind(("127.0.0.1", 0))
        s.connect(("127.0.0.1", peer))
        s.setblocking(False)
        return s

    def port(self, s: socket.socket) -> int:
        return s.getsockname()[1]

    def pump(self) -> None:
        for src, dst, kept in ((self.to_world, self.to_vehicle, self.down),
                               (self.to_vehicle, self.to_world, self.up)):
            while True:
                try:
                    data = src.recv(4096)
                except BlockingIOError:
                    break
                kept.append(data)
                dst.send(data)

    def repeat(self, k: int) -> None:
        self.to_vehicle.send(self.down[k])

    def repeat_answer(self, k: int) -> None:
        self.to_world.send(self.up[k])

    def close(self) -> None:
        self.to_vehicle.close()
        self.to_world.close()


def with_relay(body, token: bytes | None = None) -> None:
    """Run ``body(clock, veh, world, relay, samples)``: a vehicle (sysid 2) and a world end
    through a :class:`Relay`; with ``token``, the run's (both ends sign)."""

    async def main() -> None:
        world_port, vport = free_udp_port(), free_udp_port()
        relay = Relay(world_port, vport)
        clock = LockstepClock()
        veh = HilVehicle(clock, 2, ("127.0.0.1", relay.port(relay.to_vehicle)), vport,
                         role="leader")
        await veh.open()
        world = HilWorldLink(2, ("127.0.0.1", relay.port(relay.to_world)), world_port,
                             token=token)
        try:
            await body(clock, veh, world, relay, veh.samples())
        finally:
            await veh.close()
            world.close()
            relay.close()

    asyncio.run(asyncio.wait_for(main(), 20.0))


async def settle(relay: Relay) -> None:
    """Let the datagrams in flight go through the relay and the vehicle's event loop."""
    for _ in range(5):
        relay.pump()
        await asyncio.sleep(0.005)


async def step(t: float, veh: HilVehicle, world: HilWorldLink, relay: Relay, it) -> float:
    """One lockstep frame at vehicle time ``t`` [s]: sensors out, the sample's time [s]
    back (the vehicle answers it; the world must take that answer)."""
    stamp = world.send_sensors(t, 0.3, 0.0, 0.5, x=1.0, y=2.0)
    relay.pump()
    s = await asyncio.wait_for(anext(it), 2.0)
    await veh.command(s.t, 10.0, -10.0)
    await settle(relay)
    a = world.wait_actuators(stamp, 1.0)
    assert a is not None and a.time_usec == stamp
    return s.t


@pytest.fixture(params=["unsigned", "run token"])
def token(request, monkeypatch: pytest.MonkeyPatch) -> bytes | None:
    """None (a hand-started link), or a run's token in the environment (the daemon's end)
    and handed to the world end, as ``medusa-sitl run`` does."""
    if request.param == "unsigned":
        monkeypatch.delenv(RUN_TOKEN_ENV, raising=False)
        return None
    key = secrets.token_bytes(16)
    monkeypatch.setenv(RUN_TOKEN_ENV, key.hex())
    return key


# ------------------------------------------------------------------ the clock
def test_a_step_back_moves_the_lockstep_clock_back_and_sleepers_keep_their_deadline():
    async def main() -> None:
        clock = LockstepClock(40.5)
        task = asyncio.create_task(clock.sleep_until(41.0))
        await asyncio.sleep(0)
        clock.step_back(10.5)
        assert clock.now() == 10.5
        clock.advance(40.9)
        await asyncio.sleep(0)
        assert not task.done()  # its deadline is a time on this clock: not reached yet
        clock.advance(41.0)
        await asyncio.wait_for(task, 1.0)
        with pytest.raises(ValueError, match="must go back"):
            clock.step_back(41.0)

    asyncio.run(main())


# ------------------------------------------------------------------ the HIL link
def test_a_step_back_of_the_vehicle_clock_is_taken_answered_and_logged_once(
        token, caplog: pytest.LogCaptureFixture):
    caplog.set_level(logging.WARNING, logger="medusa_onboard.links.vehicle.hil")

    async def body(clock, veh, world, relay, it) -> None:
        for k in range(5):
            await step(40.0 + 0.1 * k, veh, world, relay, it)
        assert await step(10.5, veh, world, relay, it) == 10.5  # the step: taken, answered
        assert clock.now() == 10.5
        for k in range(1, 4):  # time goes on from there, no new step
            assert await step(10.5 + 0.1 * k, veh, world, relay, it) == pytest.approx(
                10.5 + 0.1 * k)
        rep = veh.report()
        assert rep["clock_steps"] == 1 and rep["stale"] == 0 and rep["refused"] == 0
        assert rep["last_clock_step"] == pytest.approx(-29.9)
        assert rep["answered"] == 9
        assert world.heartbeats == 2  # at 40.0 s, and at 10.5 s: the period goes on from there
        steps = [r for r in caplog.records if getattr(r, "event", "") == "clock_step"]
        assert len(steps) == 1 and "stepped back -29.900 s" in steps[0].getMessage()

    with_relay(body, token)


def test_a_datagram_the_network_repeats_is_no_step(token):
    """An old HIL_SENSOR datagram, 1.5 s behind (a step's size), repeated byte for byte:
    dropped (unsigned: stale, its seq is an old one; signed: refused as a replay), the
    clock stays; the next frame is taken."""

    async def body(clock, veh, world, relay, it) -> None:
        for k in range(16):
            await step(40.0 + 0.1 * k, veh, world, relay, it)
        first_sensor = 0  # relay.down: [HIL_GPS + HIL_SENSOR 40.0 (one datagram), ...]
        relay.repeat(first_sensor)
        await settle(relay)
        rep = veh.report()
        assert clock.now() == pytest.approx(41.5) and rep["samples"] == 16
        assert rep["clock_steps"] == 0
        if token is not None:  # both frames of the datagram refused as replays
            assert rep["refused"] == 2, rep
        else:  # the old fix is a fix; the old sensor frame is stale
            assert rep["stale"] == 1, rep
        assert await step(41.6, veh, world, relay, it) == pytest.approx(41.6)

    with_relay(body, token)


def test_after_a_step_back_the_world_takes_no_answer_from_the_old_time_line():
    """The network repeats the vehicle's answer to the last frame before the step: stamped
    after the frame the world waits for, so not its answer."""

    async def body(clock, veh, world, relay, it) -> None:
        await step(40.0, veh, world, relay, it)
        old_answer = len(relay.up) - 1
        stamp = world.send_sensors(10.1, 0.3, 0.0, 0.5)
        relay.pump()
        s = await asyncio.wait_for(anext(it), 2.0)
        relay.repeat_answer(old_answer)
        await settle(relay)
        assert world.wait_actuators(stamp, 0.1) is None
        await veh.command(s.t, 10.0, -10.0)
        await settle(relay)
        a = world.wait_actuators(stamp, 1.0)
        assert a is not None and a.time_usec == stamp

    with_relay(body, None)


# ------------------------------------------------------------------ medusa-sitl run
def test_a_leaders_clock_stepping_back_30_s_in_run_keeps_the_formation_within_3_m(
        mission_file, tmp_path: Path, port_base: int):
    """Leader 2's clock steps -30 s at 40 s of a real ``medusa-sitl run``: the run
    completes, the leader's daemon logs the step (its HIL link once, its core's mode log),
    the formation stays within 3 m (truth) and is back within 2 m 60 s after."""
    mission = mission_file(short_mission("clock_back") + f"""
[[faults]]
kind = "clock_jump"
target = 2
start = {STEP_AT}
clock_offset = {OFFSET}
""", extends="paper_lawnmower_improved.toml", name="clock_back.toml")
    out = tmp_path / "run"
    p = subprocess.run([*medusa_sitl_argv(), "run", str(mission), "--out", str(out),
                        "--port-base", str(port_base), "--gcs-port", str(free_udp_port()),
                        "--vehicles", str(VEHICLES), "--no-figures", "--quiet"],
                       capture_output=True, text=True, timeout=170)
    assert p.returncode in (0, 1), p.stdout + p.stderr  # 1: a criterion, not the run
    world = json.loads((out / "world.json").read_text())
    assert world["status"] == 0 and world["stopped"] == "", world["stopped"]
    truth = read_table(out / "truth.csv", TRUTH_COLUMNS)
    assert truth["t"][-1] > 115.0  # the end of the path, not answer_timeout
    assert np.allclose(np.diff(truth["t"]), 0.1, atol=1e-6)

    events = [json.loads(line) for line in (out / "logs" / "leader2.log").read_text()
              .splitlines()]
    hil_steps = [e for e in events if e.get("event") == "clock_step"]
    assert len(hil_steps) == 1 and hil_steps[0]["step"] == pytest.approx(OFFSET + 0.1)
    modes = read_modes(out / "modes.csv")
    core_steps = [m for m in modes if m[1] == 2 and "vehicle clock stepped" in m[3]]
    assert len(core_steps) == 1 and core_steps[0][3].startswith(
        f"vehicle clock stepped {OFFSET:+.1f} s"), modes

    eps, delta = true_errors(truth, D)
    worst = np.maximum(np.abs(eps), np.abs(delta))
    after = truth["t"] >= STEP_AT
    assert worst[after].max() <= 3.0
    assert worst[truth["t"] >= STEP_AT + 60.0].max() <= 2.0
