"""Deterministic in-process simulator: every onboard core of a mission on simulated time.

All three role cores (the same classes the daemon runs) are stepped in one loop with the
world; every acoustic message crosses the channel model as a real MAVLink frame. Same
mission and seed give the same run, bit for bit. The follower's mode transitions are kept
(:attr:`RunResult.modes`, written to ``modes.csv``).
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
from sitl.results.scoring import (
    RANGE_COLUMNS,
    RunResult,
    as_table,
    fill_true_ranges,
    mark_outliers,
    score,
)
from sitl.world import FOLLOWER, LEADERS, TRUTH_COLUMNS, World, start_poses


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
        self.follower = Follower(lm.follower, m.vehicle, self.centre)
        self.leaders = {
            i: Leader(lm.leader, i, self.centre, lat, m.formation.speed,
                      tuple(j for j in LEADERS if j != i), m.vehicle)
            for i, lat in zip(LEADERS, lm.leader_offsets(), strict=True)
        }
        self.cores = {FOLLOWER: self.follower, **self.leaders}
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
        truth, est, ranges, headings = [], [], [], []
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
                    w.send_radio(msg, tuple(j for j in LEADERS if j != i))
            self._transmit_due(t, period)
            truth.append(w.truth_row())
            e = self.follower.estimates(t)
            est.append((t, *(e[c] for c in ESTIMATE_COLUMNS[1:])))
            for ev in self.follower.drain_events():
                mm = ev.measurement
                ranges.append((ev.t, mm.t_mid, mm.leader, mm.range, math.nan, math.nan, ev.accepted,
                               mm.heading, math.nan))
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
            truth=as_table(truth, TRUTH_COLUMNS),
            estimates=as_table(est, ESTIMATE_COLUMNS),
            ranges=as_table(ranges, RANGE_COLUMNS),
            headings=headings,
            modes=modes,
        )
        fill_true_ranges(res.ranges, res.truth, m.transducers)
        mark_outliers(res.ranges, w.channel.outlier_legs, self.lm.follower.ranging.reply_timeout)
        res.metrics = self._metrics(res, wall)
        return res

    def _metrics(self, res: RunResult, wall: float) -> dict:
        st = self.follower.ranging.stats
        return score(
            res, self.lm, wall,
            ranges_requested=st.requested,
            ranges_timeout=st.timeouts,
            replies_stale=st.stale,
            frames_dropped=sum(_dropped(c.codec.stats) for c in self.cores.values()),
            late_transmissions=self.late_transmissions,
            radio_sent=self.world.radio_sent,
            radio_lost=self.world.radio_lost,
        )


def simulate_mission(
    path: str, seed: int | None = None, overrides: dict | None = None
) -> SimulationResult:
    """Load ``path`` (with ``overrides`` merged into its TOML tables) and run it."""
    from sitl.mission import load_mission

    return Simulation(load_mission(path, seed=seed, overrides=overrides)).run()
