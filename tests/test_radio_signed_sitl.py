"""The leaders' radio signed end to end in a real ``medusa-sitl run``, and forged frames.

Issue 10, items 3 and 5. ``medusa-sitl run`` writes fresh keys to ``RUN/keys`` and starts
every daemon with ``--keys``: the leaders sign their MEDUSA_COORDINATION frames with the
fleet key, the world's relay forwards them unchanged, and each leader's verifier takes
them. The second test forges frames during a run, on real UDP sockets: the wrong key, the
largest signing timestamp, a far-future coordination stamp, the claimed sysid of the other
leader, sent (a) straight to leader 2's radio port from an address that is not its peer and
(b) to the world's relay, which forwards them from the peer's own address; plus unsigned
frames (what any host could send before). None is used, and the leaders stay within 1 m
along the path. Wall time: about 15 s per run.
"""

from __future__ import annotations

import hashlib
import json
import socket
import stat
import subprocess
import threading
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from conftest import VEHICLES, free_port_base, free_udp_port, medusa_sitl_argv, short_mission

from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.radio import COORDINATION_MSGID
from medusa_onboard.links.signing import KEY_LEN, read_key_file, signature_block
from medusa_onboard.links.sim_ports import sim_ports
from medusa_onboard.links.vehicle.base import MavParser, pack

FAR_US = 2**64 - 1  # the largest MEDUSA_COORDINATION.time_usec
REFUSED = ("not_peer", "malformed", "foreign", "wrong_sysid", "unsigned", "bad_signature",
           "replay", "invalid")


@pytest.fixture(scope="module")
def mission(mission_file: Callable[..., Path]) -> Path:
    return mission_file(short_mission("signed_radio"), extends="paper_lawnmower_improved.toml",
                        name="short.toml")


def run(mission: Path, out: Path, base: int, timeout: float = 300.0,
        during: Callable[[], None] | None = None) -> subprocess.CompletedProcess[str]:
    """``medusa-sitl run`` of ``mission`` into ``out``; ``during()`` runs in a thread while
    the run goes (it must return by itself)."""
    argv = [*medusa_sitl_argv(), "run", str(mission), "--out", str(out), "--port-base",
            str(base), "--gcs-port", str(free_udp_port()), "--vehicles", str(VEHICLES),
            "--no-figures", "--quiet"]
    th = None
    if during is not None:
        th = threading.Thread(target=during, daemon=True)
        th.start()
    p = subprocess.run(argv, capture_output=True, text=True, timeout=timeout)
    if th is not None:
        th.join(timeout=10.0)
    return p


def stop_reports(log: Path) -> dict:
    """The ``reports`` of a daemon's stop event (the last line of NAME.log)."""
    for line in reversed(log.read_text().splitlines()):
        ev = json.loads(line)
        if ev.get("event") == "stop":
            return ev["reports"]
    raise AssertionError(f"no stop event in {log}")


def coordination_frames(tlog: Path, src: int) -> list[bytes]:
    """The MEDUSA_COORDINATION frames of system ``src`` in a .tlog, in order."""
    data = tlog.read_bytes()
    out, i, parser = [], 0, MavParser()
    while i + 8 < len(data):
        i += 8  # the timestamp
        stx_len = data[i + 1]
        size = 12 + stx_len + (13 if data[i + 2] & 1 else 0)
        frame = data[i:i + size]
        i += size
        for m in parser.parse_packet(frame):
            if m.get_msgId() == COORDINATION_MSGID and m.get_srcSystem() == src:
                out.append(bytes(m.get_msgbuf()))
    return out


def along_gap(out: Path, after: float) -> np.ndarray:
    """Leader 2 minus leader 3 along the short mission's leg (heading east: y) [m], after
    ``after`` s of mission time."""
    d = np.genfromtxt(out / "truth.csv", delimiter=",", names=True)
    keep = d["t"] >= after
    return d["y2"][keep] - d["y3"][keep]


def test_a_sitl_run_is_signed_end_to_end_and_the_relay_forwards_frames_unchanged(
        mission: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    p = run(mission, out, free_port_base())
    assert p.returncode == 0, p.stdout + p.stderr
    keys = out / "keys"
    assert sorted(f.name for f in keys.iterdir()) == ["fleet.key", "vehicle-1.key",
                                                       "vehicle-2.key", "vehicle-3.key"]
    for f in keys.iterdir():
        assert stat.S_IMODE(f.stat().st_mode) == 0o600 and len(read_key_file(f)) == KEY_LEN
    logs = out / "logs"
    for me, other in ((2, 3), (3, 2)):
        radio = stop_reports(logs / f"leader{me}.log")["radio"]
        assert radio["signed"] is True
        assert radio["signed_ok"] == radio["received"] > 20, radio
        assert all(radio[k] == 0 for k in REFUSED), radio
        sent = coordination_frames(logs / f"leader{other}.tlog", other)
        heard = coordination_frames(logs / f"leader{me}.tlog", other)
        # byte for byte: what leader `other` signed is what leader `me` got, in order (the
        # last few may have been in flight when the mission ended)
        assert len(heard) == radio["received"] and heard == sent[:len(heard)]
        assert len(sent) - len(heard) <= 2
        assert all(len(f) == 10 + f[1] + 2 + 13 and f[2] & 1 and f[-13] == other
                   for f in heard)  # signed, link id = the sender's sysid
    assert np.abs(along_gap(out, 20.0)).max() < 0.5
    # the replay-protection files of each leader, in the log folder
    for name in ("leader2", "leader3"):
        assert (logs / f"{name}.radio.rx-signing.json").is_file()
        assert (logs / f"{name}.radio.tx-signing.json").is_file()


def forged(key: bytes, claimed: int = 3, gamma: float = 0.0, signed: bool = True) -> bytes:
    """A MEDUSA_COORDINATION frame from ``claimed`` stamped ``FAR_US``, signed with ``key``
    at the largest signing timestamp (or unsigned)."""
    mav = mavlink.MAVLink(None, claimed, 1)
    frame = bytearray(pack(mav, mav.medusa_coordination_encode(FAR_US, gamma)))
    if not signed:
        return bytes(frame)
    frame[2] |= 0x01
    crc = mavlink.x25crc(frame[1:-2])
    crc.accumulate(bytes([mavlink.MAVLink_medusa_coordination_message.crc_extra]))
    frame[-2:] = crc.crc.to_bytes(2, "little")
    frame += signature_block(claimed, 2**48 - 1)
    return bytes(frame) + hashlib.sha256(key + bytes(frame)).digest()[:6]


def test_forged_radio_frames_are_refused_and_coordination_goes_on(
        mission: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    base = free_port_base()
    ports = sim_ports(base, 2)
    wrong = bytes(range(KEY_LEN))
    frames = [forged(wrong), forged(wrong, gamma=-1e4), forged(wrong, signed=False)]
    sent = {"direct": 0, "relay": 0}
    stop = threading.Event()

    def forge() -> None:
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            end = time.monotonic() + 60.0
            while not stop.is_set() and time.monotonic() < end:
                for f in frames:
                    s.sendto(f, ("127.0.0.1", ports.radio))  # not the peer's address
                    s.sendto(f, ("127.0.0.1", ports.radio_relay))  # forwarded by the relay
                    sent["direct"] += 1
                    sent["relay"] += 1
                time.sleep(0.02)
        finally:
            s.close()

    try:
        p = run(mission, out, base, during=forge)
    finally:
        stop.set()
    assert p.returncode == 0, p.stdout + p.stderr
    assert sent["direct"] > 100
    reports = stop_reports(out / "logs" / "leader2.log")
    radio, leader = reports["radio"], reports["leader"]
    assert radio["not_peer"] > 50, radio  # the direct ones, dropped unparsed
    assert radio["bad_signature"] > 20 and radio["unsigned"] > 10, radio  # via the relay
    assert radio["signed_ok"] == radio["received"] > 20, radio
    assert leader["radio_future"] == 0 and leader["radio_restarts"] == 0, leader
    gap = along_gap(out, 20.0)
    assert np.abs(gap).max() < 1.0, np.abs(gap).max()


def stop_events(log: Path) -> list[dict]:
    """Every stop event of a daemon's log, one per start (a restarted daemon appends)."""
    return [e for e in map(json.loads, log.read_text().splitlines())
            if e.get("event") == "stop"]


def test_a_leader_killed_and_restarted_signs_on_past_its_last_timestamp(
        mission_file: Callable[..., Path], tmp_path: Path) -> None:
    """Leader 2's daemon SIGKILLed at 40 s and started again at 45 s (mission time): its
    radio's timestamps go on past the ones leader 3 has seen (saved once a second, with the
    margin), so leader 3 refuses none of its new frames; and the restarted leader 2 loads
    what it had accepted from leader 3 and takes leader 3's next frames."""
    m = mission_file(short_mission("signed_restart") + """
[[faults]]
kind = "kill"
target = 2
start = 40.0
end = 45.0
""", extends="paper_lawnmower_improved.toml", name="restart.toml")
    out = tmp_path / "run"
    p = run(m, out, free_port_base())
    assert p.returncode in (0, 1), p.stdout + p.stderr  # the criteria decide
    logs = out / "logs"
    starts = [e for e in map(json.loads, (logs / "leader2.log").read_text().splitlines())
              if e.get("event") == "start"]
    assert len(starts) == 2  # SIGKILLed: the first run wrote no stop event
    (second,) = stop_events(logs / "leader2.log")
    r3 = stop_reports(logs / "leader3.log")["radio"]
    assert r3["replay"] == 0 and r3["bad_signature"] == 0 and r3["unsigned"] == 0, r3
    assert second["reports"]["radio"]["signed_ok"] > 10, second["reports"]["radio"]
    assert second["reports"]["radio"]["replay"] == 0
    after = coordination_frames(logs / "leader3.tlog", 2)
    stamps = [int.from_bytes(f[-12:-6], "little") for f in after]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    assert np.abs(along_gap(out, 60.0)).max() < 1.0
