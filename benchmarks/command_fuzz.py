"""10^5 fuzzed and forged frames at a daemon's command port: 0 accepted, 0 crashes, and
the next good command still accepted.

    python benchmarks/command_fuzz.py [--frames 100000] [--seed 1]

A real follower daemon (sim profile, ``[security] command_key``) against the lockstep
world of ``tests/test_daemon.py`` on loopback (the world steps a frame after every batch,
so control goes on throughout). A good signed hold is sent and accepted first (and
resumed), then the frames, in batches of 200 (each batch's answers are awaited, so the
socket's buffer never drops them), each one of:

- random bytes; random bytes behind a MAVLink 2 or 1 start marker;
- a valid unsigned action (any of the commands of Contract 2, random parameters);
- an action or PARAM_SET signed with a wrong key, random timestamps up to years ahead;
- the accepted hold replayed;
- a good signed action with one random bit flipped, or cut short.

Every COMMAND_ACK and PARAM_VALUE received is checked: none says ACCEPTED or a changed
value; then a good signed command (arm) must be ACCEPTED, the daemon must still answer
every world frame and stop with exit 0; its stop event's counters are printed.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import platform
import random
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))
from conftest import free_port_base, signing_now  # noqa: E402
from test_daemon import DaemonProcess, World, gcs_socket, write_config  # noqa: E402

from medusa_onboard.dialect import medusa as mavlink  # noqa: E402
from medusa_onboard.links.gcs.commands import ACTIONS  # noqa: E402
from medusa_onboard.links.signing import (  # noqa: E402
    generate_key,
    setup_signing,
    write_key_file,
)
from medusa_onboard.links.sim_ports import sim_ports  # noqa: E402
from medusa_onboard.links.vehicle.base import MavParser, pack  # noqa: E402

SYSID = 1
BATCH = 200
ACTION_IDS = sorted(ACTIONS)


def encoder(key: bytes | None, ts: int | None = None) -> mavlink.MAVLink:
    mav = mavlink.MAVLink(None, 255, 190)
    if key is not None:
        setup_signing(mav, key, 0)
        if ts is not None:
            mav.signing.timestamp = ts
    return mav


def action(mav: mavlink.MAVLink, rng: random.Random) -> bytes:
    p = [rng.choice([0.0, 1.0, rng.uniform(-1e3, 1e3), 8.0]) for _ in range(7)]
    return pack(mav, mav.command_long_encode(SYSID, 1, rng.choice(ACTION_IDS), 0, *p))


class Fuzzer:
    def __init__(self, key: bytes, replay: bytes, rng: random.Random) -> None:
        self.key, self.replay, self.rng = key, replay, rng
        self.good = encoder(key)
        self.kinds = [self.garbage, self.marked, self.unsigned, self.wrong_key,
                      self.wrong_key_param, self.replayed, self.flipped, self.truncated]
        self.counts = {k.__name__: 0 for k in self.kinds}

    def frame(self) -> bytes:
        kind = self.rng.choice(self.kinds)
        self.counts[kind.__name__] += 1
        return kind()

    def garbage(self) -> bytes:
        return self.rng.randbytes(self.rng.randint(1, 300))

    def marked(self) -> bytes:
        head = self.rng.choice([b"\xfd", b"\xfe"])
        return head + self.rng.randbytes(self.rng.randint(5, 290))

    def unsigned(self) -> bytes:
        return action(encoder(None), self.rng)

    def _forger(self) -> mavlink.MAVLink:
        ts = signing_now() + self.rng.choice([0, 10**5, 10**9, 10**12, 2**47])
        return encoder(generate_key(), ts)

    def wrong_key(self) -> bytes:
        return action(self._forger(), self.rng)

    def wrong_key_param(self) -> bytes:
        mav = self._forger()
        return pack(mav, mav.param_set_encode(SYSID, 1, b"FORM_KHP", self.rng.uniform(0, 1),
                                              mavlink.MAV_PARAM_TYPE_REAL32))

    def replayed(self) -> bytes:
        return self.replay

    def flipped(self) -> bytes:
        f = bytearray(action(self.good, self.rng))
        i = self.rng.randrange(1, len(f))  # not the start marker: that is garbage
        f[i] ^= 1 << self.rng.randrange(8)
        return bytes(f)

    def truncated(self) -> bytes:
        f = action(self.good, self.rng)
        return f[: self.rng.randrange(1, len(f))]


def answers(sock, parser: MavParser, quiet: float = 0.05) -> list:
    """Everything waiting on ``sock`` until ``quiet`` s of silence."""
    got: list = []
    sock.settimeout(quiet)
    with contextlib.suppress(TimeoutError):
        while True:
            got += parser.parse_packet(sock.recv(65535))
    return got


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=100_000)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    tmp = Path(tempfile.mkdtemp(prefix="command_fuzz_"))
    key_file = tmp / "vehicle-1.key"
    key = write_key_file(key_file)
    base = free_port_base()
    ports = sim_ports(base, SYSID)
    cfg = write_config(tmp, "follower", gcs={"follow_port_base": True},
                       security={"command_key": str(key_file)})
    sock = gcs_socket(ports.gcs_monitor)
    to = ("127.0.0.1", ports.gcs_local)
    parser = MavParser()
    world = World(base, (SYSID,))
    d = DaemonProcess(cfg, base, tmp / "logs")
    bad_acks = fuzz_answers = 0
    t0 = time.monotonic()
    try:
        world.connect([d])
        good = encoder(key)
        hold = pack(good, good.command_long_encode(SYSID, 1, mavlink.MAV_CMD_DO_PAUSE_CONTINUE,
                                                   0, 0, 0, 0, 0, 0, 0, 0))
        sock.sendto(hold, to)
        first = [m for m in answers(sock, parser, 0.5) if m.get_type() == "COMMAND_ACK"]
        assert [m.result for m in first] == [mavlink.MAV_RESULT_ACCEPTED], first
        fuzz = Fuzzer(key, hold, rng)
        sent = 0
        while sent < a.frames:
            for _ in range(min(BATCH, a.frames - sent)):
                sock.sendto(fuzz.frame(), to)
                sent += 1
            world.step()
            for m in answers(sock, parser, 0.02):
                if m.get_srcSystem() != SYSID:
                    continue
                if m.get_type() == "COMMAND_ACK":
                    fuzz_answers += 1
                    bad_acks += m.result == mavlink.MAV_RESULT_ACCEPTED
                elif m.get_type() == "PARAM_VALUE":
                    fuzz_answers += 1
                    bad_acks += abs(m.param_value - 0.25) > 1e-6  # FORM_KHP unchanged
        t_fuzz = time.monotonic() - t0
        for m in answers(sock, parser, 0.5):
            if m.get_type() == "COMMAND_ACK" and m.get_srcSystem() == SYSID:
                fuzz_answers += 1
                bad_acks += m.result == mavlink.MAV_RESULT_ACCEPTED
        arm = pack(good, good.command_long_encode(SYSID, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
                                                  0, 1, 0, 0, 0, 0, 0, 0))
        sock.sendto(arm, to)
        last = [m for m in answers(sock, parser, 0.5) if m.get_type() == "COMMAND_ACK"]
        world.step()
        code = d.stop()
        rep = d.events()[-1]["reports"]["gcs"]
    finally:
        d.kill()
        world.close()
        sock.close()
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; seed {a.seed}; {t_fuzz:.1f} s wall for the fuzz")
    print("| frames | kinds (count) | answers | accepted | good command after | daemon exit |"
          " world frames answered |")
    print("|---|---|---|---|---|---|---|")
    kinds = ", ".join(f"{k} {n}" for k, n in fuzz.counts.items())
    ok_after = [m.result for m in last] == [mavlink.MAV_RESULT_ACCEPTED]
    print(f"| {a.frames} | {kinds} | {fuzz_answers} | {bad_acks} | "
          f"{'ACCEPTED' if ok_after else last} | {code} | {world.k} of {world.k} |")
    keys = ("datagrams_in", "malformed", "unsigned", "bad_signature", "replay",
            "commands_accepted", "param_sets_accepted", "param_sets_refused")
    print("# daemon's counters: " + ", ".join(f"{k} {rep[k]}" for k in keys))
    assert bad_acks == 0 and ok_after and code == 0


if __name__ == "__main__":
    main()
