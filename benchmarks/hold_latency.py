"""From a hold command sent to the follower's thrusters at zero, in real time (target < 0.5 s).

    python benchmarks/hold_latency.py [--holds 20] [--seed 1]

The three daemons (sim profile, each with its ``[security] command_key``) as real
processes, against the world of ``tests/test_daemon.py`` paced to the wall clock: a
sensor frame every 100 ms, the acoustic channel real, the vehicles still (the follower
30 and 40 m from the leaders, so its formation law asks for full speed: its thrust is not
zero). The world's HIL link receives every actuator message; the wall time of the first
one with both thrusters at zero after the hold was sent is the end of the latency. Each
hold is sent at a random instant of the frame period (uniform), signed with the
follower's key, then a resume brings the thrust back before the next one.
"""

from __future__ import annotations

import argparse
import os
import platform
import random
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT))
from conftest import free_port_base  # noqa: E402
from test_daemon import DT, DaemonProcess, World, gcs_socket, write_config  # noqa: E402

from medusa_onboard.dialect import medusa as mavlink  # noqa: E402
from medusa_onboard.links.signing import setup_signing, write_key_file  # noqa: E402
from medusa_onboard.links.sim_ports import sim_ports  # noqa: E402
from medusa_onboard.links.vehicle.base import pack  # noqa: E402

NAMES = {1: "follower", 2: "leader2", 3: "leader3"}


class Paced:
    """The world stepped on a 100 ms wall-clock grid."""

    def __init__(self, world: World) -> None:
        self.world = world
        self.t0 = time.monotonic()

    def next_tick(self) -> float:
        return self.t0 + (self.world.k + 1) * DT

    def step(self) -> float:
        """Wait for the next tick, run the frame; the wall time its answers were in."""
        delay = self.next_tick() - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        self.world.step()
        return time.monotonic()

    def thrust(self) -> tuple[float, float]:
        a = self.world.links[1].latest
        return a.port, a.stbd


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--holds", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    a = ap.parse_args()
    rng = random.Random(a.seed)
    tmp = Path(tempfile.mkdtemp(prefix="hold_latency_"))
    base = free_port_base()
    key_file = tmp / "vehicle-1.key"
    key = write_key_file(key_file)
    daemons = []
    for sysid, name in NAMES.items():
        extra = {"security": {"command_key": str(key_file)}} if sysid == 1 else {}
        cfg = write_config(tmp, name, gcs={"follow_port_base": True}, **extra)
        daemons.append(DaemonProcess(cfg, base, tmp / "logs"))
    ports = sim_ports(base, 1)
    sock = gcs_socket(ports.gcs_monitor)
    to = ("127.0.0.1", ports.gcs_local)
    mav = mavlink.MAVLink(None, 255, 190)
    setup_signing(mav, key, 0)
    world = World(base, tuple(NAMES))
    latencies: list[float] = []
    try:
        world.connect(daemons)
        paced = Paced(world)
        while paced.thrust() == (0.0, 0.0) or world.t < 10.0:
            paced.step()
            assert world.t < 60.0, "the follower never commanded thrust"
        for _ in range(a.holds):
            time.sleep(rng.uniform(0.0, DT) * 0.95)  # a random instant of the period
            t_sent = time.monotonic()
            sock.sendto(pack(mav, mav.command_long_encode(
                1, 1, mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 0, 0, 0, 0, 0, 0, 0, 0)), to)
            while True:
                t_in = paced.step()
                if paced.thrust() == (0.0, 0.0):
                    latencies.append(t_in - t_sent)
                    break
                assert t_in - t_sent < 5.0, "the hold never reached the thrusters"
            sock.sendto(pack(mav, mav.command_long_encode(
                1, 1, mavlink.MAV_CMD_DO_PAUSE_CONTINUE, 0, 1, 0, 0, 0, 0, 0, 0)), to)
            while paced.thrust() == (0.0, 0.0):
                paced.step()
        for _ in range(3):
            paced.step()
        codes = [d.stop() for d in daemons]
    finally:
        for d in daemons:
            d.kill()
        world.close()
        sock.close()
    lat = sorted(latencies)
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; {len(lat)} holds, 100 ms frames, real time")
    print("| holds | median | p95 | worst | target | daemons' exit codes |")
    print("|---|---|---|---|---|---|")
    p95 = lat[min(len(lat) - 1, round(0.95 * (len(lat) - 1)))]
    print(f"| {len(lat)} | {1e3 * statistics.median(lat):.0f} ms | {1e3 * p95:.0f} ms | "
          f"{1e3 * lat[-1]:.0f} ms | < 500 ms | {codes} |")


if __name__ == "__main__":
    main()
