"""Two-way ranging through emulated S2C modems: the modems' clocks against the host's.

    python benchmarks/emulator_ranging.py [--exchanges 20] [--latencies 0,10,50]
        [--distance 150]

Starts ``medusa-sitl emulate`` (two modems ``--distance`` m apart over the paper mission's
channel: 0.2 m range noise, 500 bit/s) once per host latency X (``--host-latency-ms``:
every line to a host held back U(0, X) ms), and plays both hosts over real TCP:

* modem clock: the follower's host schedules ``AT*SENDIMS`` 0.3 s ahead on its modem's
  clock, the leader's host answers ``AT*SENDIMS`` at the ping's RECVIMS stamp + 0.4 s on
  its own, and the range is ``c ((T_reply - T_ping) - 0.4) / 2`` from the follower's
  modem stamps (the ranging of issue 18);
* host time: the same exchange in plain ``AT*SENDIM``, each host dating a reception by its
  own clock when the RECVIM line arrives; the leader answers 0.4 s after that, and the
  range is ``c ((t_reply - t_ping) - 0.4 - airtimes - 2 (latency + X / 2)) / 2``: the
  airtimes, the modem's nominal 50 ms processing latency and the host latency's mean
  taken off each leg (a host calibrated as well as it can be).

Prints a table of the range error against the true distance (mean, standard deviation,
largest) for both, per latency.
"""

from __future__ import annotations

import argparse
import contextlib
import select
import socket
import statistics
import subprocess
import sys
import time
from pathlib import Path

from medusa_onboard.links.modem.evologics import at

ROOT = Path(__file__).resolve().parents[1]
MISSION = ROOT / "configs/missions/paper_lawnmower.toml"
C, BIT_RATE, LATENCY = 1500.0, 500.0, 0.05  # the mission's channel
TURNAROUND = 0.4
PING, REPLY = b"ping-0123456789", b"reply-012345678"  # 15 bytes each, as MEDUSA's


class Host:
    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=5.0)
        self.framer = at.OutputFramer()
        self.framer.expect_value = True

    def send(self, cmd) -> float:
        self.sock.sendall(at.format_command(cmd) if not isinstance(cmd, bytes) else cmd)
        return time.monotonic()

    def wait(self, kind: type, timeout: float = 5.0) -> tuple[object, float]:
        """The next item of ``kind`` and the host time it arrived."""
        deadline = time.monotonic() + timeout
        while True:
            for item in self.framer.feed(b""):
                if isinstance(item, kind):
                    return item, time.monotonic()
            left = deadline - time.monotonic()
            if left <= 0:
                raise TimeoutError(kind.__name__)
            ready, _, _ = select.select([self.sock], [], [], left)
            if ready:
                got = [x for x in self.framer.feed(self.sock.recv(65536)) if isinstance(x, kind)]
                if got:
                    return got[0], time.monotonic()


def modem_clock_range(f: Host, ldr: Host) -> float:
    f.send(b"AT?CLOCK\n")
    clock, _ = f.wait(at.Value)
    t_ping = int(clock.text) + 300_000
    f.send(at.SendIms(2, PING, t_ping))
    rx, _ = ldr.wait(at.RecvIms)
    ldr.send(at.SendIms(1, REPLY, at.reception_start_us(rx) + round(TURNAROUND * 1e6)))
    reply, _ = f.wait(at.RecvIms)
    return C * ((at.reception_start_us(reply) - t_ping) * 1e-6 - TURNAROUND) / 2


def host_time_range(f: Host, ldr: Host, latency: float) -> float:
    t_ping = f.send(at.SendIm(2, PING, "noack"))
    _, t_heard = ldr.wait(at.RecvIm)
    time.sleep(max(0.0, t_heard + TURNAROUND - time.monotonic()))
    ldr.send(at.SendIm(1, REPLY, "noack"))
    _, t_reply = f.wait(at.RecvIm)
    known = TURNAROUND + 8 * (len(PING) + len(REPLY)) / BIT_RATE + 2 * (LATENCY + latency / 2)
    return C * ((t_reply - t_ping) - known) / 2


def _drain_oks(*hosts: Host) -> None:
    time.sleep(0.3)
    for h in hosts:
        h.sock.setblocking(False)
        with contextlib.suppress(BlockingIOError):
            h.framer.feed(h.sock.recv(65536))
        h.sock.setblocking(True)


def measure(latency_ms: float, n: int, distance: float, port: int) -> dict[str, list[float]]:
    proc = subprocess.Popen(
        [sys.executable, "-m", "sitl.cli", "emulate", str(MISSION), "--at", "0,0",
         "--at", f"{distance},0", "--port", str(port), "--host-latency-ms", str(latency_ms)],
        stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, cwd=ROOT)
    try:
        proc.stdout.readline()
        f, ldr = Host(port), Host(port + 1)
        out: dict[str, list[float]] = {"modem clock": [], "host time": []}
        for _ in range(n):
            out["modem clock"].append(modem_clock_range(f, ldr) - distance)
            _drain_oks(f, ldr)
            out["host time"].append(host_time_range(f, ldr, latency_ms / 1e3) - distance)
            _drain_oks(f, ldr)
        return out
    finally:
        proc.terminate()
        proc.wait(5)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--exchanges", type=int, default=20)
    p.add_argument("--latencies", default="0,10,50", help="host latencies X [ms], U(0, X)")
    p.add_argument("--distance", type=float, default=150.0)
    p.add_argument("--port", type=int, default=9250)
    a = p.parse_args()
    print(f"# {a.exchanges} exchanges per row, modems {a.distance:g} m apart, paper "
          "channel (range noise 0.2 m); range error [m] against the true distance")
    print("| host latency | ranging     | mean   | std    | max abs |")
    print("|--------------|-------------|--------|--------|---------|")
    for lat in (float(x) for x in a.latencies.split(",")):
        res = measure(lat, a.exchanges, a.distance, a.port)
        for name, errs in res.items():
            print(f"| U(0, {lat:3g} ms) | {name:11s} | {statistics.fmean(errs):6.2f} | "
                  f"{statistics.stdev(errs):6.2f} | {max(abs(e) for e in errs):7.2f} |",
                  flush=True)


if __name__ == "__main__":
    main()
