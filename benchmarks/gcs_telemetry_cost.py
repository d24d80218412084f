"""What a daemon's ground-station telemetry costs, as a fraction of one core (target < 1 %).

    python benchmarks/gcs_telemetry_cost.py [--seconds 600]

For each vehicle (the shipped configs, the improved paper mission), the daemon's own
objects: the role core, the links (only the GCS socket opened, sending to a UDP sink on
loopback), the frame runner and :class:`GcsFeed`. The core is ticked at 10 Hz on a
straight run with both ranges arriving (the follower's estimator, progress and mode
work as in a run); only the telemetry is timed, with the process CPU clock: the
follower's ``estimates`` dict, ``GcsFeed.publish`` (the status snapshot, the messages due,
their encoding and the ``sendto``) and the HEARTBEAT at 1 Hz. Real time: one vehicle
second is one wall second, so CPU seconds per vehicle second is the fraction of a core.
Rows: the default rates of ``[gcs.rates]``, and every message at 10 Hz ("full rate").
"""

from __future__ import annotations

import argparse
import os
import platform
import socket
import sys
import time
from dataclasses import replace
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing, RangeReply  # noqa: E402
from medusa_onboard.common.clock import LockstepClock  # noqa: E402
from medusa_onboard.daemon.frame import FrameRunner  # noqa: E402
from medusa_onboard.daemon.gcs_feed import GcsFeed  # noqa: E402
from medusa_onboard.daemon.link_set import Links  # noqa: E402
from medusa_onboard.daemon.role_core import load_run  # noqa: E402
from medusa_onboard.links.gcs import StreamRates  # noqa: E402
from medusa_onboard.links.gcs.stream import StreamScheduler  # noqa: E402
from medusa_onboard.roles.core_io import NavSample  # noqa: E402

MISSION = ROOT / "configs" / "missions" / "paper_lawnmower_improved.toml"
VEHICLES = {"follower": 1, "leader2": 2, "leader3": 3}
FULL = StreamRates(**{k: 10.0 for k in StreamRates().__dict__})


def measure(name: str, seconds: float, rates: StreamRates | None) -> tuple[float, int]:
    """CPU seconds of telemetry per vehicle second, and frames sent."""
    setup = load_run(ROOT / "configs" / "vehicles" / f"{name}.toml", "sim", mission=MISSION)
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    s = setup.settings
    s = replace(s, gcs=replace(s.gcs, targets=(sink.getsockname(),)))
    links = Links(s, setup.plan, LockstepClock(), lambda b: None)
    gcs = links.gcs
    assert gcs is not None
    if rates is not None:
        gcs.scheduler = StreamScheduler(rates)
    gcs.open()
    links.states["vehicle"] = True
    core = setup.core
    runner = FrameRunner(core, links, lambda b: None)
    runner.armed = True
    feed = GcsFeed(gcs, runner, 1.0, gcs.mission)
    follower = name == "follower"
    codecs = {i: AcousticCodec(i, known_systems=(1,)) for i in (2, 3)}
    listen = AcousticCodec(9, known_systems=(1,))
    due: list[tuple[float, float, bytes]] = []  # (delivery t, reception start, reply)
    cpu = 0.0
    n = round(seconds * 10)
    centre = setup.plan.centre_path()
    d = setup.plan.formation.d
    turn = setup.plan.follower.ranging.turnaround
    for k in range(n):
        t = k / 10.0
        s_c = min(0.5 * t, centre.length)
        x, y = centre.point(s_c)
        psi = centre.heading(s_c)
        nav = NavSample(t, psi, 0.0, 0.5, None if follower else x, None if follower else y)
        for item in [i for i in due if i[0] <= t + 1e-9]:  # replies: ranges of d
            due.remove(item)
            core.on_packet(t, item[1], item[2])
        core.on_sensors(nav)
        out = core.tick(t)
        for tx in out.acoustic:  # the follower's pings, answered at range d
            (ping,) = listen.decode(tx.build(tx.t_send))
            assert isinstance(ping, RangePing)
            t_rx = tx.t_send + turn + 2.0 * d / 1500.0
            due.append((t_rx + 0.3, t_rx, codecs[ping.target].encode(
                RangeReply(ping.target, 1, ping.seq, psi))))
        c0 = time.process_time()
        est = core.estimates(t) if follower else None
        feed.publish(nav, out, est)
        if k % 10 == 0:
            gcs.heartbeat(feed.state())
        cpu += time.process_time() - c0
    frames = gcs.stats.frames_out
    if follower:  # the estimate is there: the follower's GLOBAL_POSITION_INT went out
        assert feed.status(nav, out, core.estimates(t)).position is not None
    gcs.close()
    sink.close()
    return cpu / seconds, frames


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=600.0, help="vehicle seconds per row")
    a = ap.parse_args()
    print(f"# machine: {platform.machine()}, {os.cpu_count()} cores, Python "
          f"{platform.python_version()}; {a.seconds:g} vehicle s per row, 10 Hz frames")
    print("| daemon   | rates               | frames/s | CPU per vehicle s | share of a core |")
    print("|----------|---------------------|----------|-------------------|-----------------|")
    for name in VEHICLES:
        for label, rates in (("default [gcs.rates]", None), ("full rate (10 Hz)", FULL)):
            frac, frames = measure(name, a.seconds, rates)
            print(f"| {name:8} | {label:19} | {frames / a.seconds:8.1f} | "
                  f"{frac * 1e3:12.3f} ms | {100 * frac:14.3f} % |")


if __name__ == "__main__":
    main()
