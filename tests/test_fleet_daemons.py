"""Real daemons of a fleet (followers 1 and 4 behind leaders 2 and 3) in the lockstep world
of ``test_daemon.World`` on loopback: a follower daemon of id 4 is a submarine on the
ground station's link and writes its own tables; a leader daemon hears both followers'
pings on the simulated channel and relays each one, which the monitor's model shows as two
followers."""

from __future__ import annotations

from pathlib import Path

import pytest
import test_daemon
from test_daemon import DaemonProcess, World, gcs_received, gcs_socket, write_config
from test_fleet_ids import fleet_mission
from test_gcs_daemon import ON_ITS_PATH, SYSID, station

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.monitor.names import text_field

LOST, IN_FORMATION = mavlink.MEDUSA_FOLLOWER_MODE_LOST, mavlink.MEDUSA_FOLLOWER_MODE_IN_FORMATION


@pytest.fixture(autouse=True)
def fleet_poses(monkeypatch: pytest.MonkeyPatch) -> None:
    """Follower 4 in the world too; leader 2 on its path, not turning."""
    monkeypatch.setattr(test_daemon, "POSES", {**test_daemon.POSES, SYSID: ON_ITS_PATH,
                                               4: (-8.0, 2.0, 0.2)})
    monkeypatch.setattr(test_daemon, "TURN", {})


def test_a_follower_of_id_4_is_a_submarine_with_its_own_tables(
        tmp_path: Path, port_base: int, udp_port) -> None:
    gcs_port = udp_port()
    gcs = gcs_socket(gcs_port)
    logs = tmp_path / "logs"
    cfg = write_config(tmp_path, "follower", sysid=4, mission=str(fleet_mission(tmp_path)))
    world = World(port_base, (4,))
    d = DaemonProcess(cfg, port_base, logs, "--gcs-port", str(gcs_port))
    try:
        world.connect([d])
        for _ in range(12):
            world.step()
        assert d.stop() == 0, d.stderr()
        telemetry = gcs_received(gcs)
    finally:
        d.kill()
        world.close()
        gcs.close()
    kinds = {m.type for m in telemetry if m.get_type() == "HEARTBEAT"}
    assert kinds == {mavlink.MAV_TYPE_SUBMARINE}
    assert {m.get_srcSystem() for m in telemetry} == {4}
    assert world.links[4].last_heartbeat.type == mavlink.MAV_TYPE_SUBMARINE  # HIL link too
    rows = (logs / "estimates_4.csv").read_text().splitlines()
    assert len(rows) >= 12 and (logs / "ranges_4.csv").is_file()
    assert not (logs / "estimates.csv").exists()  # the first follower's name is not taken


def test_a_leader_daemon_relays_each_follower_of_the_fleet(tmp_path: Path,
                                                           port_base: int) -> None:
    key_file, _, _, logs, sock, gcs = station(tmp_path, port_base)
    cfg = write_config(tmp_path, "leader2", gcs={"follow_port_base": True},
                       security={"command_key": str(key_file)},
                       mission=str(fleet_mission(tmp_path)))
    world = World(port_base, (SYSID,))
    d = DaemonProcess(cfg, port_base, logs)
    poses = {i: p[:2] for i, p in test_daemon.POSES.items()}
    try:
        world.connect([d])
        for _ in range(3):
            world.step()
        ping = AcousticCodec(1, known_systems=(2, 3)).encode(
            RangePing(1, SYSID, 1, status=LOST, depth=6.5))
        world.channel.transmit(world.t, 1, ping, poses)
        for _ in range(10):
            world.step()
        ping = AcousticCodec(4, known_systems=(2, 3)).encode(
            RangePing(4, SYSID, 1, status=IN_FORMATION))
        world.channel.transmit(world.t, 4, ping, poses)
        for _ in range(15):  # delivered within a frame; telemetry at 2 Hz of vehicle time
            world.step()

        def value(name: str) -> float:
            return gcs.wait_for("NAMED_VALUE_FLOAT", lambda m: text_field(m.name) == name
                                and m.value != 0).value

        assert value("f4_mode") == IN_FORMATION
        assert value("f1_mode") == value("f_mode") == LOST  # the first's, under both names
        assert value("f1_depth") == value("f_depth") == 6.5
        assert value("f1_heard") < value("f4_heard")
        assert d.stop() == 0, d.stderr()
    finally:
        d.kill()
        world.close()
        sock.close()
    model = gcs.model()
    assert model.follower_ids() == [1, 4]  # known from the relay, never heard directly
    f1, f4 = model.formations()
    assert (f1.relayed_mode, f4.relayed_mode) == ("lost", "in_formation")
    assert f1.relayed_depth.depth == 6.5 and f4.relayed_depth is None
