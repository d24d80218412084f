"""The follower's depth relayed to shore by a real leader daemon (leader 2, the sim
profile) in the lockstep world of ``test_daemon.World`` on loopback: a ping of the
follower carrying its depth goes on the simulated acoustic channel, the daemon's GCS
telemetry (a real UDP socket) relays it as ``f_depth`` / ``f_depth_t``, and the monitor's
model turns it into the follower's depth with its age.
"""

from __future__ import annotations

from pathlib import Path

from test_daemon import POSES
from test_gcs_daemon import SYSID, start, station

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing
from medusa_onboard.monitor.fleet import text_field as name_of


def test_a_leader_daemon_relays_the_depth_of_the_follower_ping(tmp_path: Path,
                                                              port_base: int) -> None:
    key_file, _, _, logs, sock, gcs = station(tmp_path, port_base)
    world, d = start(tmp_path, port_base, key_file, logs)
    follower = AcousticCodec(1, known_systems=(2, 3))
    try:
        for _ in range(5):
            world.step()
        t_ping = world.t
        ping = follower.encode(RangePing(1, SYSID, 4, status=3, depth=17.4))
        world.channel.transmit(t_ping, 1, ping, {i: p[:2] for i, p in POSES.items()})
        for _ in range(15):  # delivered within a frame; telemetry at 2 Hz of vehicle time
            world.step()
        depth = gcs.wait_for("NAMED_VALUE_FLOAT", lambda m: name_of(m.name) == "f_depth")
        heard = gcs.wait_for("NAMED_VALUE_FLOAT", lambda m: name_of(m.name) == "f_depth_t")
        assert depth.value == 17.5  # 0.25 m steps
        # the leader's time of the ping [s]: its delivery, after its airtime (16 bytes)
        assert t_ping < heard.value <= t_ping + 1.0
        assert d.stop() == 0, d.stderr()
    finally:
        d.kill()
        world.close()
        sock.close()
    # the monitor: the relayed depth, aged from the ping on the leader's clock
    r = gcs.model().formation().relayed_depth
    assert r is not None and (r.depth, r.via) == (17.5, SYSID)
    assert abs(r.t - (1000.0 + heard.value)) < 1e-3
