"""The browser ground station without a browser: its JSON state, the thinned tracks, the
refusal of commands without a key, a page's malformed messages counted and answered (on
the station and over a real WebSocket of the real server), the replay's slider, the
command line's bad flags."""

from __future__ import annotations

import asyncio
import json
import math
import socket
import subprocess
import sys
from pathlib import Path

import pytest
from aiohttp import ClientSession, WSMsgType
from aiohttp.test_utils import TestServer
from test_monitor_fleet import ARMED, CUSTOM, heartbeat, msg, position, value
from test_monitor_io import T0, _keys, _signature_ok, _write_run

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.signing import read_key_file, vehicle_key_path
from medusa_onboard.monitor.commands import CommandSigner
from medusa_onboard.monitor.sources import LiveSource
from medusa_onboard.monitor.web.replay import ReplayPlayer
from medusa_onboard.monitor.web.server import make_app
from medusa_onboard.monitor.web.station import PageCursor, Station
from medusa_onboard.monitor.web.tracks import Thinning, Tracks

MONITOR = [sys.executable, "-m", "medusa_onboard.monitor.cli"]


class Recorded:
    """A source of messages given by the test (the station's ``poll`` side)."""

    replay = False
    description = "test"
    malformed = 0

    def __init__(self) -> None:
        self.waiting: list = []
        self.t = 0.0

    def poll(self) -> list:
        out, self.waiting = self.waiting, []
        return out

    def now(self) -> float:
        return self.t

    def trust(self, sysid: int) -> str:
        return "signed"

    def send_command(self, sysid: int, frame: bytes) -> str | None:
        return None


def _formation(src: Recorded, t: float) -> None:
    """The three vehicles at ``t``: leaders 13 m apart heading east, the follower behind."""
    src.t = t
    east = 0.5 * t
    src.waiting += [(t, heartbeat(1, mavlink.MEDUSA_FOLLOWER_MODE_IN_FORMATION, CUSTOM | ARMED)),
                    (t, heartbeat(2, mavlink.MEDUSA_LEADER_MODE_FOLLOWING)),
                    (t, heartbeat(3, mavlink.MEDUSA_LEADER_MODE_FOLLOWING)),
                    (t, position(2, 6.5, east + 11.26, hdg=9000)),
                    (t, position(3, -6.5, east + 11.26, hdg=9000)),
                    (t, position(1, 0.0, east, hdg=9000))]
    src.waiting += [(t, value(1, n, v)) for n, v in (
        ("eps_hat", 0.3), ("delta_hat", -0.2), ("psi_f_hat", math.pi / 2), ("q_x", -11.26),
        ("q_y", 0.0), ("pos_sd", 1.5), ("z2_hat", 13.1), ("z3_hat", 12.9))]


def test_the_state_has_vehicles_formation_slot_ranges_and_reconstruction() -> None:
    src = Recorded()
    st = Station(src)
    _formation(src, 10.0)
    st.pump()
    view = st.view(PageCursor())
    assert [v["sysid"] for v in view["vehicles"]] == [1, 2, 3]
    f1 = view["vehicles"][0]
    assert (f1["role"], f1["mode"], f1["armed"]) == ("follower", "in_formation", True)
    assert f1["y"] == pytest.approx(5.0, abs=0.02)
    assert f1["heading"] == pytest.approx(math.pi / 2, abs=1e-3)
    (fm,) = view["formations"]
    assert (fm["eps"], fm["delta"], fm["pos_sd"]) == (0.3, -0.2, 1.5)
    assert fm["reconstructed"] == pytest.approx([0.0, 5.0], abs=0.02)  # midpoint + R(psi) q
    # the paper's slot on the leaders' baseline (13 m): sqrt(3)/2 13 = 11.26 m behind
    assert fm["slot"] == pytest.approx([0.0, 16.26 - 13 * math.sqrt(3) / 2], abs=0.02)
    assert [(r["leader"], r["range"]) for r in fm["ranges"]] == [(2, 13.1), (3, 12.9)]
    assert fm["ranges"][0]["from"] == pytest.approx([6.5, 16.26], abs=0.02)
    json.dumps(view, allow_nan=False)  # plain JSON: no NaN anywhere


def test_the_mission_slots_replace_the_paper_triangle() -> None:
    src = Recorded()
    st = Station(src, slots={1: (-8.0, 3.0)})  # 8 m behind, 3 m to starboard
    _formation(src, 10.0)
    st.pump()
    (fm,) = st.view(PageCursor())["formations"]
    # heading east: behind is west (-y), starboard is south (-x)
    assert fm["slot"] == pytest.approx([-3.0, 16.26 - 8.0], abs=0.02)


def test_two_followers_each_get_their_slot_estimate_and_ranges() -> None:
    src = Recorded()
    st = Station(src, slots={1: (-10.0, -4.5), 4: (-10.0, 4.5)})
    _formation(src, 10.0)
    src.waiting += [(10.0, heartbeat(4, mavlink.MEDUSA_FOLLOWER_MODE_IN_FORMATION,
                                     CUSTOM | ARMED, mav_type=mavlink.MAV_TYPE_SUBMARINE)),
                    (10.0, position(4, -4.5, -5.0, hdg=9000)),
                    (10.0, value(4, "pos_sd", 2.5)), (10.0, value(4, "z2_hat", 14.0)),
                    (10.0, value(4, "z3_hat", 12.0))]
    st.pump()
    view = st.view(PageCursor())
    assert [f["follower"] for f in view["formations"]] == [1, 4]
    f1, f4 = view["formations"]
    assert f4["pos_sd"] == 2.5 and f4["estimate"] == pytest.approx([-4.5, -5.0], abs=0.02)
    assert [r["range"] for r in f4["ranges"]] == [14.0, 12.0]
    # follower 4 has no psi_f_hat: its slot is placed along the leaders' heading (east)
    assert f4["slot"] == pytest.approx([-4.5, 16.26 - 10.0], abs=0.05)
    assert f1["slot"] == pytest.approx([4.5, 16.26 - 10.0], abs=0.05)


def _timed(sysid: int, name: str, v: float, t_boot: float) -> mavlink.MAVLink_message:
    """A NAMED_VALUE_FLOAT stamped with the vehicle time ``t_boot`` [s]."""
    return msg(sysid, lambda m: m.named_value_float_encode(int(t_boot * 1000), name.encode(), v))


def test_the_ellipse_is_the_covariance_turned_by_psi_f_hat_and_the_measured_ranges_fade(
        ) -> None:
    """Formation heading east (psi_f_hat = pi/2): a covariance 4 m^2 along the formation, 1
    m^2 across is a 2 m x 1 m ellipse whose long axis points east; the measured ranges
    (zm_2, zm_3) go from each leader towards the estimate with their own length, their age
    the follower's vehicle time minus theirs, gone after two periods."""
    src = Recorded()
    st = Station(src)
    _formation(src, 10.0)
    st.pump()
    (fm,) = st.view(PageCursor())["formations"]
    assert fm["ellipse"] is None and fm["measured"] == []  # an old log: pos_sd's circle only
    src.waiting += [(10.0, _timed(1, n, v, 101.0)) for n, v in (
        ("pos_sxx", 4.0), ("pos_sxy", 0.0), ("pos_syy", 1.0), ("zm_2", 12.0), ("zm_2_t", 96.0),
        ("zm_2_t", 100.0), ("zm_3", 14.0), ("zm_3_t", 99.0), ("rng_ok", 9.0))]
    st.pump()
    (fm,) = st.view(PageCursor())["formations"]
    e = fm["ellipse"]
    assert (e["a"], e["b"], e["sigma"]) == (2.0, 1.0, 1.0)
    assert abs(abs(e["angle"]) - math.pi / 2) < 1e-3  # east-west
    m2, m3 = fm["measured"]
    assert (m2["leader"], m2["range"], m2["age"], m2["max_age"]) == (2, 12.0, 1.0, 8.0)
    assert (m3["leader"], m3["range"], m3["age"], m3["max_age"]) == (3, 14.0, 2.0, 20.0)
    assert m2["from"] == pytest.approx([6.5, 16.26], abs=0.02)
    # 12 m from leader 2 towards the estimate (0, 5)
    assert math.dist(m2["from"], m2["to"]) == pytest.approx(12.0, abs=0.02)
    d_est = math.dist(m2["from"], (0.0, 5.0))
    assert math.dist(m2["to"], (0.0, 5.0)) == pytest.approx(d_est - 12.0, abs=0.02)
    src.waiting += [(12.0, _timed(1, "rng_ok", 9.0, 109.0))]  # 9 s later: leader 2's gone
    st.pump()
    (fm,) = st.view(PageCursor())["formations"]
    assert [m["leader"] for m in fm["measured"]] == [3]
    json.dumps(fm, allow_nan=False)


def test_mission_slots_are_read_from_the_fleet_of_a_mission() -> None:
    from conftest import MISSIONS

    from medusa_onboard.monitor.web.run import mission_slots

    k2 = mission_slots(MISSIONS / "fleet_k2_owtt.toml")
    assert sorted(k2) == [1, 4] and all(x < 0 for x, _ in k2.values())  # behind the leaders
    assert k2[1][1] == pytest.approx(-k2[4][1])  # one to port, one to starboard
    (paper,) = mission_slots(MISSIONS / "paper_lawnmower.toml").values()
    assert paper == pytest.approx((-13 * math.sqrt(3) / 2, 0.0))


def test_tracks_are_thinned_by_distance_and_time_and_bounded() -> None:
    tr = Tracks(Thinning(min_distance=1.0, min_interval=1.0, max_points=5))
    assert tr.add(1, 0.0, 0.0, 0.0)
    assert not tr.add(1, 0.5, 5.0, 0.0)  # far enough, too soon
    assert not tr.add(1, 2.0, 0.5, 0.0)  # late enough, too close
    assert tr.add(1, 2.0, 1.2, 0.0)
    for k in range(20):
        tr.add(1, 3.0 + k, 2.0 + k, 0.0)
    assert tr.size() == 5  # the ring keeps the newest
    cursors: dict[int, int] = {}
    assert len(tr.since(cursors)[1]) == 5
    assert tr.since(cursors) == {}  # the page is up to date
    tr.add(1, 100.0, 100.0, 0.0)
    assert tr.since(cursors) == {1: [[100.0, 0.0]]}


def test_a_station_refuses_commands_without_keys_and_on_a_replay(tmp_path: Path,
                                                                 udp_port) -> None:
    live = LiveSource(f"udpin:127.0.0.1:{udp_port()}", None)
    try:
        for signer in (None, CommandSigner(None)):
            st = Station(live, signer)
            assert st.hello()["commands_unavailable"] == "no --keys DIR"
            ans = st.handle(json.dumps({"type": "command", "action": "hold", "sysids": [1]}))
            assert ans["results"] == [{"sysid": 1, "sent": False,
                                       "why": "commands unavailable (no --keys DIR)"}]
        keys = tmp_path / "keys"
        keys.mkdir()  # a key folder without vehicle 1's key
        ans = Station(live, CommandSigner(keys)).handle(
            json.dumps({"type": "command", "action": "hold", "sysids": [1]}))
        assert not ans["results"][0]["sent"] and "vehicle-1.key" in ans["results"][0]["why"]
        assert live.frames_out == 0  # nothing went out
    finally:
        live.close()
    _write_run(tmp_path / "run.tlog", 10)
    st = Station(ReplayPlayer(tmp_path / "run.tlog"), CommandSigner(keys))
    ans = st.handle(json.dumps({"type": "command", "action": "abort", "sysids": [1]}))
    assert ans["results"][0]["why"] == "commands unavailable (replay)"


def test_a_page_set_d_goes_out_signed_with_the_vehicle_key(tmp_path: Path) -> None:
    """The page's set d, through the station, on a real UDP socket: one COMMAND_LONG,
    signed with vehicle 3's key, param1 = d."""
    keys = _keys(tmp_path)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle:
        vehicle.bind(("127.0.0.1", 0))
        vehicle.settimeout(5)
        live = LiveSource(f"udpout:127.0.0.1:{vehicle.getsockname()[1]}", None)
        try:
            st = Station(live, CommandSigner(keys))
            ans = st.handle(json.dumps({"type": "command", "action": "set_d", "sysids": [3],
                                        "value": 12.5}))
            assert ans["results"] == [{"sysid": 3, "sent": True, "why": None}]
            reader = mavlink.MAVLink(None)
            while True:  # the station's own HEARTBEAT may come first
                frame = vehicle.recv(512)
                m = reader.decode(bytearray(frame))
                if m.get_type() == "COMMAND_LONG":
                    break
        finally:
            live.close()
    assert (m.target_system, m.command, m.param1) == (
        3, mavlink.MAV_CMD_MEDUSA_SET_FORMATION_SIDE, 12.5)
    assert _signature_ok(frame, read_key_file(vehicle_key_path(keys, 3)))
    assert not _signature_ok(frame, read_key_file(vehicle_key_path(keys, 1)))


BAD = ["not json", "[1, 2]", '{"type": "launch"}', '{"type": "command", "action": "fly"}',
       '{"type": "command", "action": "hold", "sysids": [0]}',
       '{"type": "command", "action": "set_d", "sysids": [1], "value": "ten"}',
       '{"type": "seek", "t": 3}', "x" * 5000]


def test_malformed_page_messages_are_counted_and_answered() -> None:
    st = Station(Recorded())
    answers = [st.handle(m) for m in BAD]
    assert all(a["type"] == "error" and a["text"] for a in answers)
    assert st.bad_messages == len(BAD)
    assert "only a replay" in answers[6]["text"]


def test_the_server_answers_bad_messages_and_keeps_serving() -> None:
    """The real aiohttp server on a loopback port, a real WebSocket client."""

    async def main() -> tuple[list[dict], dict]:
        src = Recorded()
        _formation(src, 5.0)
        station = Station(src)
        async with TestServer(make_app(station), host="127.0.0.1") as server, \
                ClientSession() as http:
            async with http.ws_connect(server.make_url("/ws")) as ws:
                hello = await ws.receive_json(timeout=5)
                assert hello["type"] == "hello" and hello["commands_unavailable"]
                answers = []
                for m in BAD[:3]:
                    await ws.send_str(m)
                    while (a := await ws.receive_json(timeout=5))["type"] == "state":
                        pass
                    answers.append(a)
                state = await ws.receive_json(timeout=5)  # still pushing states
                while state["type"] != "state":
                    state = await ws.receive_json(timeout=5)
                msg = await ws.receive(timeout=5)
                assert msg.type == WSMsgType.TEXT
            async with http.get(server.make_url("/static/vendor/uplot/uPlot.iife.min.js")) as r:
                assert r.status == 200 and "uPlot" in await r.text()
            return answers, state | {"bad": station.bad_messages}

    answers, state = asyncio.run(main())
    assert [a["type"] for a in answers] == ["error"] * 3
    assert state["bad"] == 3 and state["stats"]["bad_messages"] == 3
    assert [v["sysid"] for v in state["vehicles"]] == [1, 2, 3]


def test_the_replay_slider_seeks_forward_and_back(tmp_path: Path) -> None:
    _write_run(tmp_path / "run.tlog", 60)  # three vehicles moving east at 0.5 m/s
    wall = [0.0]
    player = ReplayPlayer(tmp_path / "run.tlog", clock=lambda: wall[0])
    st = Station(player)
    east = {}
    for t in (40.0, 10.0):
        ans = st.handle(json.dumps({"type": "seek", "t": T0 + t}))
        assert ans["type"] == "replay" and ans["t"] == pytest.approx(T0 + t)
        v = {x["sysid"]: x for x in st.view(PageCursor())["vehicles"]}
        east[t] = v[1]["y"]
    assert east[40.0] == pytest.approx(20.0, abs=0.6) and east[10.0] == pytest.approx(5.0, abs=0.6)
    epoch = st.epoch
    st.handle('{"type": "pause"}')
    wall[0] += 5.0
    st.pump()
    assert player.t == pytest.approx(T0 + 10.0) and st.epoch == epoch  # paused: no move
    st.handle('{"type": "speed", "speed": 4}')
    st.handle('{"type": "play"}')
    wall[0] += 5.0
    st.pump()
    assert player.t == pytest.approx(T0 + 30.0)


def _picture(st: Station) -> dict:
    """What a new page is sent, without the replay head's and the counters' fields."""
    view = st.view(PageCursor())
    return {k: view[k] for k in ("t", "vehicles", "formations", "alerts", "log", "tracks")}


def test_a_seek_from_a_checkpoint_gives_the_picture_of_a_play_from_the_start(
        tmp_path: Path) -> None:
    """A 10-minute log, a checkpoint every 2.5 minutes: sought to its end, then back to 405
    and 210 s, then forward to 510 s (past a checkpoint ahead of the head): each time the
    same picture (vehicles, formation, alerts, log, tracks) as a station that played the
    log from its start to there; and the seek back applied only the records after the
    checkpoint."""
    _write_run(tmp_path / "run.tlog", 600)
    player = ReplayPlayer(tmp_path / "run.tlog", clock=lambda: 0.0)
    st = Station(player, checkpoint_every=150.0)
    st.handle(json.dumps({"type": "seek", "t": T0 + 600.0}))
    assert len(st.checkpoints) == 3  # at 150, 300, 450 s (none in the first interval)
    applied: list[int] = []
    real_apply = st._apply
    st._apply = lambda msgs: (applied.append(len(msgs)), real_apply(msgs))  # type: ignore
    for t in (405.0, 210.0, 510.0):
        epoch = st.epoch
        st.handle(json.dumps({"type": "seek", "t": T0 + t}))
        assert st.epoch == epoch + 1  # the pages are sent the picture afresh
        fresh = Station(ReplayPlayer(tmp_path / "run.tlog", clock=lambda: 0.0),
                        checkpoint_every=1e9)  # no checkpoint: played from the start
        fresh.handle(json.dumps({"type": "seek", "t": T0 + t}))
        assert _picture(st) == _picture(fresh), t
    per_second = len(player.records) / 600.0
    assert max(applied) <= 155.0 * per_second  # at most a checkpoint interval's records
    assert st.checkpoints.before(T0 + 149.0) is None


def test_checkpoints_need_a_positive_interval() -> None:
    from medusa_onboard.monitor.web.checkpoints import Checkpoints

    with pytest.raises(ValueError, match="interval must be > 0"):
        Checkpoints(0.0, 0.0)


@pytest.mark.parametrize("argv, says", [
    (["web", "--port", "0"], "--port: must be a port 1..65535"),
    (["web", "udpin:nowhere"], "must be udpin:HOST:PORT"),
    (["web", "--keys", "/no/such/folder"], "no such folder"),
    (["web", "--tlog", "a.tlog", "--no-tlog"], "not allowed with argument"),
])
def test_bad_web_flags_are_one_line_and_exit_2(argv: list[str], says: str) -> None:
    p = subprocess.run([*MONITOR, *argv], capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, p.stderr
    assert says in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr


def test_sitl_run_web_and_monitor_exclude_each_other(tmp_path: Path) -> None:
    from conftest import medusa_sitl_argv

    p = subprocess.run([*medusa_sitl_argv(), "run", "configs/missions/paper_lawnmower.toml",
                        "--out", str(tmp_path / "o"), "--web", "--monitor"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2 and "not allowed with argument" in p.stderr
    assert not (tmp_path / "o").exists()  # refused before anything


def test_a_replay_that_cannot_be_read_exits_1(tmp_path: Path) -> None:
    bad = tmp_path / "empty.tlog"
    bad.write_bytes(b"")
    p = subprocess.run([*MONITOR, "web", "--replay", str(bad)], capture_output=True,
                       text=True, timeout=60)
    assert p.returncode == 1 and "--replay" in p.stderr and "no MAVLink frame" in p.stderr
