"""The ground station's I/O: signed commands, the live source on a real UDP socket and its
.tlog (read back by pymavlink and mavlogdump.py), replay into the fleet model, plot, keygen,
install-dialect."""

from __future__ import annotations

import hashlib
import json
import math
import os
import socket
import stat
import subprocess
import sys
import time
from pathlib import Path

import pymavlink
import pytest
from pymavlink import mavutil

from medusa_onboard.common.geo import LocalFrame
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.signing import read_key_file, vehicle_key_path
from medusa_onboard.links.tlog import TlogWriter
from medusa_onboard.links.vehicle.base import pack
from medusa_onboard.monitor import cli
from medusa_onboard.monitor.commands import (
    COMMANDS,
    SIGNING_EPOCH,
    CommandSigner,
    CommandUnavailable,
)
from medusa_onboard.monitor.fleet import FleetModel
from medusa_onboard.monitor.plot import FIGURES, write_figures
from medusa_onboard.monitor.sources import LiveSource, ReplaySource

MAVLOGDUMP = Path(pymavlink.__file__).parent / "tools" / "mavlogdump.py"
T0 = 1_700_000_000.0  # s, Unix


def _keys(tmp_path: Path) -> Path:
    out = tmp_path / "keys"
    assert cli.main(["keygen", "--out", str(out)]) == 0
    return out


def _signature_ok(frame: bytes, key: bytes) -> bool:
    return hashlib.sha256(key + frame[:-6]).digest()[:6] == frame[-6:]


# ---------------------------------------------------------------- keygen and commands
def test_keygen_writes_private_hex_keys_and_refuses_to_overwrite(tmp_path: Path,
                                                                 capsys) -> None:
    out = _keys(tmp_path)
    names = sorted(p.name for p in out.iterdir())
    assert names == ["fleet.key", "vehicle-1.key", "vehicle-2.key", "vehicle-3.key"]
    for p in out.iterdir():
        assert stat.S_IMODE(p.stat().st_mode) == 0o600
        text = p.read_text()
        assert len(text) == 65 and text.endswith("\n") and bytes.fromhex(text.strip())
    assert len({p.read_text() for p in out.iterdir()}) == 4  # four different keys
    before = (out / "vehicle-1.key").read_text()
    assert cli.main(["keygen", "--out", str(out)]) == 2
    assert "exist" in capsys.readouterr().err and (out / "vehicle-1.key").read_text() == before
    assert cli.main(["keygen", "--out", str(out), "--sysids", "7", "--overwrite"]) == 0
    assert (out / "vehicle-7.key").exists() and (out / "vehicle-1.key").read_text() == before
    assert cli.main(["keygen", "--out", str(out), "--sysids", "0,x"]) == 2


def test_commands_are_signed_with_the_vehicle_key(tmp_path: Path) -> None:
    keys = _keys(tmp_path)
    signer = CommandSigner(keys)
    key1 = read_key_file(vehicle_key_path(keys, 1))
    frames = [signer.encode(1, "hold"), signer.encode(1, "resume")]
    reader = mavlink.MAVLink(None)
    stamps = []
    for f, p1 in zip(frames, (0.0, 1.0), strict=True):
        assert f[2] & mavlink.MAVLINK_IFLAG_SIGNED and _signature_ok(f, key1)
        assert not _signature_ok(f, read_key_file(vehicle_key_path(keys, 2)))
        m = reader.decode(bytearray(f))
        assert (m.get_type(), m.target_system, m.target_component, m.command, m.param1) == (
            "COMMAND_LONG", 1, 1, mavlink.MAV_CMD_DO_PAUSE_CONTINUE, p1)
        assert (m.get_srcSystem(), m.get_srcComponent()) == (255, 190)
        stamps.append(int.from_bytes(f[-12:-6], "little"))
    assert stamps[1] > stamps[0]  # replay protection needs strictly newer stamps
    now = (time.time() - 1420070400.0) * 1e5  # 10 us since 2015-01-01
    assert abs(stamps[0] - now) < 60e5
    d = reader.decode(bytearray(signer.encode(3, "set_d", 15.0)))
    assert (d.command, d.param1, d.target_system) == (COMMANDS["set_d"].command, 15.0, 3)
    assert {COMMANDS[a].command for a in ("arm", "disarm")} == {400}
    assert (COMMANDS["abort"].command, COMMANDS["start"].command) == (185, 300)
    with pytest.raises(CommandUnavailable, match="value > 0"):
        signer.encode(3, "set_d", -1.0)


def test_signing_timestamps_follow_the_clock_and_never_go_back(tmp_path: Path) -> None:
    clock = [time.time()]
    signer = CommandSigner(_keys(tmp_path), clock=lambda: clock[0])

    def stamp() -> int:
        return int.from_bytes(signer.encode(2, "hold")[-12:-6], "little")

    stamp()
    clock[0] += 7200.0  # two hours without a command
    later = stamp()
    assert later == pytest.approx((clock[0] - SIGNING_EPOCH) * 100_000, abs=2)
    clock[0] -= 3600.0  # the laptop's clock set back: still strictly newer
    assert stamp() == later + 1


def test_commands_unavailable_without_keys_name_the_reason(tmp_path: Path) -> None:
    assert CommandSigner(None).unavailable(1) == "no --keys DIR given"
    keys = _keys(tmp_path)
    (keys / "vehicle-2.key").write_text("not a key\n")
    (keys / "vehicle-2.key").chmod(0o600)
    signer = CommandSigner(keys)
    assert "vehicle-2.key" in signer.unavailable(2) and "64 hex" in signer.unavailable(2)
    assert "vehicle-9.key" in signer.unavailable(9)  # missing: the file is named
    with pytest.raises(CommandUnavailable, match="vehicle 9: .*vehicle-9.key"):
        signer.encode(9, "hold")
    assert signer.unavailable(1) is None


# ---------------------------------------------------------------- live source and .tlog
def _vehicle_frames(sysid: int, n: int = 3) -> list[bytes]:
    mav = mavlink.MAVLink(None, sysid, 1)
    out = [pack(mav, mav.heartbeat_encode(11, 8, 0, 2, 4))]
    for k in range(n):
        out.append(pack(mav, mav.named_value_float_encode(k, b"gamma", float(k))))
    return out


def _poll_until(source: LiveSource, count: int, timeout: float = 10.0) -> list:
    got: list = []
    deadline = time.monotonic() + timeout
    while len(got) < count and time.monotonic() < deadline:
        got += source.poll()
        time.sleep(0.01)
    return got


def test_live_source_records_every_frame_and_answers_on_the_socket(tmp_path: Path,
                                                                  udp_port) -> None:
    port = udp_port()
    tlog = tmp_path / "live.tlog"
    source = LiveSource(f"udpin:127.0.0.1:{port}", tlog)
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(5.0)
    try:
        frames = _vehicle_frames(2)
        vehicle.sendto(b"".join(frames), ("127.0.0.1", port))  # a burst: one datagram
        vehicle.sendto(b"\xfd\x09garbage" + frames[1], ("127.0.0.1", port))
        got = _poll_until(source, 5)
        assert [m.get_type() for _, m in got] == ["HEARTBEAT"] + ["NAMED_VALUE_FLOAT"] * 4
        assert source.malformed >= 1 and source.frames_in == 5
        assert all(abs(t - time.time()) < 5 for t, _ in got)
        # the ground station's HEARTBEAT reaches the vehicle's socket
        data, _ = vehicle.recvfrom(4096)
        hb = mavlink.MAVLink(None).decode(bytearray(data))
        assert (hb.get_type(), hb.type, hb.get_srcSystem()) == ("HEARTBEAT", 6, 255)
        # flushed within a second without closing
        deadline = time.monotonic() + 3.0
        while tlog.stat().st_size < 5 * 8 + sum(map(len, frames)) + len(frames[1]):
            assert time.monotonic() < deadline, "the .tlog was not flushed within 3 s"
            source.poll()
            time.sleep(0.05)
        assert source.send(b"\xfd" + bytes(11))  # goes to the vehicle that was heard
    finally:
        vehicle.close()
        source.close()
    log = mavutil.mavlink_connection(str(tlog))
    read = []
    while (m := log.recv_match()) is not None:
        read.append((m.get_type(), m.get_srcSystem(), m._timestamp))
    assert [r[:2] for r in read] == [("HEARTBEAT", 2)] + [("NAMED_VALUE_FLOAT", 2)] * 4
    assert [r[2] for r in read] == pytest.approx([t for t, _ in got], abs=1e-5)


def _write_run(path: Path, seconds: int = 60) -> None:
    """A .tlog of three vehicles moving east at 0.5 m/s in formation (d = 13 m), 2 Hz."""
    frame = LocalFrame()
    mavs = {i: mavlink.MAVLink(None, i, 1) for i in (1, 2, 3)}
    w = TlogWriter(path)
    for k in range(2 * seconds):
        t = T0 + 0.5 * k
        us = int(t * 1e6)
        east = 0.25 * k
        for i, mav in mavs.items():
            kind = 12 if i == 1 else 11
            mode = 3 if i == 1 else 2
            if k % 2 == 0:
                w.write(pack(mav, mav.heartbeat_encode(kind, 8, 1, mode, 4)), us)
            w.write(pack(mav, mav.attitude_encode(k * 500, 0, 0, math.pi / 2, 0, 0, 0)), us)
            if i == 1:
                for name, v in (("eps_hat", 0.1 * math.sin(k / 10)), ("delta_hat", 0.2),
                                ("psi_f_hat", math.pi / 2), ("q_x", -11.26), ("q_y", 0.0),
                                ("v_ref", 0.5), ("xi", 0.49), ("rng_ok", k), ("rng_tout", 0)):
                    w.write(pack(mav, mav.named_value_float_encode(k * 500, name.encode(), v)),
                            us)
                north = 0.0
            else:
                north = 6.5 if i == 2 else -6.5
            lat, lon = frame.to_latlon_e7(north, east + (11.26 if i > 1 else 0.0))
            w.write(pack(mav, mav.global_position_int_encode(k * 500, lat, lon, 0, 0, 0, 50, 0,
                                                             9000)), us)
        if k == 10:
            w.write(pack(mavs[1], mavs[1].statustext_encode(5, b"in_formation: ok")), us)
    w.close()


def test_mavlogdump_reads_the_monitor_tlog(tmp_path: Path) -> None:
    path = tmp_path / "run.tlog"
    _write_run(path, seconds=5)
    assert cli.main(["install-dialect"]) == 0 and cli.main(["install-dialect", "--check"]) == 0
    from medusa_onboard.dialect import install

    assert all(install.is_installed(d) for d in install.target_dirs())  # MAVLink 1 and 2
    res = subprocess.run([sys.executable, str(MAVLOGDUMP), "--dialect", "medusa", "--format",
                          "json", "--types", "NAMED_VALUE_FLOAT,STATUSTEXT", str(path)],
                         capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    msgs = [json.loads(line) for line in res.stdout.splitlines() if line.startswith("{")]
    assert len(msgs) == 10 * 9
    assert msgs[0]["meta"]["timestamp"] == pytest.approx(T0)
    assert {m["data"]["name"] for m in msgs} >= {"eps_hat", "q_x", "rng_ok"}


def test_replay_feeds_the_recorded_run_into_the_model_at_speed(tmp_path: Path) -> None:
    path = tmp_path / "run.tlog"
    _write_run(path, seconds=60)
    wall = [100.0]
    src = ReplaySource(path, speed=10.0, clock=lambda: wall[0])
    model = FleetModel()
    assert src.poll() and src.now() == pytest.approx(T0)
    wall[0] += 3.0  # 3 wall seconds at x10: 30 s of log
    for t, m in src.poll():
        model.update(m, t)
    assert src.now() == pytest.approx(T0 + 30.0) and model.now == pytest.approx(T0 + 30.0)
    assert sorted(model.vehicles) == [1, 2, 3] and not src.finished
    wall[0] += 10.0
    for t, m in src.poll():
        model.update(m, t)
    assert src.finished and src.now() == pytest.approx(T0 + 59.5)
    f = model.formation()
    assert f.reconstructed == pytest.approx((0.0, 29.75), abs=0.05)
    assert f.range_success == 1.0 and f.ranges_ok == 119
    assert [e.text for e in model.log] == ["in_formation: ok"]
    with pytest.raises(ValueError, match="no MAVLink frame"):
        (tmp_path / "empty.tlog").write_bytes(b"\x00" * 40)
        ReplaySource(tmp_path / "empty.tlog")


def test_plot_writes_the_figures_from_a_tlog(tmp_path: Path) -> None:
    path = tmp_path / "run.tlog"
    _write_run(path, seconds=30)
    files = write_figures(path, tmp_path / "fig")
    assert [f.name for f in files] == list(FIGURES)
    for f in files:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and f.stat().st_size > 10_000
    assert cli.main(["plot", str(tmp_path / "missing.tlog"), "--out", str(tmp_path)]) == 1
    assert os.path.exists(tmp_path / "fig" / "fig_paths.png")
