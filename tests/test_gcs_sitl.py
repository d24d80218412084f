"""Standard ground-station tools on a real ``medusa-sitl run`` (world and three daemons as
processes, paced at 4x real time so that the tools have time to talk): a pymavlink client
(``mavutil`` udpin on the run's GCS port) and a MAVProxy process.

The vehicle configs are the shipped ones, passed with ``--vehicles``; the run writes fresh
keys to ``RUN/keys`` and gives them to the daemons (``--keys``), and the client signs with
them.
"""

from __future__ import annotations

import math
import os
import queue
import re
import shutil
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from conftest import (
    VEHICLES,
    free_port_base,
    free_udp_port,
    medusa_sitl_argv,
    short_mission,
    signing_now,
)

from medusa_onboard.common.geo import LocalFrame
from medusa_onboard.dialect.install import install
from medusa_onboard.links.signing import (
    generate_key,
    read_key_file,
    setup_signing,
    vehicle_key_path,
)
from medusa_onboard.roles.params import PARAMS

SPEED = "4"  # x real time: the short mission (121 s) takes about 30 s
NAMES = {1: "follower", 2: "leader2", 3: "leader3"}
L = math.sqrt(3.0) / 2.0 * 13.0  # the follower's goal behind the leaders' midpoint [m]


@pytest.fixture(scope="module")
def vehicles(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The shipped vehicle configs (their mission path made absolute); ``medusa-sitl run``
    gives each daemon its key with ``--keys RUN/keys``."""
    folder = tmp_path_factory.mktemp("vehicles")
    for name in NAMES.values():
        text = (VEHICLES / f"{name}.toml").read_text()
        text = re.sub(r'^mission = "\.\./', f'mission = "{VEHICLES.parent.as_posix()}/',
                      text, flags=re.M)
        (folder / f"{name}.toml").write_text(text)
    return folder


def run_keys(out: Path, timeout: float = 30.0) -> dict[int, bytes]:
    """The vehicle keys a ``medusa-sitl run`` wrote to ``out/keys`` (waits for them)."""
    deadline = time.monotonic() + timeout
    paths = {s: vehicle_key_path(out / "keys", s) for s in NAMES}
    while not all(p.exists() for p in paths.values()):
        assert time.monotonic() < deadline, "medusa-sitl run wrote no RUN/keys"
        time.sleep(0.1)
    return {s: read_key_file(p) for s, p in paths.items()}


@pytest.fixture(scope="module")
def mission(mission_file: Callable[..., Path]) -> Path:
    return mission_file(short_mission("short_gcs"), extends="paper_lawnmower_improved.toml",
                        name="short_gcs.toml")


def start_run(mission: Path, vehicles: Path, out: Path, gcs_port: int) -> subprocess.Popen:
    argv = [*medusa_sitl_argv(), "run", str(mission), "--out", str(out), "--seed", "1",
            "--port-base", str(free_port_base()), "--gcs-port", str(gcs_port),
            "--vehicles", str(vehicles), "--speed", SPEED, "--no-figures", "--quiet"]
    return subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def finish(run: subprocess.Popen) -> str:
    try:
        out, _ = run.communicate(timeout=120)
    except subprocess.TimeoutExpired:
        run.kill()
        out, _ = run.communicate()
        raise AssertionError(f"medusa-sitl run did not finish:\n{out}") from None
    assert run.returncode in (0, 1), out
    return out


class Client:
    """A pymavlink ground station on the run's GCS port, with one signing encoder per
    vehicle key."""

    def __init__(self, port: int) -> None:
        install()  # the MEDUSA dialect where pymavlink looks for it
        from pymavlink import mavutil

        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", dialect="medusa",
                                               source_system=255, source_component=190)
        self.mavlink = mavutil.mavlink
        self.signed: dict = {}  # sysid -> signing encoder, once the run's keys exist
        self.unsigned = self._encoder(None)
        self.msgs: list = []

    def _encoder(self, key: bytes | None, ts: int | None = None):
        mav = self.mavlink.MAVLink(None, 255, 190)
        if key is not None:
            setup_signing(mav, key, 0)
            if ts is not None:
                mav.signing.timestamp = ts
        return mav

    def collect(self, seconds: float, until: Callable[[], bool] | None = None) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end and not (until and until()):
            m = self.conn.recv_match(blocking=True, timeout=0.2)
            if m is not None and m.get_type() != "BAD_DATA":
                self.msgs.append(m)

    def of(self, kind: str, sysid: int | None = None, since: int = 0) -> list:
        return [m for m in self.msgs[since:] if m.get_type() == kind
                and (sysid is None or m.get_srcSystem() == sysid)]

    def send(self, mav, msg) -> bytes:
        frame = bytes(msg.pack(mav))
        mav.seq = (mav.seq + 1) & 0xFF
        self.conn.write(frame)
        return frame

    def command(self, mav, sysid: int, command: int, p1: float = 0.0,
                frame: bytes | None = None) -> tuple[int, bytes]:
        mark = len(self.msgs)
        if frame is None:
            frame = self.send(mav, mav.command_long_encode(sysid, 1, command, 0, p1, 0, 0, 0,
                                                           0, 0, 0))
        else:
            self.conn.write(frame)
        self.collect(5.0, lambda: bool(self.of("COMMAND_ACK", sysid, mark)))
        (ack,) = self.of("COMMAND_ACK", sysid, mark)
        assert ack.command == command
        return ack.result, frame

    def param(self, mav, sysid: int, pid: str, value: float | None = None) -> float:
        """Set (value given) or read a parameter of ``sysid``; the PARAM_VALUE's value."""
        mark = len(self.msgs)
        if value is None:
            self.send(mav, mav.param_request_read_encode(sysid, 1, pid.encode(), -1))
        else:
            self.send(mav, mav.param_set_encode(sysid, 1, pid.encode(), value,
                                                self.mavlink.MAV_PARAM_TYPE_REAL32))
        got = lambda: [p for p in self.of("PARAM_VALUE", sysid, mark) if p.param_id == pid]  # noqa: E731
        self.collect(5.0, lambda: bool(got()))
        return got()[-1].param_value

    def mode_of(self, sysid: int, since: int) -> Callable[[], int | None]:
        def last() -> int | None:
            hb = self.of("HEARTBEAT", sysid, since)
            return hb[-1].custom_mode if hb else None

        return last


def test_a_pymavlink_client_sees_the_vehicles_sets_parameters_and_commands_them(
        mission: Path, vehicles: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MAVLINK20", "1")  # mavutil's dialects/v20 (MAVLink 2, signing)
    port = free_udp_port()
    client = Client(port)
    run = start_run(mission, vehicles, tmp_path / "run", port)
    try:
        keys = run_keys(tmp_path / "run")
        client.signed = {s: client._encoder(k) for s, k in keys.items()}
        ml = client.mavlink
        client.collect(60.0, lambda: len(client.of("GLOBAL_POSITION_INT", 1)) >= 5)
        client.collect(4.0)  # 16 s of the mission more: every vehicle under way
        # the three vehicles, their types and modes
        hb = {s: client.of("HEARTBEAT", s) for s in NAMES}
        assert {s: {m.type for m in hb[s]} for s in NAMES} == {
            1: {ml.MAV_TYPE_SUBMARINE}, 2: {ml.MAV_TYPE_SURFACE_BOAT},
            3: {ml.MAV_TYPE_SURFACE_BOAT}}
        assert hb[2][-1].custom_mode == ml.MEDUSA_LEADER_MODE_FOLLOWING
        assert hb[1][-1].custom_mode in (ml.MEDUSA_FOLLOWER_MODE_ACQUIRING,
                                         ml.MEDUSA_FOLLOWER_MODE_IN_FORMATION)
        assert hb[1][-1].base_mode & ml.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        for kind in ("SYS_STATUS", "GPS_RAW_INT", "VFR_HUD", "ATTITUDE", "MISSION_CURRENT"):
            assert {m.get_srcSystem() for m in client.of(kind)} == {1, 2, 3}, kind
        texts = [m.text for m in client.of("STATUSTEXT", 2)]
        assert any("following" in t for t in texts)

        # moving positions, the follower's estimate about L behind the leaders' midpoint
        frame = LocalFrame()
        pos = {s: [frame.from_latlon_e7(m.lat, m.lon) for m in client.of(
            "GLOBAL_POSITION_INT", s)] for s in NAMES}
        for s in NAMES:
            assert math.dist(pos[s][0], pos[s][-1]) > 1.0, NAMES[s]
        mid = [(a + b) / 2 for a, b in zip(pos[2][-1], pos[3][-1], strict=True)]
        assert abs(math.dist(mid, pos[1][-1]) - L) < 3.0
        assert client.of("GPS_RAW_INT", 1)[-1].fix_type == ml.GPS_FIX_TYPE_NO_GPS
        names = {m.name for m in client.of("NAMED_VALUE_FLOAT", 1)}
        assert {"q_x", "q_y", "pos_sd", "psi_f_hat"} <= names

        # a parameter round trip on leader 3
        k3 = client.signed[3]
        assert client.param(k3, 3, "PF_LOOKAHEAD", 6.0) == pytest.approx(6.0)
        assert client.param(client.unsigned, 3, "PF_LOOKAHEAD") == pytest.approx(6.0)
        assert client.param(k3, 3, "PF_LOOKAHEAD", -1.0) == pytest.approx(6.0)
        assert client.param(client.unsigned, 3, "PF_LOOKAHEAD", 7.0) == pytest.approx(6.0)

        # commands to the follower: unsigned, wrong key, signed, replayed, forged + good
        pause = ml.MAV_CMD_DO_PAUSE_CONTINUE
        assert client.command(client.unsigned, 1, pause, 0.0)[0] == ml.MAV_RESULT_DENIED
        wrong = client._encoder(generate_key())
        assert client.command(wrong, 1, pause, 0.0)[0] == ml.MAV_RESULT_DENIED
        mark = len(client.msgs)
        result, hold = client.command(client.signed[1], 1, pause, 0.0)
        assert result == ml.MAV_RESULT_ACCEPTED
        mode = client.mode_of(1, mark)
        client.collect(5.0, lambda: mode() == ml.MEDUSA_FOLLOWER_MODE_HOLD)
        assert mode() == ml.MEDUSA_FOLLOWER_MODE_HOLD
        assert client.command(None, 1, pause, frame=hold)[0] == ml.MAV_RESULT_DENIED
        forged = client._encoder(generate_key(), ts=signing_now(10**7))
        assert client.command(forged, 1, pause, 1.0)[0] == ml.MAV_RESULT_DENIED
        mark = len(client.msgs)
        assert client.command(client.signed[1], 1, pause, 1.0)[0] == ml.MAV_RESULT_ACCEPTED
        mode = client.mode_of(1, mark)
        client.collect(5.0, lambda: mode() == ml.MEDUSA_FOLLOWER_MODE_RECOVERING)
        assert mode() == ml.MEDUSA_FOLLOWER_MODE_RECOVERING
    finally:
        out = finish(run)
        client.conn.close()
    del out


def mavproxy() -> str:
    """MAVProxy's command; skips the test without it (it is the `gcs-test` extra, out of
    `dev` for its weight), except in CI, which installs it: there its absence fails."""
    exe = Path(sys.executable).parent / "mavproxy.py"
    if not exe.exists():
        exe = shutil.which("mavproxy.py")  # type: ignore[assignment]
    if not exe:
        why = "MAVProxy is not installed: it is the gcs-test extra, pip install -e '.[gcs-test]'"
        if os.environ.get("CI"):
            pytest.fail(why + " (CI installs it: .ci/run)")
        pytest.skip(why)
    return str(exe)


def n_params(role: str) -> int:
    return sum(role in p.roles for p in PARAMS)


class Lines:
    """A process's output lines, read by a thread, waited for with a bound."""

    def __init__(self, proc: subprocess.Popen) -> None:
        self.q: queue.Queue[str] = queue.Queue()
        self.all: list[str] = []
        threading.Thread(target=self._read, args=(proc.stdout,), daemon=True).start()

    def _read(self, stream) -> None:
        for line in stream:
            self.q.put(line)

    def wait(self, pattern: str, timeout: float) -> re.Match | None:
        end = time.monotonic() + timeout
        while (left := end - time.monotonic()) > 0:
            try:
                line = self.q.get(timeout=left)
            except queue.Empty:
                return None
            self.all.append(line)
            m = re.search(pattern, line)
            if m:
                return m
        return None


def test_mavproxy_lists_the_three_vehicles_and_fetches_their_parameters(
        mission: Path, vehicles: Path, tmp_path: Path) -> None:
    """MAVProxy driven through its stdin: the three vehicles are detected, then ``vehicle
    N`` and ``param fetch`` for each; MAVFTP's NAK makes it fall back to the parameter list
    at once."""
    exe = mavproxy()  # before the run: a skip starts nothing
    port = free_udp_port()
    run = start_run(mission, vehicles, tmp_path / "run", port)
    received = []
    try:
        mp = subprocess.Popen(
            [exe, f"--master=udpin:127.0.0.1:{port}", "--state-basedir",
             str(tmp_path / "mavproxy")],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
            text=True, cwd=tmp_path)
        out = Lines(mp)
        try:
            assert mp.stdin is not None
            detected = set()
            while detected != set(NAMES):
                m = out.wait(r"Detected vehicle (\d+):1", 60.0)
                assert m is not None, "".join(out.all)
                detected.add(int(m.group(1)))
            for s in NAMES:
                t0 = time.monotonic()
                mp.stdin.write(f"vehicle {s}\nparam fetch\n")
                mp.stdin.flush()
                m = out.wait(r"Received (\d+) parameters", 20.0)
                assert m is not None, "".join(out.all)
                received.append((int(m.group(1)), time.monotonic() - t0))
            # MAVFTP was refused at once: no FTP retry runs into a timeout afterwards
            assert out.wait(r"FTP: request timed out", 3.0) is None, "".join(out.all)
            mp.stdin.write("exit\n")
            mp.stdin.flush()
        finally:
            mp.kill()
            mp.wait(10)
    finally:
        finish(run)
    assert [n for n, _ in received] == [n_params("follower"), n_params("leader"),
                                        n_params("leader")]
    assert all(dt < 5.0 for _, dt in received), received  # no FTP timeout waited for
