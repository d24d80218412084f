"""Issue 16's attacks (items 8-14) against a live SITL run and a live monitor; prints a table.

    python benchmarks/attacks.py [--flood-seconds 10] [--flood-rate 20000]

Runs ``medusa-sitl run`` (a one-leg mission, paced at real time, fresh keys in RUN/keys)
with this script as the ground station on the run's ``--gcs-port``, then, while it runs:

1. ``amplifier``: a stranger's socket asks the follower for its parameter list, its
   mission and AUTOPILOT_VERSION (13-33 bytes each): bytes back, parameters disclosed;
2. ``key in log``: the follower's command key (hex) searched in the run's log folder;
3. ``future stamp``: a set d = 13 (the side in force) signed with the follower's key on
   link 0, stamped one day ahead (a laptop whose clock is wrong); then the same command on
   the right clock, as every other monitor would send it: the two COMMAND_ACKs;
4. ``param inf``: a signed PARAM_SET FORM_D = inf to the follower (on link 1): the value in
   force after;
5. ``abort heartbeat``: a signed abort to leader 3: its next HEARTBEAT (armed, status);
6. ``acoustic hijack``: another process sends the 1-byte hello of sysid 1 to the world's
   acoustic relay every 0.1 s for 5 s: the follower's deliveries it receives;
7. ``flood``: ``--flood-rate`` datagrams/s for ``--flood-seconds`` at both ends of the
   follower's HIL link: is the run still going afterwards;

then, without the run: 8. ``forged telemetry``: a monitor (``LiveSource`` on udpin) gets a
fake abort HEARTBEAT and STATUSTEXT as vehicle 1 from another socket, with the keys where
the monitor takes them: shown or not; 9. ``key 0644``: a key file readable by everyone;
10. ``corrupt state``: a torn replay-state file at start.

Run it with the interpreter of the checkout to measure (its ``medusa-sitl`` is used):
``/work/main/.venv/bin/python benchmarks/attacks.py --repo /work/main`` gave the "before"
column of benchmarks/README.md.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.signing import read_key_file, setup_signing, write_key_file
from medusa_onboard.links.vehicle.base import MavParser, pack

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from conftest import free_port_base, free_udp_port, short_mission  # noqa: E402

SET_D = 43100  # MAV_CMD_MEDUSA_SET_FORMATION_SIDE
DAY = 86400.0


def _stamp(ahead: float = 0.0) -> int:
    return int((time.time() + ahead - 1420070400.0) * 100_000)


class Ground:
    """The configured ground station: the run's --gcs-port; learns each vehicle's address."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.parser = MavParser()
        self.addr: dict[int, tuple[str, int]] = {}
        self.seen: list = []

    def pump(self, seconds: float) -> list:
        got: list = []
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            try:
                data, a = self.sock.recvfrom(65535)
            except TimeoutError:
                continue
            for m in self.parser.parse_packet(data):
                self.addr.setdefault(m.get_srcSystem(), a)
                got.append(m)
        self.seen += got
        return got

    def wait(self, kind: str, sysid: int, pred=lambda m: True, timeout: float = 3.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for m in self.pump(0.1):
                if m.get_type() == kind and m.get_srcSystem() == sysid and pred(m):
                    return m
        return None

    def signed(self, key: bytes, ahead: float = 0.0, link_id: int = 0) -> mavlink.MAVLink:
        mav = mavlink.MAVLink(None, 255, 190)
        setup_signing(mav, key, link_id)
        mav.signing.timestamp = _stamp(ahead)
        return mav

    def command(self, mav, sysid: int, command: int, p1: float) -> str:
        self.sock.sendto(pack(mav, mav.command_long_encode(sysid, 1, command, 0, p1, 0, 0, 0,
                                                           0, 0, 0)), self.addr[sysid])
        ack = self.wait("COMMAND_ACK", sysid, lambda m: m.command == command)
        return "no ACK" if ack is None else mavlink.enums["MAV_RESULT"][ack.result].name[11:]


def amplifier(g: Ground) -> str:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.settimeout(0.1)
    mav = mavlink.MAVLink(None, 254, 190)
    frames = [pack(mav, mav.param_request_list_encode(1, 1)),
              pack(mav, mav.mission_request_list_encode(1, 1, 0)),
              pack(mav, mav.command_long_encode(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                                148, 0, 0, 0, 0, 0, 0))]
    for f in frames:
        s.sendto(f, g.addr[1])
    back, params = 0, set()
    end = time.monotonic() + 2.0
    while time.monotonic() < end:
        try:
            data = s.recv(65535)
        except TimeoutError:
            continue
        back += len(data)
        params |= {m.param_id for m in MavParser().parse_packet(data)
                   if m.get_type() == "PARAM_VALUE"}
    s.close()
    sent = sum(map(len, frames))
    return f"{sent} B in, {back} B out ({back / sent:.0f}x), {len(params)} parameters disclosed"


def key_in_log(logs: Path, key: bytes) -> str:
    spellings = (key.hex(), str(key), json.dumps(str(key))[1:-1])  # hex, repr, in JSON
    hits = [p.name for p in logs.iterdir() if p.is_file() and not p.name.endswith(".tlog")
            and any(sp in p.read_text(errors="replace") for sp in spellings)]
    return f"the key in {', '.join(hits)}" if hits else "in no log file"


def future_stamp(g: Ground, key: bytes) -> str:
    ahead = g.command(g.signed(key, DAY), 1, SET_D, 13.0)
    right = g.command(g.signed(key), 1, SET_D, 13.0)
    return f"day-ahead frame {ahead}; next good command {right}"


def acoustic_hijack(base: int) -> str:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    s.setblocking(False)
    got = 0
    end = time.monotonic() + 5.0
    while time.monotonic() < end:
        s.sendto(b"\x01", ("127.0.0.1", base + 2))
        t = time.monotonic() + 0.1
        while time.monotonic() < t:
            try:
                if len(s.recv(65535)) > 16:
                    got += 1
            except BlockingIOError:
                time.sleep(0.005)
    s.close()
    return f"{got} deliveries to the follower stolen"


def flood(base: int, run: subprocess.Popen, seconds: float, rate: float) -> str:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    junk = b"\xfd" + os.urandom(40)
    sent = 0
    t0 = time.monotonic()
    while (now := time.monotonic()) < t0 + seconds and run.poll() is None:
        while sent < (now - t0) * rate:
            for port in (base + 11, base + 10):  # the follower's HIL ports, both ends
                s.sendto(junk, ("127.0.0.1", port))
            sent += 1
        time.sleep(0.001)
    s.close()
    time.sleep(3.0)
    alive = run.poll() is None
    return (f"{sent} x 2 datagrams in {seconds:g} s: run "
            + ("still going" if alive else f"ended (exit {run.returncode})"))


def param_inf(g: Ground, key: bytes) -> str:
    mav = g.signed(key, link_id=1)  # not link 0: the future-stamp attack may have locked it
    g.sock.sendto(pack(mav, mav.param_set_encode(1, 1, b"FORM_D", math.inf,
                                                 mavlink.MAV_PARAM_TYPE_REAL32)), g.addr[1])
    mark = len(g.seen)
    pv = g.wait("PARAM_VALUE", 1, lambda m: m.param_id == "FORM_D")
    g.pump(0.3)
    err = any(m.get_type() == "PARAM_ERROR" for m in g.seen[mark:])
    return ("no answer" if pv is None else f"FORM_D now {pv.param_value:g}") + (
        ", PARAM_ERROR" if err else "")


def abort_heartbeat(g: Ground, key: bytes) -> str:
    res = g.command(g.signed(key), 3, mavlink.MAV_CMD_DO_FLIGHTTERMINATION, 1.0)
    g.pump(1.5)
    hb = g.wait("HEARTBEAT", 3)
    if hb is None:
        return f"abort {res}; no HEARTBEAT"
    armed = bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)
    status = mavlink.enums["MAV_STATE"][hb.system_status].name
    return f"abort {res}; HEARTBEAT armed={armed}, {status}"


def forged_telemetry(tmp: Path) -> str:
    from medusa_onboard.monitor.sources import LiveSource

    keys = tmp / "monitor-keys"
    keys.mkdir()
    write_key_file(keys / "vehicle-1.key")
    port = free_udp_port()
    kw = {}
    if "gate" in inspect.signature(LiveSource).parameters:  # this branch: keys verify
        from medusa_onboard.monitor.trust import TelemetryGate
        kw["gate"] = TelemetryGate(keys)
    src = LiveSource(f"udpin:127.0.0.1:{port}", None, **kw)
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    mav = mavlink.MAVLink(None, 1, 1)
    s.sendto(pack(mav, mav.heartbeat_encode(12, 8, 1, 7, mavlink.MAV_STATE_FLIGHT_TERMINATION)),
             ("127.0.0.1", port))
    s.sendto(pack(mav, mav.statustext_encode(2, b"abort")), ("127.0.0.1", port))
    shown: list = []
    end = time.monotonic() + 1.0
    while time.monotonic() < end:
        shown += [m.get_type() for _, m in src.poll()]
        time.sleep(0.01)
    s.close()
    src.close()
    return f"shown as vehicle 1: {', '.join(shown) or 'nothing'}"


def key_0644(tmp: Path) -> str:
    path = tmp / "open.key"
    write_key_file(path)
    path.chmod(0o644)
    try:
        read_key_file(path)
    except ValueError as e:
        return f"refused: {str(e).split(': ', 1)[1][:40]}..."
    return "accepted silently"


def corrupt_state(tmp: Path) -> str:
    from medusa_onboard.links.signing import FrameVerifier

    path = tmp / "x.rx-signing.json"
    path.write_text("{torn")
    try:
        FrameVerifier(bytes(32), path)
    except ValueError:
        return "start refused (the daemon exits)"
    aside = list(tmp.glob("x.rx-signing.json.corrupt-*"))
    return f"set aside as {aside[0].name.split('.json.')[1]}, started" if aside else "started"


def run_attacks(repo: Path, tmp: Path, flood_s: float, rate: float) -> list[tuple[str, str]]:
    base, gcs_port = free_port_base(), free_udp_port()
    mission = tmp / "attacks.toml"
    mission.write_text(f'extends = "{repo / "configs/missions/paper_lawnmower_improved.toml"}"'
                       + short_mission("attacks"))
    out = tmp / "run"
    g = Ground(gcs_port)
    env = {**os.environ, "PYTHONPATH": str(repo)}
    run = subprocess.Popen([sys.executable, "-m", "sitl.cli", "run", str(mission), "--out",
                            str(out), "--speed", "1", "--no-figures", "--quiet",
                            "--port-base", str(base), "--gcs-port", str(gcs_port)],
                           cwd=repo, env=env, stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    rows: list[tuple[str, str]] = []
    try:
        end = time.monotonic() + 60
        while not {1, 2, 3} <= set(g.addr) and time.monotonic() < end:
            g.pump(0.2)
        if not {1, 2, 3} <= set(g.addr):
            raise RuntimeError("the run's vehicles were not heard within 60 s")
        g.pump(3.0)
        keys = out / "keys"
        k1, k3 = read_key_file(keys / "vehicle-1.key"), read_key_file(keys / "vehicle-3.key")
        rows.append(("amplifier (PARAM/MISSION/VERSION from a stranger)", amplifier(g)))
        rows.append(("command key in the logs", key_in_log(out / "logs", k1)))
        rows.append(("signed frame 1 day ahead, then a good one", future_stamp(g, k1)))
        rows.append(("signed PARAM_SET FORM_D = inf", param_inf(g, k1)))
        rows.append(("HEARTBEAT after a signed abort (leader 3)", abort_heartbeat(g, k3)))
        rows.append(("1-byte hello for sysid 1 at the acoustic relay", acoustic_hijack(base)))
        rows.append((f"flood {rate:g}/s at the follower's HIL ports",
                     flood(base, run, flood_s, rate)))
    finally:
        if run.poll() is None:
            run.send_signal(signal.SIGINT)
            try:
                run.wait(30)
            except subprocess.TimeoutExpired:
                run.kill()
        g.sock.close()
    rows.append(("forged abort HEARTBEAT + STATUSTEXT at the monitor", forged_telemetry(tmp)))
    rows.append(("key file mode 0644", key_0644(tmp)))
    rows.append(("corrupt replay-state file at start", corrupt_state(tmp)))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repo", type=Path, default=ROOT, help="checkout whose code runs")
    ap.add_argument("--flood-seconds", type=float, default=10.0)
    ap.add_argument("--flood-rate", type=float, default=20000.0)
    ap.add_argument("--json", type=Path, default=None, help="also write the rows here")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        rows = run_attacks(args.repo.resolve(), Path(d), args.flood_seconds, args.flood_rate)
    w = max(len(a) for a, _ in rows)
    print(f"{'attack':<{w}} | what happened ({args.repo.resolve()})")
    print("-" * w + "-|-" + "-" * 60)
    for a, r in rows:
        print(f"{a:<{w}} | {r}")
    if args.json is not None:
        args.json.write_text(json.dumps(rows, indent=1) + "\n")


if __name__ == "__main__":
    main()
