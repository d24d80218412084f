"""Deterministic in-process simulator: every onboard core of a mission on simulated time.

All three role cores (the same classes the daemon runs) are stepped in one loop with the
world; every acoustic message crosses the channel model as a real MAVLink frame. Same
mission and seed give the same run, bit for bit. The follower's mode transitions are kept
(:attr:`RunResult.modes`, written to ``modes.csv``).

A fleet (``[fleet]``): one follower core per follower of the plan, the leaders
``plan.leader_ids``. Its estimates and range log get a ``follower`` column in front
(:data:`sitl.results.fleet.FOLLOWER_COLUMN`; one follower: none, the files of before);
``headings`` are the first follower's (the leaders' piggybacked headings, which every
follower hears alike).
"""

from __future__ import annotations

import dataclasses
import heapq
import math
import time
from collections.abc import Callable
from dataclasses import dataclass

from medusa_onboard.common.config import ConfigError
from medusa_onboard.guidance.paths import path_from_config
from medusa_onboard.roles.core_io import Transmission
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.follower_telemetry import ESTIMATE_COLUMNS
from medusa_onboard.roles.leader import Leader
from medusa_onboard.roles.modes import Transition
from sitl.faults import RUN_ONLY
from sitl.mission import LoadedMission
from sitl.results.fleet_scores import fleet_tables, score_fleet, score_one
from sitl.results.scoring import (
    RANGE_COLUMNS,
    RunResult,
    as_table,
    fill_true_ranges,
    mark_outliers,
)
from sitl.world import World, start_poses, truth_columns


def _dropped(stats) -> int:
    d = stats.as_dict()
    return sum(v for k, v in d.items() if k not in ("packets", "frames_ok", "garbage_bytes"))


@dataclass
class SimulationResult(RunResult):
    """A run of the in-process shell (:class:`RunResult`; its ``modes`` are the
    follower's, the first the initial mode at the first tick)."""


def mode_row(sysid: int, tr: Transition) -> tuple[float, int, str, str]:
    """One row of ``modes.csv`` for a transition of vehicle ``sysid``."""
    return (tr.t, sysid, tr.new.value, tr.reason)


class Simulation:
    """One mission run. ``run()`` returns the logs and metrics."""

    def __init__(self, lm: LoadedMission) -> None:
        self.lm = lm
        m = lm.mission
        run_only = sorted({f.kind for f in m.faults if f.kind in RUN_ONLY})
        if run_only:
            raise ConfigError(lm.file, "faults", f"{', '.join(run_only)} need processes: "
                              "only `medusa-sitl run` injects them")
        self.centre = path_from_config(m.path)
        self.world = World(m, start_poses(lm, self.centre), self.centre)
        plan = lm.plan
        self.followers = {i: Follower(plan.followers[i], m.vehicle, self.centre)
                          for i in plan.follower_ids}
        self.follower = self.followers[plan.follower_ids[0]]
        self.leader_ids = plan.leader_ids
        self.leaders = {
            i: Leader(lm.leader, i, self.centre, plan.leader_offset(i), m.formation.speed,
                      tuple(j for j in self.leader_ids if j != i), m.vehicle)
            for i in self.leader_ids
        }
        self.cores = {**self.followers, **self.leaders}
        self._tx: list[tuple[float, int, int, Transmission]] = []  # (t_send, src, n, tx)
        self._tx_n = 0
        self.late_transmissions = 0

    def _schedule(self, src: int, txs: list[Transmission]) -> None:
        """Queue ``src``'s transmissions; their times are on its clock (world time plus
        its ``clock_jump`` offset), the queue is on world time."""
        off = self.world.clock_offset(src)
        for tx in txs:
            self._tx_n += 1
            # (t_send, src) order: the order the world process puts frames on the channel
            heapq.heappush(self._tx, (tx.t_send - off, src, self._tx_n, tx))

    def _transmit_due(self, t: float, period: float) -> None:
        """Put on the channel every transmission that must start before the next frame.

        Its payload is built now (the freshest state a lockstep vehicle has before then) and
        it starts at its exact time: the simulated modem does timed transmissions. One that
        should have started already (turnaround shorter than the pipeline) starts now and
        is counted as late.
        """
        while self._tx and self._tx[0][0] < t + period - 1e-9:
            t_send, src, _, tx = heapq.heappop(self._tx)
            if t_send < t - 1e-9:
                self.late_transmissions += 1
                t_send = t
            frame = tx.build(t_send + self.world.clock_offset(src))
            self.world.transmit_acoustic(t_send, src, frame)

    def run(self, progress: Callable[[float], None] | None = None) -> SimulationResult:
        """Step the mission frame by frame (one frame = one sensor/control period).

        The order inside a frame is the lockstep order of the multi-process SITL, so both
        shells see the same events at the same times: acoustic deliveries and radio
        messages due by ``t`` reach the cores, then sensors and a control tick per vehicle,
        then every transmission that must start before the next frame is built now and
        put on the channel at its exact start time, then the physics runs to ``t + T``.
        """
        m = self.lm.mission
        w = self.world
        period = 1.0 / m.sensors.rate
        n_frame = round(period / m.dt)
        n_frames = round(m.duration / period)
        truth, headings = [], []
        est: dict[int, list[tuple]] = {i: [] for i in self.followers}
        ranges: dict[int, list[tuple]] = {i: [] for i in self.followers}
        modes: list[tuple[float, int, str, str]] = []
        wall0 = time.perf_counter()
        for k in range(n_frames + 1):
            t = k * period
            clock = {i: w.clock_offset(i) for i in self.cores}  # each vehicle's own clock
            for dlv in w.channel.poll(t):
                off = clock[dlv.dst]
                self._schedule(dlv.dst, self.cores[dlv.dst].on_packet(
                    t + off, dlv.t_rx_start + off, dlv.frame))
            for dst, msg in w.poll_radio():
                self.leaders[dst].on_radio(msg)
            for i, core in self.cores.items():
                nav = w.sense(i)
                if clock[i]:
                    nav = dataclasses.replace(nav, t=nav.t + clock[i])
                core.on_sensors(nav)
                out = core.tick(t + clock[i])
                w.cmds[i] = (out.cmd_port, out.cmd_stbd, out.cmd_vert)
                self._schedule(i, out.acoustic)
                for msg in out.radio:
                    w.send_radio(msg, tuple(j for j in self.leader_ids if j != i))
            self._transmit_due(t, period)
            truth.append(w.truth_row())
            for i, f in self.followers.items():
                e = f.estimates(t)
                est[i].append((t, *(e[c] for c in ESTIMATE_COLUMNS[1:])))
                for ev in f.drain_events():
                    mm = ev.measurement
                    ranges[i].append((ev.t, mm.t_mid, mm.leader, mm.range, math.nan, math.nan,
                                      ev.accepted, mm.heading, math.nan))
                    if f is self.follower:
                        headings.append((ev.t, mm.leader, mm.heading))
            for i, core in self.cores.items():
                modes.extend(mode_row(i, tr) for tr in core.drain_transitions())
            if progress is not None and k % 100 == 0:
                progress(t)
            if w.leaders_finished():
                break
            w.step(n_frame)
        wall = time.perf_counter() - wall0
        res = SimulationResult(
            truth=as_table(truth, truth_columns(w.followers, w.leaders)),
            estimates=as_table([], ESTIMATE_COLUMNS), ranges=as_table([], RANGE_COLUMNS),
            headings=headings, modes=modes,
        )
        per = {}
        for i in self.followers:
            per[i] = RunResult(res.truth, as_table(est[i], ESTIMATE_COLUMNS),
                               as_table(ranges[i], RANGE_COLUMNS), headings)
            ids = (i, self.leader_ids)
            fill_true_ranges(per[i].ranges, res.truth, m.transducers, ids)
            mark_outliers(per[i].ranges, w.channel.outlier_legs,
                          self.lm.plan.followers[i].ranging.reply_timeout, ids)
        if len(per) == 1:
            res.estimates, res.ranges = per[i].estimates, per[i].ranges
            res.metrics = score_one(res.truth, i, per[i], self.lm, wall, **self._counters(i),
                                    **self._shared())
        else:  # each follower on its slot, the closest approaches (sitl.results.fleet_scores)
            res.estimates, res.ranges = fleet_tables(per)
            res.metrics = score_fleet(res.truth, per, self.lm, wall,
                                      {i: self._counters(i) for i in per}, self._shared())
        return res

    def _counters(self, i: int) -> dict[str, int]:
        """Follower ``i``'s ranging counters."""
        st = self.followers[i].ranging.stats
        return {"ranges_requested": st.requested, "ranges_timeout": st.timeouts,
                "replies_stale": st.stale}

    def _shared(self) -> dict[str, int]:
        """The counters of the whole run: frames dropped by any core, late transmissions,
        the radio."""
        return {"frames_dropped": sum(_dropped(c.codec.stats) for c in self.cores.values()),
                "late_transmissions": self.late_transmissions,
                "radio_sent": self.world.radio_sent, "radio_lost": self.world.radio_lost}


def simulate_mission(
    path: str, seed: int | None = None, overrides: dict | None = None
) -> SimulationResult:
    """Load ``path`` (with ``overrides`` merged into its TOML tables) and run it."""
    from sitl.mission import load_mission

    return Simulation(load_mission(path, seed=seed, overrides=overrides)).run()
