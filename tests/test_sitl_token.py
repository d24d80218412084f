"""The SITL run token at the world's acoustic relay (issue 16 item 13), on real loopback
sockets: a real SimulatedModem holding the run's token (from the environment, as
``medusa-sitl run`` gives it) against a real AcousticLinkServer, and another local
process's socket trying to claim the vehicle with the old 1-byte hello, a wrong token, or
transmissions in its name."""

from __future__ import annotations

import asyncio
import secrets
import socket
import struct
import time

import pytest

from medusa_onboard.common.clock import LockstepClock
from medusa_onboard.links.modem import SimulatedModemConfig
from medusa_onboard.links.modem.simulated import TOKEN_HELLO, SimulatedModem, hello_datagram
from medusa_onboard.links.run_token import RUN_TOKEN_ENV, run_token
from sitl.multiprocess.acoustic_link import AcousticLinkServer
from sitl.physics.channel import AcousticChannel, ChannelConfig

POS = {1: (0.0, 0.0), 2: (150.0, 0.0), 3: (0.0, 300.0)}


def _pump(server: AcousticLinkServer, seconds: float = 0.05) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        server.submissions()
        time.sleep(0.005)


def test_only_a_hello_with_the_run_token_binds_a_vehicle(
        monkeypatch: pytest.MonkeyPatch) -> None:
    token = secrets.token_bytes(16)
    monkeypatch.setenv(RUN_TOKEN_ENV, token.hex())
    assert run_token() == token
    server = AcousticLinkServer(AcousticChannel(ChannelConfig(), POS, seed=1), 0, token=token)
    forger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    forger.bind(("127.0.0.1", 0))
    forger.setblocking(False)
    to = ("127.0.0.1", server.port)

    async def body() -> None:
        # the old 1-byte hello and a wrong token: nothing bound, no welcome
        forger.sendto(b"\x01", to)
        forger.sendto(hello_datagram(1, secrets.token_bytes(16)), to)
        _pump(server)
        assert server.addresses() == {} and server.stats.bad_hello == 2
        with pytest.raises(BlockingIOError):
            forger.recv(64)
        # the vehicle's modem, with the run's token: bound and welcomed
        cfg = SimulatedModemConfig(world_port=server.port, frame_period=0.1)
        modem = SimulatedModem(cfg, LockstepClock(), 1)
        await modem.open()
        for _ in range(20):
            await asyncio.sleep(0.01)
            _pump(server, 0.01)
            modem.drain()
            if modem.report().up:
                break
        assert modem.report().up
        bound = server.addresses()[1]
        assert bound == modem.local_address
        # the forger again, and a transmission in sysid 1's name: refused, nothing moved
        forger.sendto(b"\x01", to)
        forger.sendto(struct.pack("<Bd", 1, 0.5) + b"\x00" * 8, to)
        _pump(server)
        assert server.addresses()[1] == bound
        assert server.stats.bad_hello == 3 and server.stats.not_bound == 1
        assert server.stats.submissions == 0
        await modem.close()

    try:
        asyncio.run(asyncio.wait_for(body(), 10.0))
    finally:
        forger.close()
        server.close()


def test_without_a_token_the_hello_is_the_one_byte_one() -> None:
    assert hello_datagram(3, None) == b"\x03"
    t = bytes(16)
    assert hello_datagram(3, t) == TOKEN_HELLO.pack(0, 3, t) and len(hello_datagram(3, t)) == 18


def test_a_malformed_token_is_an_error_naming_the_variable(
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(RUN_TOKEN_ENV, "zz")
    with pytest.raises(ValueError, match=RUN_TOKEN_ENV):
        run_token()
    monkeypatch.setenv(RUN_TOKEN_ENV, "ab" * 8)
    with pytest.raises(ValueError, match="8 bytes"):
        run_token()


# ---------------------------------------------------------------------- the HIL link
def test_the_hil_link_of_a_run_is_signed_both_ways_and_an_impostor_is_refused(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """A process holding the vehicle's HIL port (the daemon down, or raced) answers the
    world with good-looking unsigned and wrongly keyed thruster commands: refused, the
    world waits; the run's real daemon end (the token from the environment) is taken, and
    its answer to a repeated sensor frame is signed afresh (not a replay)."""
    from conftest import free_udp_port
    from test_vehicle_hil import answer_for, next_sample

    from medusa_onboard.dialect import medusa as mavlink
    from medusa_onboard.links.run_token import HilAuth
    from medusa_onboard.links.vehicle.base import pack
    from medusa_onboard.links.vehicle.hil import HilVehicle
    from sitl.multiprocess.hil_world import HilWorldLink

    token = secrets.token_bytes(16)
    wport, vport = free_udp_port(), free_udp_port()
    world = HilWorldLink(1, ("127.0.0.1", vport), wport, token=token)
    impostor = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    impostor.bind(("127.0.0.1", vport))
    mav = mavlink.MAVLink(None, 1, 1)
    wrong = mavlink.MAVLink(None, 1, 1)
    HilAuth(secrets.token_bytes(16), wrong, 1)  # another run's key
    stamp = world.send_sensors(0.1, 0.0, 0.0, 0.0)
    for m in (mav, wrong):
        impostor.sendto(pack(m, m.hil_actuator_controls_encode(
            stamp, [1.0] * 16, 0, mavlink.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP)),
            ("127.0.0.1", wport))
    assert world.wait_actuators(stamp, 0.3) is None and world.refused == 2
    impostor.close()

    monkeypatch.setenv(RUN_TOKEN_ENV, token.hex())

    async def body() -> None:
        veh = HilVehicle(LockstepClock(), 1, ("127.0.0.1", wport), vport, role="follower")
        await veh.open()
        it = veh.samples()
        try:
            stamp = world.send_sensors(0.2, 0.0, 0.0, 0.1)
            s = await next_sample(it)
            await veh.command(s.t, 50.0, 50.0)
            assert (await answer_for(world, stamp)).port == 50.0
            again = world.send_sensors(0.2, 0.0, 0.0, 0.1)  # the world retrying a step
            assert again == stamp
            await asyncio.sleep(0.05)
            assert veh.hil.repeats == 1 and veh.hil.refused == 0
            assert world.poll_actuators() is not None and world.refused == 2
        finally:
            await veh.close()

    try:
        asyncio.run(asyncio.wait_for(body(), 10.0))
    finally:
        world.close()
