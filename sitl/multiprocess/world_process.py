"""The world process of a multi-process SITL run: it owns simulated time.

    python -m sitl.multiprocess.world_process MISSION.toml --out DIR [--seed N] [--port-base B]
        [--speed X] [--answer-timeout S] [--startup-timeout S]

It runs the same :class:`sitl.world.World` as the in-process simulator (MEDUSA physics of
every vehicle, sensors with their ground-truth twins, the acoustic channel, the surface
radio relay) and talks to a ``medusa-onboard`` daemon per vehicle of the mission (its
followers and leaders, :mod:`sitl.multiprocess.vehicles`) over UDP on loopback:

- HIL link per vehicle (``sitl.multiprocess.hil_world``): HIL_GPS + HIL_SENSOR stamped
  with the vehicle's clock (simulated time, plus a ``clock_jump`` offset) out,
  HIL_ACTUATOR_CONTROLS back; time advances only when every vehicle that is up answered
  (lockstep, PX4/ArduPilot style);
- acoustic link server (``sitl.multiprocess.acoustic_link``) at ``B + 2`` for the simulated
  modems (times on each vehicle's clock: a ``clock_jump`` is added to the deliveries and
  taken off the transmissions);
- surface radio relay at ``B + 3``: MEDUSA_COORDINATION frames from a leader are queued
  with the mission's radio latency and loss and forwarded to the other leader's radio port.

Frame order (identical to ``sitl.simulate``): acoustic deliveries and radio messages due by
``t`` go out first, then every vehicle's sensors at ``t``; the world waits for every answer;
then it takes the acoustic transmissions the daemons handed over (sorted by start time and
sender) and their radio messages, logs ground truth, and steps the physics to ``t + T``.
``--speed X`` paces frames to X times the wall clock (1 = real time; after a wait of more
than a second, a fault or a restart, pacing starts again from there instead of racing to
catch up); by default frames go as fast as the daemons answer.

Process faults (``kill``, ``stall``, ``world_freeze`` of ``[[faults]]``, :mod:`sitl.faults`):
the world drives their schedule in simulated time (:mod:`sitl.multiprocess.fault_plan`) and
asks the orchestrator to act on the processes (:mod:`sitl.multiprocess.protocol`, lines on
stdout, ``ok`` on stdin). A killed vehicle is down: no sensors, no waiting, zero thrust (it
drifts; the world keeps stepping it, deliveries to it are lost). At a restart the world
waits up to the startup timeout for the new daemon's first answer, re-sending its sensors.
A ``stall`` is the orchestrator's SIGSTOP; the world just waits, up to the answer timeout.
A ``world_freeze`` stops this loop, and its output, for its wall seconds.

Output: ``ready`` when the sockets are bound, ``t <seconds>`` every 10 s of simulated time
and an ``alive`` heartbeat at least every 0.25 s of wall time, also while waiting (the
orchestrator's watchdog); ``truth.csv`` is appended as the run goes (whole rows, flushed at
least twice a second: a reader accepts the file of a killed world); ``world.json`` (counters,
pings sent by each follower, the channel's record of multipath outliers for scoring, the
faults applied with their simulated and wall times, the exit status) when the world stops,
also on SIGTERM.
``[sitl]`` of the mission gives the answer and startup timeouts (the flags override it).
Exit codes: 0 finished, 2 bad config, 5 a file of the run folder could not be written
(disk full: the one line names it), 4 a vehicle stopped answering or did not start again
(named on stdout: ``stalled`` / ``nostart``), 130 SIGINT, 143 SIGTERM.
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import math
import signal
import socket
import sys
import time
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from medusa_onboard.common.config import ConfigError
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.run_token import run_token
from medusa_onboard.links.sim_ports import sim_ports
from medusa_onboard.links.vehicle.base import MavParser
from medusa_onboard.roles.core_io import NavSample
from sitl.emulator import air, wire
from sitl.mission import load_mission
from sitl.multiprocess import protocol
from sitl.multiprocess.acoustic_link import AcousticLinkServer
from sitl.multiprocess.fault_plan import Action, FaultPlan
from sitl.multiprocess.hil_world import ActuatorAnswer, HilWorldLink
from sitl.multiprocess.orchestrator_link import OrchestratorLink
from sitl.multiprocess.protocol import ALIVE_PERIOD
from sitl.multiprocess.tables import CsvAppender
from sitl.multiprocess.vehicles import follower_ids, leader_ids, truth_columns, vehicle_ids
from sitl.results.outputs import EXIT_OUTPUT, OutputError, write_text
from sitl.world import World, start_poses

EXIT_OK, EXIT_CONFIG, EXIT_VEHICLE = 0, 2, 4
REANCHOR_AFTER = 1.0  # [s, wall] paced runs this far behind start pacing again from now


class Terminated(Exception):
    """SIGTERM arrived (raised by the handler, so the files are written on the way out)."""


class RadioRelay:
    """The surface radio as the world sees it: frames in from the leaders, out later."""

    def __init__(self, base: int, leaders: tuple[int, ...]) -> None:
        self.base = base
        self.leaders = leaders
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sock.bind(("127.0.0.1", sim_ports(base, leaders[0]).radio_relay))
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
                  and m.get_srcSystem() in self.leaders]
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


class VehicleGone(Exception):
    """The orchestrator reported the vehicle being waited for dead (restart_on_death)."""


class WorldRun:
    """One run of the world process (see the module docstring); :meth:`run` is the loop."""

    def __init__(self, args: argparse.Namespace) -> None:
        self.args = args
        self.lm = lm = load_mission(args.mission, seed=args.seed)
        m = self.m = lm.mission
        self.answer_timeout = args.answer_timeout or m.sitl.answer_timeout
        self.startup_timeout = args.startup_timeout or m.sitl.startup_timeout
        self.out = Path(args.out)
        self.out.mkdir(parents=True, exist_ok=True)
        centre = lm.plan.centre_path()
        self.world = World(m, start_poses(lm, centre), centre)
        self.ids = ids = vehicle_ids(lm)  # the followers, then the leaders
        self.followers, self.leaders = frozenset(follower_ids(lm)), leader_ids(lm)
        base = args.port_base
        token = run_token()  # medusa-sitl run's: only its daemons are taken
        self.hil = {i: HilWorldLink.for_vehicle(i, base, token=token) for i in ids}
        self.acoustic = AcousticLinkServer(self.world.channel,
                                           sim_ports(base, ids[0]).acoustic_world,
                                           token=token)
        self.radio = RadioRelay(base, self.leaders)
        # [sitl] modem = "evologics": every vehicle's modem is an emulator, a lockstep
        # participant (sitl.emulator.wire); none with simulated modems
        self.emulated = set(ids) if m.sitl.modem == "evologics" else set()
        self.phase_seq = 0
        self.ctl = OrchestratorLink()
        self.plan = FaultPlan(m.faults)
        self.truth = CsvAppender(self.out / "truth.csv", truth_columns(lm))
        self.period = 1.0 / m.sensors.rate
        self.starting: dict[int, float] = {i: math.nan for i in ids}  # first answer due
        self.answered_at: dict[int, list[float]] = {i: [] for i in ids}  # wall [s]
        self.applied: list[dict[str, Any]] = []  # faults and deaths, as world.json keeps them
        self.t = 0.0
        self.t_last = math.nan  # simulated time of the last truth row [s]
        self.pings = self.late = self.lost_down = 0
        self.pings_by = dict.fromkeys(follower_ids(lm), 0)  # each follower's pings sent
        self.status = EXIT_OK
        self.stopped = ""
        self.wall0 = time.perf_counter()

    # ------------------------------------------------------------------ the loop
    def run(self) -> int:
        m, w = self.m, self.world
        n_frame = round(self.period / m.dt)
        n_frames = round(m.duration / self.period)
        gc.collect()
        gc.freeze()  # the long-lived setup stays out of full collections (no stalls in frames)
        self.ctl.say("ready")
        pace0 = time.perf_counter()
        try:
            if not self._emulators_joined():
                return self.status
            for k in range(n_frames + 1):
                t = self.t = k * self.period
                if self.args.speed > 0 and k > 0:
                    delay = pace0 + t / self.args.speed - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                    elif delay < -REANCHOR_AFTER:
                        pace0 = time.perf_counter() - t / self.args.speed
                for action in self.plan.due(t):
                    self._apply(action)
                self._orchestrator_news()
                if not self._frame(t):
                    return self.status
                if k == 0:  # every daemon is up: pacing starts now
                    pace0 = time.perf_counter()
                self.truth.append(w.truth_row())
                self.t_last = t
                self.ctl.alive(t)
                if k % 100 == 0:
                    self.ctl.say(protocol.progress(t))
                if w.leaders_finished():
                    break
                w.step(n_frame)
        except Terminated:
            self.status, self.stopped = 143, "SIGTERM"
            return self.status
        except KeyboardInterrupt:
            self.status, self.stopped = 130, "SIGINT"
            return self.status
        finally:
            self._finish()
        self.ctl.say(protocol.done(self.t_last))
        return EXIT_OK

    def _frame(self, t: float) -> bool:
        """Deliveries, sensors, answers and transmissions of the frame at ``t`` [s]; False
        when a vehicle did not answer (the world stops, ``status`` 4)."""
        w = self.world
        clock = {i: w.clock_offset(i) for i in self.ids}  # each vehicle's own clock
        for d in w.channel.poll(t):
            if d.dst in self.plan.down:
                self.lost_down += 1  # a dead modem hears nothing
            else:
                self.acoustic.deliver(d, clock[d.dst])
        if not self._phase(wire.TICK, t):
            return False
        for dst, frame in w.poll_radio():
            self.radio.forward(dst, frame)
        navs = {i: w.sense(i) for i in self.ids}  # every vehicle: the same noise draws
        up = [i for i in self.ids if i not in self.plan.down]
        stamps = {i: self._send(i, navs[i], clock[i]) for i in up}
        for i in up:
            try:
                ans = self._answer(i, navs[i], clock[i], stamps[i])
            except VehicleGone:
                continue
            if ans is None:
                return False
            w.cmds[i] = (ans.port, ans.stbd, ans.vert)
            self.answered_at[i].append(time.perf_counter())
        for i in self.plan.down:
            w.cmds[i] = (0.0, 0.0, 0.0)  # a dead computer commands nothing: the vehicle drifts
        if not self._phase(wire.COLLECT, t):
            return False
        for sysid, t_send, frame in self.acoustic.submissions():
            header = 0
            if self.acoustic.is_emulator(sysid):  # world time, its own frames
                header = air.HEADER.size
                own = air.decode(frame)
                if own is None:
                    self.acoustic.stats.malformed += 1
                    continue
                ping = own.kind != air.ACK
            else:
                t_send -= clock[sysid]  # its clock -> world time
                ping = True
            if t_send < t - 1e-9:
                self.late += 1
                t_send = t
            if sysid in self.followers and ping:
                self.pings += 1
                self.pings_by[sysid] += 1
            w.transmit_acoustic(t_send, sysid, frame, header=header)
        for src, frame in self.radio.received():
            w.send_radio(frame, tuple(j for j in self.leaders if j != src))
        return True

    # ------------------------------------------------------------------ emulated modems
    def _emulators_joined(self) -> bool:
        """Before the first frame: every emulated modem said hello (else the world stops,
        naming them, status 4)."""
        if not self.emulated:
            return True
        missing = self.acoustic.wait_emulators(self.emulated, self.startup_timeout,
                                               idle=lambda: self.ctl.alive(self.t))
        if missing:
            self._stop(protocol.progress(self.t), f"modem emulator(s) of vehicle(s) "
                       f"{sorted(missing)} did not join within {self.startup_timeout:g} s")
            return False
        return True

    def _phase(self, which: bytes, t: float) -> bool:
        """TICK or COLLECT of the frame at ``t`` to the emulated modems, waiting for every
        ack (the answer timeout); False (status 4, named) if one did not ack."""
        if not self.emulated:
            return True
        self.phase_seq += 1
        missing = self.acoustic.phase(which, self.phase_seq, t, t + self.period, self.emulated,
                                      self.answer_timeout, idle=lambda: self.ctl.alive(t))
        if missing:
            self._stop(protocol.progress(t), f"modem emulator(s) of vehicle(s) "
                       f"{sorted(missing)} did not ack {which.decode()} at t = {t:.1f} s "
                       f"within {self.answer_timeout:g} s")
            return False
        return True

    # ------------------------------------------------------------------ vehicles
    def _send(self, i: int, nav: NavSample, offset: float) -> int:
        v = self.world.vehicles[i]
        if i in self.followers:  # a follower's GNSS is ground truth for the log, never navigation
            x, y = v.x, v.y
        else:
            x, y = nav.x, nav.y
        return self.hil[i].send_sensors(nav.t + offset, nav.heading, nav.yaw_rate, nav.surge,
                                        x=x, y=y, vn=v.v_north, ve=v.v_east, depth=nav.depth)

    def _answer(self, i: int, nav: NavSample, offset: float, stamp: int
                ) -> ActuatorAnswer | None:
        """Vehicle ``i``'s answer to ``stamp``, or None after telling the orchestrator why
        there is none. A vehicle starting (at the first frame, after a restart) gets up to
        the startup timeout and its sensors again every :data:`ALIVE_PERIOD`."""
        t = self.t
        if i not in self.starting:
            ans, waited = self._wait(i, stamp, self.answer_timeout)
            if ans is None:
                self._stop(protocol.stalled(i, waited, t), f"vehicle {i} did not answer for "
                           f"{waited:.1f} s at t = {t:.1f} s")
            return ans
        restarted = self.starting[i]
        ans, waited = self._wait(i, stamp, self.startup_timeout,
                                 resend=lambda: self._send(i, nav, offset))
        if ans is None:
            self._stop(protocol.nostart(i, waited, t), f"vehicle {i} did not start within "
                       f"{waited:.1f} s at t = {t:.1f} s")
            return None
        del self.starting[i]
        if not math.isnan(restarted):
            wall = time.monotonic() - restarted
            self.ctl.say(protocol.up(i, wall, t))
            self._record("up", i, wall_after_restart=round(wall, 3))
        return ans

    def _wait(self, i: int, stamp: int, timeout: float, resend=None
              ) -> tuple[ActuatorAnswer | None, float]:
        """(answer, wall seconds waited): the answer None after ``timeout`` [s, wall].
        Heartbeats and the orchestrator's news meanwhile; VehicleGone if ``i`` died."""
        t0 = time.monotonic()
        while True:
            remaining = t0 + timeout - time.monotonic()
            if remaining <= 0:
                return None, time.monotonic() - t0
            ans = self.hil[i].wait_actuators(stamp, min(ALIVE_PERIOD, remaining))
            if ans is not None:
                return ans, time.monotonic() - t0
            self.ctl.alive(self.t)
            self.truth.flush_due()
            self._orchestrator_news()
            if i in self.plan.down:
                raise VehicleGone
            if resend is not None:
                resend()

    def _stop(self, line: str, why: str) -> None:
        self.ctl.say(line)
        print(why, file=sys.stderr, flush=True)
        self.status, self.stopped = EXIT_VEHICLE, why

    # ------------------------------------------------------------------ faults
    def _apply(self, a: Action) -> None:
        """Carry out a fault action due now (the plan has already marked who is down)."""
        t, w = self.t, self.world
        if a.kind == "kill":
            acked = self.ctl.request(protocol.fault("kill", t, a.sysid), t)
            w.cmds[a.sysid] = (0.0, 0.0, 0.0)  # type: ignore[index]
            self.starting.pop(a.sysid, None)  # type: ignore[arg-type]
        elif a.kind == "restart":
            acked = self.ctl.request(protocol.fault("restart", t, a.sysid), t)
            self.starting[a.sysid] = time.monotonic()  # type: ignore[index]
        elif a.kind == "stall":
            acked = self.ctl.request(protocol.fault("stall", t, a.sysid, a.wall), t)
        else:  # world_freeze: silence, as a hung process would be
            self.ctl.say(protocol.fault("world_freeze", t, None, a.wall))
            self._record("world_freeze", None, wall_seconds=a.wall)
            self.truth.flush()
            end = time.monotonic() + a.wall
            while time.monotonic() < end:
                time.sleep(min(1.0, end - time.monotonic()))
            return
        self._record(a.kind, a.sysid, acknowledged=acked,
                     **({"wall_seconds": a.wall} if a.kind == "stall" else {}))

    def _orchestrator_news(self) -> None:
        """Deaths the orchestrator reports (it restarts those daemons, restart_on_death)."""
        for m in self.ctl.poll():
            if m.word == "died" and m.sysid in self.ids and m.sysid not in self.plan.down:
                self.plan.died(m.sysid, self.t, self.m.sitl.restart_delay)
                self.world.cmds[m.sysid] = (0.0, 0.0, 0.0)
                self.starting.pop(m.sysid, None)
                self._record("died", m.sysid, exit_code=None if math.isnan(m.wall)
                             else int(m.wall),
                             restart_at=self.t + self.m.sitl.restart_delay)

    def _record(self, what: str, sysid: int | None, **extra: Any) -> None:
        self.applied.append({"what": what, "sysid": sysid, "t": round(self.t, 3),
                             "wall": round(time.perf_counter() - self.wall0, 3), **extra})

    # ------------------------------------------------------------------ the end
    def _finish(self) -> None:
        """Close the truth log and the sockets, write world.json (every way out; a SIGTERM
        now is ignored: the files are being written)."""
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        self.truth.close()
        w = self.world
        info = {
            "sim_seconds": 0.0 if math.isnan(self.t_last) else self.t_last,
            "wall_seconds": time.perf_counter() - self.wall0,
            "pings_sent": self.pings,
            "pings_sent_by_follower": self.pings_by,
            "late_transmissions": self.late,
            "deliveries_to_down_vehicles": self.lost_down,
            "channel": w.channel.stats.as_dict(),
            "outlier_legs": [asdict(leg) for leg in w.channel.outlier_legs],
            "acoustic_link": self.acoustic.stats.as_dict(),
            "radio_sent": w.radio_sent,
            "radio_lost": w.radio_lost,
            "radio_malformed": self.radio.malformed,
            "hil": {i: self.hil[i].report() for i in self.ids},
            "answer_period": {i: _period_stats(self.answered_at[i], self.period)
                              for i in self.ids},
            "faults": self.applied,
            "down_at_end": sorted(self.plan.down),
            "status": self.status,
            "stopped": self.stopped,
        }
        write_text(self.out / "world.json", json.dumps(info, indent=2, default=str) + "\n")
        for link in self.hil.values():
            link.close()
        self.acoustic.close()
        self.radio.close()


def _period_stats(times: list[float], period: float) -> dict[str, float]:
    """Wall-clock period between a vehicle's answers, against the frame period [ms]."""
    if len(times) < 3:
        return {}
    dev = np.abs(np.diff(np.asarray(times[1:])) - period) * 1e3  # from frame 1: after start-up
    return {"frames": len(times), "jitter_p50_ms": float(np.percentile(dev, 50)),
            "jitter_p99_ms": float(np.percentile(dev, 99)), "jitter_max_ms": float(dev.max())}


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m sitl.multiprocess.world_process",
                                description=__doc__.split("\n")[0])
    p.add_argument("mission")
    p.add_argument("--out", required=True)
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--port-base", type=int, default=14600)
    p.add_argument("--speed", type=float, default=0.0,
                   help="pace to this many times real time (0 = lockstep, as fast as possible)")
    p.add_argument("--answer-timeout", type=float, default=None,
                   help="wall seconds to wait for a vehicle's answer before giving up "
                   "(default: the mission's [sitl] answer_timeout)")
    p.add_argument("--startup-timeout", type=float, default=None,
                   help="wall seconds to wait for a (re)started daemon's first answer "
                   "(default: the mission's [sitl] startup_timeout)")
    return p


def _terminate(signum: int, frame: object) -> None:
    signal.signal(signal.SIGTERM, signal.SIG_IGN)  # once: the files are being written
    raise Terminated


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    signal.signal(signal.SIGTERM, _terminate)
    try:
        return WorldRun(args).run()
    except ConfigError as e:
        print(f"world: configuration error: {e}", file=sys.stderr)
        return EXIT_CONFIG
    except Terminated:  # before the loop
        return 143
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # the orchestrator is gone: nobody reads us any more
        return 1
    except (OutputError, OSError) as e:  # a full disk, a read-only folder
        return _cannot_write(e, args.out)


def _cannot_write(e: OutputError | OSError, out: str) -> int:
    """Say which file could not be written first (``e`` may have replaced the first error
    while world.json was written on the way out: its ``__context__``), on the
    orchestrator's pipe (``error ...``) and in world.log (which may be unwritable too);
    the exit code for it."""
    while isinstance(e.__context__, OutputError | OSError) and not e.__suppress_context__:
        e = e.__context__
    if isinstance(e, OutputError):
        why = f"cannot write {e.path}: {e.reason}"
    else:
        why = f"cannot write {e.filename or out}: {e.strerror or e}"
    for say in (lambda: print(f"error {why}", flush=True),
                lambda: print(f"world: {why}", file=sys.stderr)):
        with contextlib.suppress(OSError):
            say()
    return EXIT_OUTPUT


if __name__ == "__main__":
    sys.exit(main())
