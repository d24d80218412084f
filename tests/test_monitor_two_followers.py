"""The ground station with two followers, on real loopback sockets: the leaders' cores hear
both followers' pings and relay each one (keyed NAMED_VALUE_FLOATs, the first's also under
the names of before), four real GcsLinks send their telemetry to the monitor's LiveSource,
and the model, the dashboard and the plot show one row, one formation line and one track
per vehicle."""

from __future__ import annotations

import asyncio
import time
from pathlib import Path

import pytest
from test_fleet_ids import fleet_mission
from test_monitor_app import FakeSource

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing
from medusa_onboard.daemon.gcs_feed import relay_values
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.gcs import GcsLink, VehicleStatus, relay_names
from medusa_onboard.monitor.app import MonitorApp
from medusa_onboard.monitor.fleet import FleetModel
from medusa_onboard.monitor.plot import series, write_figures
from medusa_onboard.monitor.sources import LiveSource
from medusa_onboard.roles.leader import Leader
from medusa_onboard.roles.plan import load_plan

LOST, IN_FORMATION = mavlink.MEDUSA_FOLLOWER_MODE_LOST, mavlink.MEDUSA_FOLLOWER_MODE_IN_FORMATION
T = 20.0  # the vehicles' time of the telemetry burst [s]


def _leaders(mission: Path) -> dict[int, Leader]:
    """The plan's two leader cores, each having heard follower 1 (lost, at 6.5 m) at t = 12 s
    and follower 4 (in formation, no depth) at t = 15 s."""
    plan = load_plan(mission)
    out = {}
    for i in plan.leader_ids:
        core = Leader(plan.leader, i, plan.centre_path(), plan.leader_offset(i),
                      plan.formation.speed, neighbours=tuple(j for j in plan.leader_ids
                                                             if j != i))
        for src, t, status, depth in ((1, 12.0, LOST, 6.5), (4, 15.0, IN_FORMATION, None)):
            ping = AcousticCodec(src, known_systems=(i,)).encode(
                RangePing(src=src, target=i, seq=1, status=status, depth=depth))
            core.on_packet(t, t, ping)
        out[i] = core
    return out


def _follower_values(eps: float) -> dict[str, float]:
    return {"eps_hat": eps, "delta_hat": -eps, "psi_f_hat": 0.0, "q_x": -11.26, "q_y": 0.0,
            "rng_ok": 10.0, "rng_tout": 2.0, "v_ref": 0.5, "xi": 0.4}


def _send_fleet(port: int, leaders: dict[int, Leader]) -> None:
    """One HEARTBEAT and two telemetry bursts of each vehicle, over real GcsLinks (the
    leaders first: their fixes place the followers' q)."""
    links = []
    try:
        for sysid, role, mode in ((2, "leader", 2), (3, "leader", 2), (1, "follower", LOST),
                                  (4, "follower", IN_FORMATION)):
            link = GcsLink(sysid, ("127.0.0.1", 0), [("127.0.0.1", port)], role=role)
            link.open()
            links.append(link)
            link.custom_mode = mode
            link.heartbeat()
            if role == "follower":
                values = _follower_values(0.5 if sysid == 1 else -1.5)
                position = (-11.26, 0.0)
            else:
                values = {}
                relay_values(leaders[sysid].heard, values)
                position = (0.0, -6.5 if sysid == 2 else 6.5)
            for t in (T, T + 1.0):
                assert link.publish(VehicleStatus(t=t, heading=0.0, yaw_rate=0.0, surge=0.5,
                                                  position=position, gnss=role == "leader",
                                                  values=values))
    finally:
        for link in links:
            link.close()


def _collect(source: LiveSource) -> list:
    """Every message until follower 4's second burst has ended (its last value, xi)."""
    got: list = []
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline:
        got += source.poll()
        if sum(m.get_srcSystem() == 4 and m.get_type() == "NAMED_VALUE_FLOAT"
               and m.name == "xi" for _, m in got) == 2:
            break
        time.sleep(0.01)
    return got


def test_the_leaders_relay_each_follower_under_its_own_names(tmp_path: Path) -> None:
    leaders = _leaders(fleet_mission(tmp_path))
    vals: dict[str, float] = {}
    relay_values(leaders[2].heard, vals)
    assert vals == {"f_mode": LOST, "f_heard": 12.0, "f_depth": 6.5, "f_depth_t": 12.0,
                    "f1_mode": LOST, "f1_heard": 12.0, "f1_depth": 6.5, "f1_dep_t": 12.0,
                    "f4_mode": IN_FORMATION, "f4_heard": 15.0}
    assert all(len(k) <= 10 for k in vals) and len(relay_names.name("depth_t", 255)) == 10
    assert relay_names.parse("f4_dep_t") == (4, "depth_t")
    assert relay_names.parse("f_heard") == (None, "heard")
    assert relay_names.parse("f0_mode") is relay_names.parse("fx_mode") is None
    assert relay_names.parse("gamma") is None


def test_one_row_and_one_formation_per_follower_over_udp(tmp_path: Path, udp_port) -> None:
    leaders = _leaders(fleet_mission(tmp_path))
    port = udp_port()
    tlog = tmp_path / "fleet.tlog"
    source = LiveSource(f"udpin:127.0.0.1:{port}", tlog)
    try:
        _send_fleet(port, leaders)
        got = _collect(source)
        source.flush()
    finally:
        source.close()
    model = FleetModel()
    for t, m in got:
        model.update(m, t)
    assert sorted(model.vehicles) == [1, 2, 3, 4]
    assert [v.role for _, v in sorted(model.vehicles.items())] == [
        "follower", "leader", "leader", "follower"]
    assert model.follower_ids() == [1, 4]
    f1, f4 = model.formations()
    assert (f1.follower, f1.eps, f1.relayed_mode) == (1, 0.5, "lost")
    assert (f4.follower, f4.eps, f4.relayed_mode) == (4, -1.5, "in_formation")
    assert f1.relayed_depth.depth == 6.5 and f4.relayed_depth is None
    # the ping was heard 9 s before the last burst (vehicle time 21 s): dated then
    assert model.now - f1.relayed_depth.t == pytest.approx(9.0, abs=0.5)
    assert f1.range_success == pytest.approx(10 / 12) and f4.reconstructed is not None

    source = FakeSource()  # the dashboard's source: the messages received, then nothing
    source._todo, source.t = list(got), model.now

    async def view() -> str:
        app = MonitorApp(source)
        async with app.run_test(size=(170, 42)) as pilot:
            await pilot.pause(0.3)
            app.refresh_view()
            return "\n".join(str(app.query_one(w).render()) for w in ("#vehicles",
                                                                        "#formation"))

    text = asyncio.run(view())
    rows = [line.split()[0] for line in text.splitlines()[1:5]]
    assert rows == ["1", "2", "3", "4"]
    assert "follower 1: eps +0.50" in text and "follower 4: eps -1.50" in text
    assert "relayed by the leaders: lost" in text and "leaders: in_formation" in text

    s = series(tlog)
    assert s.followers() == [1, 4]
    assert sorted(s.values) == [1, 4] and sorted(s.reconstructed) == [1, 4]
    assert sorted(s.relayed_depths) == [(2, 1), (3, 1)]  # follower 4 sent no depth
    names = [p.name for p in write_figures(tlog, tmp_path / "fig")]
    assert "fig_depth.png" in names and "fig_errors.png" in names
