"""Who the GCS link answers (issue 16 item 11), on real loopback sockets: a configured
ground station, a stranger, a host name, ``allow_others``, and a flood.

Before, 13-14 bytes of PARAM_REQUEST_LIST / MISSION_REQUEST_LIST / AUTOPILOT_VERSION
request from any socket got up to 2 kB back (a traffic amplifier) and every parameter.
"""

from __future__ import annotations

import contextlib
import logging
import socket
import time

import pytest

from medusa_onboard.common.clock import LockstepClock
from medusa_onboard.daemon.gcs_control import GcsControl
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.gcs import GcsLink
from medusa_onboard.links.vehicle.base import MavParser, pack
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.follower_config import FollowerConfig


def _sock() -> socket.socket:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.05)
    return s


def _requests() -> list[bytes]:
    mav = mavlink.MAVLink(None, 255, 190)
    return [pack(mav, mav.param_request_list_encode(1, 1)),
            pack(mav, mav.mission_request_list_encode(1, 1, 0)),
            pack(mav, mav.command_long_encode(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                              mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                              0, 0, 0, 0, 0, 0))]


def _link(targets, **kw) -> GcsLink:
    link = GcsLink(1, ("127.0.0.1", 0), targets, role="follower", **kw)
    link.handler = GcsControl(Follower(FollowerConfig()), LockstepClock(), 0.5)
    link.open()
    return link


def _exchange(link: GcsLink, s: socket.socket, seconds: float = 0.3) -> list:
    for f in _requests():
        s.sendto(f, link.local_address)
    got: list = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        link.poll()
        with contextlib.suppress(TimeoutError):
            got += MavParser().parse_packet(s.recv(65535))
    return got


def test_a_stranger_gets_nothing_the_configured_station_everything(
        caplog: pytest.LogCaptureFixture) -> None:
    gcs, stranger = _sock(), _sock()
    host, port = gcs.getsockname()
    link = _link([("localhost", port)])  # a host name: resolved at open
    try:
        with caplog.at_level(logging.WARNING, logger="medusa_onboard.links.gcs.link"):
            assert _exchange(link, stranger) == []
            assert _exchange(link, stranger) == []  # again within the second
        assert link.stats.not_ground_station == 6 and link.stats.param_requests == 0
        warns = [r for r in caplog.records if "not a configured ground station" in r.message]
        assert len(warns) == 1  # rate-limited: one a second, the rest counted
        kinds = {m.get_type() for m in _exchange(link, gcs)}
        assert {"PARAM_VALUE", "MISSION_COUNT", "AUTOPILOT_VERSION"} <= kinds
    finally:
        link.close()
        gcs.close()
        stranger.close()


def test_allow_others_learns_up_to_max_peers_then_refuses() -> None:
    a, b = _sock(), _sock()
    link = _link([], allow_others=True, max_peers=1)
    try:
        assert any(m.get_type() == "PARAM_VALUE" for m in _exchange(link, a))
        assert _exchange(link, b) == []  # full: not answered
        assert link.stats.peers_learnt == 1 and link.stats.not_ground_station == 3
    finally:
        link.close()
        a.close()
        b.close()


def test_a_flood_is_read_a_bounded_batch_at_a_time_and_the_station_still_answered(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """The bound made small (16) so that a burst fits the kernel's socket buffer."""
    from medusa_onboard.links.gcs import link as link_module

    monkeypatch.setattr(link_module, "MAX_DATAGRAMS_PER_POLL", 16)
    gcs, flooder = _sock(), _sock()
    link = _link([gcs.getsockname()])
    try:
        for _ in range(64):
            flooder.sendto(b"\xfd" + bytes(20), link.local_address)
        time.sleep(0.05)
        assert link.poll() == 16  # the rest waits for the next wake-up
        kinds = {m.get_type() for m in _exchange(link, gcs, 1.0)}
        assert "PARAM_VALUE" in kinds
        assert link.stats.not_ground_station == 64
    finally:
        link.close()
        gcs.close()
        flooder.close()
