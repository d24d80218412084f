"""The world process of a multi-process SITL run: it owns simulated time.

    python -m sitl.multiprocess.world_process MISSION.toml --out DIR [--seed N] [--port-base B]
        [--speed X] [--answer-timeout S]

It runs the same :class:`sitl.world.World` as the in-process simulator (MEDUSA physics of
every vehicle, sensors with their ground-truth twins, the acoustic channel, the surface
radio relay) and talks to the three ``medusa-onboard`` daemons over UDP on loopback:

- HIL link per vehicle (``sitl.multiprocess.hil_world``): HIL_GPS + HIL_SENSOR stamped
  with simulated time out, HIL_ACTUATOR_CONTROLS back; time advances only when every
  vehicle answered
  (lockstep, PX4/ArduPilot style);
- acoustic link server (``sitl.multiprocess.acoustic_link``) at ``B + 2`` for the simulated modems;
- surface radio relay at ``B + 3``: MEDUSA_COORDINATION frames from a leader are queued
  with the mission's radio latency and loss and forwarded to the other leader's radio port.

Frame order (identical to ``sitl.simulate``): acoustic deliveries and radio messages due by
``t`` go out first, then every vehicle's sensors at ``t``; the world waits for every answer;
then it takes the acoustic transmissions the daemons handed over (sorted by start time and
sender) and their radio messages, logs ground truth, and steps the physics to ``t + T``.
``--speed X`` paces frames to X times the wall clock (1 = real time); by default frames go
as fast as the daemons answer. Prints ``ready`` when its sockets are bound and
``t <seconds>`` lines as progress; writes ``truth.csv`` and ``world.json`` (counters, and
the channel's record of multipath outliers for scoring) into ``--out``.
Exit codes: 0 finished, 2 bad config, 4 a vehicle stopped answering.
"""

from __future__ import annotations

import argparse
import gc
import json
import socket
import sys
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from medusa_onboard.common.config import ConfigError
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.sim_ports import sim_ports
from medusa_onboard.links.vehicle.base import MavParser
from sitl.mission import load_mission
from sitl.multiprocess.acoustic_link import AcousticLinkServer
from sitl.multiprocess.hil_world import HilWorldLink
from sitl.results.outputs import write_csv
from sitl.results.scoring import as_table
from sitl.world import FOLLOWER, LEADERS, TRUTH_COLUMNS, VEHICLES, World, start_poses


class RadioRelay:
    """The surface radio as the world sees it: frames in from the leaders, out later."""

    def __init__(self, base: int) -> None:
        self.base = base
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sock.bind(("127.0.0.1", sim_ports(base, LEADERS[0]).radio_relay))
        self.parser = MavParser()
        self.malformed = 0

    def received(self) -> list[tuple[int, bytes]]:
        """(source sysid, raw frame) of every coordination frame waiting, by source."""
        out = []
        while True:
            try:
                data, _ = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                break
            msgs = self.parser.parse_packet(data)
            ok = [m for m in msgs if m.get_msgId() == mavlink.MAVLINK_MSG_ID_MEDUSA_COORDINATION
                  and m.get_srcSystem() in LEADERS]
            if not ok:
                self.malformed += 1
            out += [(m.get_srcSystem(), bytes(m.get_msgbuf())) for m in ok]
        return sorted(out, key=lambda p: p[0])

    def forward(self, dst: int, frame: bytes) -> None:
        try:
            self.sock.sendto(frame, ("127.0.0.1", sim_ports(self.base, dst).radio))
        except OSError:
            self.malformed += 1

    def close(self) -> None:
        self.sock.close()


def run_world(args: argparse.Namespace) -> int:
    lm = load_mission(args.mission, seed=args.seed)
    m = lm.mission
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    centre = lm.plan.centre_path()
    world = World(m, start_poses(lm, centre), centre)
    base = args.port_base
    hil = {i: HilWorldLink.for_vehicle(i, base) for i in VEHICLES}
    acoustic = AcousticLinkServer(world.channel, sim_ports(base, FOLLOWER).acoustic_world)
    radio = RadioRelay(base)
    gc.collect()
    gc.freeze()  # the long-lived setup stays out of full collections (no stalls in frames)
    print("ready", flush=True)
    period = 1.0 / m.sensors.rate
    n_frame = round(period / m.dt)
    n_frames = round(m.duration / period)
    truth = []
    answered_at: dict[int, list[float]] = {i: [] for i in VEHICLES}  # wall clock [s]
    pings = late = 0
    wall0 = pace0 = time.perf_counter()
    status = 0
    try:
        for k in range(n_frames + 1):
            t = k * period
            if args.speed > 0 and k > 0:
                delay = pace0 + t / args.speed - time.perf_counter()
                if delay > 0:
                    time.sleep(delay)
            for d in world.channel.poll(t):
                acoustic.deliver(d)
            for dst, frame in world.poll_radio():
                radio.forward(dst, frame)
            navs = {i: world.sense(i) for i in VEHICLES}
            stamps = {i: _send(hil[i], world, i, navs[i]) for i in VEHICLES}
            for i in VEHICLES:
                ans = _await(hil[i], world, i, navs[i], stamps[i], args, first=k == 0)
                if ans is None:
                    print(f"vehicle {i} stopped answering at t = {t:.1f} s", file=sys.stderr)
                    status = 4
                    return status
                world.cmds[i] = (ans.port, ans.stbd)
                answered_at[i].append(time.perf_counter())
            if k == 0:  # every daemon is up: pacing starts now
                pace0 = time.perf_counter()
            for sysid, t_send, frame in acoustic.submissions():
                if t_send < t - 1e-9:
                    late += 1
                    t_send = t
                pings += sysid == FOLLOWER
                world.transmit_acoustic(t_send, sysid, frame)
            for src, frame in radio.received():
                world.send_radio(frame, tuple(j for j in LEADERS if j != src))
            truth.append(world.truth_row())
            if k % 100 == 0:
                print(f"t {t:.1f}", flush=True)
            if world.leaders_finished():
                break
            for _ in range(n_frame):
                world.step()
    finally:
        wall = time.perf_counter() - wall0
        write_csv(out / "truth.csv", as_table(truth, TRUTH_COLUMNS))
        info = {
            "sim_seconds": truth[-1][0] if truth else 0.0,
            "wall_seconds": wall,
            "pings_sent": pings,
            "late_transmissions": late,
            "channel": world.channel.stats.as_dict(),
            "outlier_legs": [asdict(leg) for leg in world.channel.outlier_legs],
            "acoustic_link": acoustic.stats.as_dict(),
            "radio_sent": world.radio_sent,
            "radio_lost": world.radio_lost,
            "radio_malformed": radio.malformed,
            "hil": {i: hil[i].report() for i in VEHICLES},
            "answer_period": {i: _period_stats(answered_at[i], period) for i in VEHICLES},
            "status": status,
        }
        (out / "world.json").write_text(json.dumps(info, indent=2, default=str) + "\n")
        for link in hil.values():
            link.close()
        acoustic.close()
        radio.close()
    print(f"done {truth[-1][0]:.1f}", flush=True)
    return 0


def _period_stats(times: list[float], period: float) -> dict[str, float]:
    """Wall-clock period between a vehicle's answers, against the frame period [ms]."""
    if len(times) < 3:
        return {}
    dev = np.abs(np.diff(np.asarray(times[1:])) - period) * 1e3  # from frame 1: after start-up
    return {"frames": len(times), "jitter_p50_ms": float(np.percentile(dev, 50)),
            "jitter_p99_ms": float(np.percentile(dev, 99)), "jitter_max_ms": float(dev.max())}


def _send(link: HilWorldLink, world: World, i: int, nav) -> int:
    v = world.vehicles[i]
    if i == FOLLOWER:  # the follower's GNSS is ground truth for the log, never navigation
        x, y = v.x, v.y
    else:
        x, y = nav.x, nav.y
    return link.send_sensors(nav.t, nav.heading, nav.yaw_rate, nav.surge, x=x, y=y,
                             vn=v.v_north, ve=v.v_east)


def _await(link: HilWorldLink, world: World, i: int, nav, stamp: int,
           args: argparse.Namespace, first: bool):
    """The answer to ``stamp``; at start-up the frame is re-sent until the daemon is up."""
    if not first:
        return link.wait_actuators(stamp, args.answer_timeout)
    deadline = time.monotonic() + args.startup_timeout
    while time.monotonic() < deadline:
        ans = link.wait_actuators(stamp, 0.25)
        if ans is not None:
            return ans
        _send(link, world, i, nav)
    return None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sitl.multiprocess.world_process",
                                description=__doc__.split("\n")[0])
    p.add_argument("mission")
    p.add_argument("--out", required=True)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--port-base", type=int, default=14600)
    p.add_argument("--speed", type=float, default=0.0,
                   help="pace to this many times real time (0 = lockstep, as fast as possible)")
    p.add_argument("--answer-timeout", type=float, default=10.0,
                   help="wall seconds to wait for a vehicle's answer before giving up")
    p.add_argument("--startup-timeout", type=float, default=30.0)
    return p


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return run_world(args)
    except ConfigError as e:
        print(f"world: configuration error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())

