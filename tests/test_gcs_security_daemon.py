"""Issue 16's attacks on the ground-station link of a real daemon process (leader 2, the sim
profile, the world of ``test_daemon.World`` on loopback), each with what must happen now:

- a stranger's socket asks for the parameters, the mission, AUTOPILOT_VERSION: no answer
  at all (no amplifier, nothing disclosed), counted; the configured ground station is
  answered;
- a frame signed with the vehicle key but stamped a day ahead (a laptop's wrong clock):
  DENIED, never stored: the next good command is accepted, also after a restart;
- a signed PARAM_SET FORM_D = inf, nan, 1e30: PARAM_ERROR and the value in force;
- the command key appears nowhere in the log folder (the ``config`` event);
- every frame the vehicle sends is signed with its key (the monitor verifies them);
- after abort the HEARTBEAT says FLIGHT_TERMINATION and not armed.
"""

from __future__ import annotations

import contextlib
import math
import socket
import time
from pathlib import Path

from conftest import signing_now
from test_gcs_daemon import SYSID, start, station

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.signing import FrameVerifier, Verdict
from medusa_onboard.links.vehicle.base import pack

DAY = 86400 * 100_000  # a day of signing timestamp units (10 us)


def _stranger_asks(to: tuple[str, int]) -> tuple[int, int]:
    """Bytes a stranger sends (parameter list, mission list, AUTOPILOT_VERSION request) and
    bytes it gets back within 1 s."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.1)
    mav = mavlink.MAVLink(None, 254, 190)
    frames = [pack(mav, mav.param_request_list_encode(SYSID, 1)),
              pack(mav, mav.mission_request_list_encode(SYSID, 1, 0)),
              pack(mav, mav.command_long_encode(
                  SYSID, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                  mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0))]
    for f in frames:
        s.sendto(f, to)
    got = 0
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        with contextlib.suppress(TimeoutError):
            got += len(s.recv(65535))
    s.close()
    return sum(map(len, frames)), got


def test_the_daemon_answers_no_stranger_refuses_future_stamps_and_bad_values(
        tmp_path: Path, port_base: int) -> None:
    key_file, key, ports, logs, sock, gcs = station(tmp_path, port_base)
    disarm = mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    world, d = start(tmp_path, port_base, key_file, logs)
    try:
        for _ in range(5):
            world.step()
        sent, back = _stranger_asks(("127.0.0.1", ports.gcs_local))
        assert sent > 0 and back == 0
        good = gcs.mav(key)
        gcs.send(pack(good, good.param_request_list_encode(SYSID, 1)))
        gcs.wait_for("PARAM_VALUE")  # the configured ground station is answered

        # signed with the right key, a day ahead: refused; the right clock goes on
        ahead = gcs.mav(key, ts=signing_now(DAY))
        assert gcs.command(ahead, disarm, 0.0)[0] == mavlink.MAV_RESULT_DENIED
        assert gcs.command(good, disarm, 1.0)[0] == mavlink.MAV_RESULT_ACCEPTED

        # FORM_D = inf, nan, 1e30: PARAM_ERROR, the side in force (13 m) re-sent
        for bad in (math.inf, math.nan, 1e30):
            gcs.send(pack(good, good.param_set_encode(SYSID, 1, b"FORM_D", bad,
                                                      mavlink.MAV_PARAM_TYPE_REAL32)))
            err = gcs.wait_for("PARAM_ERROR")
            assert err.error == mavlink.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
            pv = gcs.wait_for("PARAM_VALUE", lambda m: m.param_id == "FORM_D")
            assert pv.param_value == 13.0

        # the vehicle's frames are signed with its key
        v = FrameVerifier(key)
        mark = len(gcs.seen)
        hb = gcs.wait_for("HEARTBEAT", after=mark)
        assert v.check(bytes(hb.get_msgbuf())) is Verdict.OK

        # abort: the HEARTBEAT says it
        assert gcs.command(good, mavlink.MAV_CMD_DO_FLIGHTTERMINATION, 1.0)[0] == \
            mavlink.MAV_RESULT_ACCEPTED
        world.step()
        mark = len(gcs.seen)
        hb = gcs.wait_for("HEARTBEAT", after=mark)
        assert hb.system_status == mavlink.MAV_STATE_FLIGHT_TERMINATION
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert d.stop() == 0, d.stderr()
        events = d.events()
    finally:
        d.kill()
        world.close()
    rep = events[-1]["reports"]["gcs"]
    assert rep["not_ground_station"] == 3 and rep["future"] == 1
    # the key in no log file, in any spelling
    text = "".join(p.read_text(errors="replace") for p in logs.iterdir() if p.is_file()
                   and not p.name.endswith(".tlog"))
    for spelling in (key.hex(), key.hex().upper(), str(key), repr(key)[2:-1]):
        assert spelling not in text

    # restarted on the same state: the day-ahead frame was never stored, no lockout
    world, d = start(tmp_path, port_base, key_file, logs)
    try:
        assert gcs.command(gcs.mav(key), mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 0.0)[0] == \
            mavlink.MAV_RESULT_ACCEPTED
        assert d.stop() == 0, d.stderr()
    finally:
        d.kill()
        world.close()
        sock.close()
