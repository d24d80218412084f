"""Deterministic in-process simulator: every onboard core of a mission on simulated time.

All three role cores (the same classes the daemon runs) are stepped in one loop with the
world; every acoustic message crosses the channel model as a real MAVLink frame. Same
mission and seed give the same run, bit for bit.
"""

from __future__ import annotations

import heapq
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from medusa_onboard.core_io import Transmission
from medusa_onboard.follower import ESTIMATE_COLUMNS, RANGE_LOG_COLUMNS, Follower
from medusa_onboard.leader import Leader
from medusa_onboard.paths import Path, path_from_config

from .metrics import compute_metrics
from .mission import LoadedMission
from .world import DEG, FOLLOWER, LEADERS, TRUTH_COLUMNS, Seeds, World

RANGE_COLUMNS = [*RANGE_LOG_COLUMNS[:4], "true_range", *RANGE_LOG_COLUMNS[4:]]
SQRT3_2 = math.sqrt(3.0) / 2.0


def start_poses(lm: LoadedMission, centre: Path) -> dict[int, tuple[float, float, float]]:
    """Initial (x, y, psi) of each vehicle: leaders abreast at the path start, the follower
    at its goal plus the mission's (and seeded random) offsets."""
    m = lm.mission
    d = m.formation.d
    n0, e0 = centre.point(0.0)
    h = centre.heading(0.0)
    ch, sh = math.cos(h), math.sin(h)
    poses = {}
    for i, lat in zip(LEADERS, lm.leader_offsets(), strict=True):
        poses[i] = (n0 - sh * lat, e0 + ch * lat, h)
    st = m.follower.start
    along = -SQRT3_2 * d + st.along
    lateral = st.lateral
    dpsi = st.heading_deg * DEG
    if st.random_offset_max > 0 or st.random_heading_max_deg > 0:
        rng = np.random.default_rng(Seeds.from_seed(m.seed).start)
        rad = st.random_offset_max * math.sqrt(rng.random())
        ang = 2 * math.pi * rng.random()
        along += rad * math.cos(ang)
        lateral += rad * math.sin(ang)
        dpsi += st.random_heading_max_deg * DEG * (2 * rng.random() - 1)
    poses[FOLLOWER] = (n0 + ch * along - sh * lateral, e0 + sh * along + ch * lateral, h + dpsi)
    return poses


@dataclass
class RunResult:
    truth: np.ndarray
    estimates: np.ndarray
    ranges: np.ndarray
    headings: list[tuple[float, int, float]]  # (t, leader, piggybacked heading [rad])
    metrics: dict = field(default_factory=dict)


def as_table(rows: list[tuple], columns: list[str]) -> np.ndarray:
    dtype = [(c, "f8") for c in columns]
    return np.array(rows, dtype=dtype) if rows else np.zeros(0, dtype=dtype)


def _dropped(stats) -> int:
    d = stats.as_dict()
    return sum(v for k, v in d.items() if k not in ("packets", "frames_ok", "garbage_bytes"))


def fill_true_ranges(ranges: np.ndarray, truth: np.ndarray) -> None:
    """True range at each measurement's midpoint time, interpolated from the truth log."""
    for leader in LEADERS:
        sel = ranges["leader"] == leader
        if not sel.any():
            continue
        tm = ranges["t_mid"][sel]
        dn = np.interp(tm, truth["t"], truth[f"x{leader}"] - truth["x1"])
        de = np.interp(tm, truth["t"], truth[f"y{leader}"] - truth["y1"])
        ranges["true_range"][sel] = np.hypot(dn, de)


class Simulation:
    """One mission run. ``run()`` returns the logs and metrics."""

    def __init__(self, lm: LoadedMission) -> None:
        self.lm = lm
        m = lm.mission
        self.centre = path_from_config(m.path)
        self.world = World(m, start_poses(lm, self.centre), self.centre)
        self.follower = Follower(lm.follower, m.vehicle)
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
        for tx in txs:
            self._tx_n += 1
            # (t_send, src) order: the order the world process puts frames on the channel
            heapq.heappush(self._tx, (tx.t_send, src, self._tx_n, tx))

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
            self.world.transmit_acoustic(t_send, src, tx.build(t_send))

    def run(self, progress: Callable[[float], None] | None = None) -> RunResult:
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
        wall0 = time.perf_counter()
        for k in range(n_frames + 1):
            t = k * period
            for dlv in w.channel.poll(t):
                self._schedule(dlv.dst, self.cores[dlv.dst].on_packet(t, dlv.t_rx_start, dlv.frame))
            for dst, msg in w.poll_radio():
                self.leaders[dst].on_radio(msg)
            for i, core in self.cores.items():
                core.on_sensors(w.sense(i))
                out = core.tick(t)
                w.cmds[i] = (out.cmd_port, out.cmd_stbd)
                self._schedule(i, out.acoustic)
                for msg in out.radio:
                    w.send_radio(msg, tuple(j for j in LEADERS if j != i))
            self._transmit_due(t, period)
            truth.append(w.truth_row())
            e = self.follower.estimates(t)
            est.append((t, *(e[c] for c in ESTIMATE_COLUMNS[1:])))
            for ev in self.follower.drain_events():
                mm = ev.measurement
                ranges.append((ev.t, mm.t_mid, mm.leader, mm.range, math.nan, ev.accepted,
                               mm.heading))
                headings.append((ev.t, mm.leader, mm.heading))
            if progress is not None and k % 100 == 0:
                progress(t)
            if w.leaders_finished():
                break
            for _ in range(n_frame):
                w.step()
        wall = time.perf_counter() - wall0
        res = RunResult(
            truth=as_table(truth, TRUTH_COLUMNS),
            estimates=as_table(est, ESTIMATE_COLUMNS),
            ranges=as_table(ranges, RANGE_COLUMNS),
            headings=headings,
        )
        fill_true_ranges(res.ranges, res.truth)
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


def score(res: RunResult, lm: LoadedMission, wall: float, **counters: float) -> dict:
    """The metrics of a run, the same for both shells: formation errors from ground truth,
    range statistics from the follower's range log, plus the shell's own ``counters``."""
    m = lm.mission
    out = compute_metrics(res.truth, m.formation.d, m.settle_time, m.criteria)
    r = res.ranges
    sim_s = float(res.truth["t"][-1])
    out.update(
        ranges_ok=len(r),
        outliers_rejected=int(np.sum(r["accepted"] == 0)),
        range_latency_mean=float(np.mean(r["t"] - r["t_mid"])) if len(r) else math.nan,
        range_error_rms=float(np.sqrt(np.mean((r["range"] - r["true_range"]) ** 2)))
        if len(r) else math.nan,
        sim_seconds=sim_s,
        wall_seconds=wall,
        real_time_factor=sim_s / wall if wall > 0 else math.inf,
        **counters,
    )
    return out


def simulate_mission(
    path: str, seed: int | None = None, overrides: dict | None = None
) -> RunResult:
    """Load ``path`` (with ``overrides`` merged into its TOML tables) and run it."""
    from .mission import load_mission

    return Simulation(load_mission(path, seed=seed, overrides=overrides)).run()
