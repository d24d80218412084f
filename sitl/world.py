"""The simulated world shared by both SITL shells: vehicles, sensors, channel, radio, truth.

It owns simulated time and the only true positions. Sensors are the vehicles' view of
their own state with seeded noise; every sensor has a ground-truth twin in the truth log.
The mission's channel and sensor faults (:mod:`sitl.faults`) are applied here, so both
shells inject them identically: the channel loses what ``loss_burst`` and ``modem_silent``
say, ``heading_corrupt`` rewrites the heading byte of the target's range replies as they go
on the channel, and :meth:`World.clock_offset` is how far a vehicle's clock is ahead
(``clock_jump``, and a follower's ``[[fleet.followers]] clock_drift_ppm``).

Under water: the follower also has a depth (:class:`~sitl.physics.heave.HeaveDynamics`,
stepped with the vertical command, the third entry of :attr:`World.cmds`; a
``vertical_thruster`` fault scales its thrust) and a pressure-depth sensor
(:mod:`sitl.depth_sensor`); the leaders stay at the surface. The channel gets every
transducer's (x, y, z): z is the leaders' ``[transducers] leaders`` depth and the
follower's depth plus ``[transducers] follower`` (both 0 by default: a surface mission is
the 2-D world bit for bit).

A fleet (``[fleet]``, issue 19): the followers are the mission's ``fleet.followers`` ids
(:attr:`World.followers`, the fleet's order), the leaders ``ranging.leaders``
(:attr:`World.leaders`); each follower has its own heave and depth sensor (the first
draws exactly the numbers a one-follower world draws: :func:`follower_seeds`). The
depth-sensor and vertical-thruster faults hit their target follower, the first when they
name none (:meth:`sitl.faults.Faults.of_follower`).
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.common.config import ConfigError
from medusa_onboard.guidance.paths import Path
from medusa_onboard.roles.core_io import NavSample, RadioMessage
from sitl.depth_sensor import DepthSensor
from sitl.faults import Faults
from sitl.mission import LoadedMission, Mission
from sitl.physics.channel import AcousticChannel
from sitl.physics.dynamics import MedusaDynamics
from sitl.physics.heave import HeaveDynamics

DEG = math.pi / 180.0


class Noise:
    """Seeded standard-normal numbers drawn in chunks (cheap per sample)."""

    def __init__(self, rng: np.random.Generator, chunk: int = 8192) -> None:
        self._rng = rng
        self._chunk = chunk
        self._buf: list[float] = []

    def __call__(self) -> float:
        if not self._buf:
            self._buf = self._rng.standard_normal(self._chunk).tolist()
        return self._buf.pop()


@dataclass(frozen=True)
class Seeds:
    channel: int
    sensors: int
    start: int
    radio: int
    depth: int  # a fifth child: the first four are those of before it existed

    @classmethod
    def from_seed(cls, seed: int) -> Seeds:
        kids = np.random.SeedSequence(seed).spawn(5)
        return cls(*(int(k.generate_state(1)[0]) for k in kids))


def follower_seeds(seed: int, n: int) -> tuple[int, int]:
    """(depth sensor, start) seeds of the fleet's ``n``-th follower (0 first): the first
    has :class:`Seeds`' own (a one-follower mission draws what it drew before), follower
    ``n`` > 0 the two children of the mission seed's child ``4 + n`` (children 0..4 are
    :class:`Seeds`', which more children do not change)."""
    if n == 0:
        s = Seeds.from_seed(seed)
        return s.depth, s.start
    kid = np.random.SeedSequence(seed).spawn(5 + n)[4 + n]
    a, b = (int(k.generate_state(1)[0]) for k in kid.spawn(2))
    return a, b


class World:
    """Vehicles' physics, sensors, acoustic channel and surface radio on simulated time."""

    def __init__(
        self, mission: Mission, starts: dict[int, tuple[float, float, float]], centre: Path
    ) -> None:
        self.mission = mission
        self.centre = centre
        self.followers: tuple[int, ...] = tuple(f.id for f in mission.fleet.followers)
        self.leaders: tuple[int, ...] = tuple(mission.ranging.leaders)
        self._gamma = {i: 0.0 for i in self.leaders}
        seeds = Seeds.from_seed(mission.seed)
        self.vehicles = {
            i: MedusaDynamics(mission.vehicle, x, y, psi, dt=mission.dt)
            for i, (x, y, psi) in starts.items()
        }
        self.faults = Faults(mission.faults)
        self.heaves: dict[int, HeaveDynamics] = {}
        self.depth_sensors: dict[int, DepthSensor] = {}
        own: dict[int, Faults] = {}  # each follower's depth and vertical-thruster faults
        for n, entry in enumerate(mission.fleet.followers):
            z0 = (entry.start_depth if entry.start_depth is not None
                  else mission.follower.start_depth)
            self.heaves[entry.id] = HeaveDynamics(mission.vehicle, z=z0, dt=mission.dt)
            own[entry.id] = self.faults.of_follower(entry.id, first=n == 0)
            self.depth_sensors[entry.id] = DepthSensor(
                mission.sensors, own[entry.id],
                Noise(np.random.default_rng(follower_seeds(mission.seed, n)[0])))
        self._vertical_faults = {i: f for i, f in own.items() if f.of("vertical_thruster")}
        self._clock_faults = bool(self.faults.of("clock_jump"))
        self._drift = {f.id: f.clock_drift_ppm * 1e-6 for f in mission.fleet.followers
                       if f.clock_drift_ppm}  # [s/s], from the surface at t = 0
        self._tr_leaders = mission.transducers.leaders
        self._tr_follower = mission.transducers.follower
        self.channel = AcousticChannel(mission.channel, (*self.followers, *self.leaders),
                                       seed=seeds.channel, faults=self.faults)
        self._noise = Noise(np.random.default_rng(seeds.sensors))
        # sigma * DEG is the first product of sigma * DEG * noise: the same bits, kept
        self._heading_sigma = mission.sensors.heading_sigma_deg * DEG  # [rad]
        self._yaw_rate_sigma = mission.sensors.yaw_rate_sigma_deg * DEG  # [rad/s]
        self._radio_rng = np.random.default_rng(seeds.radio)
        self._radio: list[tuple[float, int, int, RadioMessage | bytes]] = []
        self._radio_n = 0
        self.cmds = {i: (0.0, 0.0, 0.0) for i in starts}  # (port, stbd, vertical) [%]
        self.step_index = 0
        self.radio_sent = 0
        self.radio_lost = 0

    @property
    def t(self) -> float:
        return self.step_index * self.mission.dt

    @property
    def heave(self) -> HeaveDynamics:
        """The first follower's heave (the follower of a one-follower mission)."""
        return self.heaves[self.followers[0]]

    @property
    def depth_sensor(self) -> DepthSensor:
        """The first follower's depth sensor."""
        return self.depth_sensors[self.followers[0]]

    def transducer_depth(self, i: int) -> float:
        """True depth [m, positive down] of vehicle ``i``'s acoustic transducer."""
        heave = self.heaves.get(i)
        if heave is not None:
            return heave.z + self._tr_follower
        return self._tr_leaders

    def positions(self) -> dict[int, tuple[float, float, float]]:
        """Every transducer's (x, y, z) [m, NED, z positive down]."""
        return {i: (v.x, v.y, self.transducer_depth(i)) for i, v in self.vehicles.items()}

    def sense(self, i: int) -> NavSample:
        """Noisy sensors of vehicle ``i``; only the leaders get a GNSS position.

        The noise is drawn in this order: heading, yaw rate, surge, then a leader's x, y."""
        s = self.mission.sensors
        v, n = self.vehicles[i], self._noise
        t = self.t
        heading = wrap_pi(v.psi + self._heading_sigma * n())
        yaw_rate = v.r + self._yaw_rate_sigma * n()
        surge = v.u + s.speed_sigma * n()
        if i in self._gamma:
            return NavSample(t, heading, yaw_rate, surge,
                             x=v.x + s.gps_sigma * n(), y=v.y + s.gps_sigma * n())
        return NavSample(t, heading, yaw_rate, surge,
                         depth=self.depth_sensors[i].read(t, self.heaves[i].z))

    def transmit_acoustic(self, t_start: float, src: int, frame: bytes,
                          header: int = 0) -> None:
        """Put ``src``'s frame on the channel at world time ``t_start`` [s] (a
        ``heading_corrupt`` in force rewrites a reply's heading byte first); ``header``:
        bytes of modem framing before the payload (``AcousticChannel.transmit``)."""
        offset = self.faults.heading_offset(t_start, src)
        if offset:
            frame = frame[:header] + corrupt_reply_heading(frame[header:], offset)
        self.channel.transmit(t_start, src, frame, self.positions(), header=header)

    def clock_offset(self, i: int) -> float:
        """How far [s] vehicle ``i``'s clock is ahead of world time now: its
        ``clock_jump`` steps plus, for a follower with ``clock_drift_ppm``, the drift since
        t = 0 (its clock set at the surface then: ``ppm 1e-6 t``). No fault and no drift:
        exactly 0.0 (the arithmetic of every mission without them unchanged)."""
        drift = self._drift.get(i)
        if not self._clock_faults:
            return 0.0 if drift is None else drift * self.t
        jump = self.faults.clock_offset(self.t, i)
        return jump if drift is None else jump + drift * self.t

    def send_radio(self, msg: RadioMessage | bytes, dsts: tuple[int, ...]) -> None:
        """Queue a surface-radio message (a RadioMessage, or a raw frame in the world
        process) to each of ``dsts`` with the mission's latency and loss."""
        r = self.mission.radio
        for dst in dsts:
            self.radio_sent += 1
            if r.loss_prob > 0 and self._radio_rng.random() < r.loss_prob:
                self.radio_lost += 1
                continue
            self._radio_n += 1
            heapq.heappush(self._radio, (self.t + r.latency, self._radio_n, dst, msg))

    def poll_radio(self) -> list[tuple[int, RadioMessage | bytes]]:
        out = []
        while self._radio and self._radio[0][0] <= self.t + 1e-12:
            _, _, dst, msg = heapq.heappop(self._radio)
            out.append((dst, msg))
        return out

    def step(self, n: int = 1) -> None:
        """Advance every vehicle ``n`` physics steps with the last thruster commands (held
        over the ``n`` steps: one control frame)."""
        c = self.mission.current
        for i, v in self.vehicles.items():
            port, stbd, _ = self.cmds[i]
            v.step(port, stbd, c.north, c.east, n)
        verts = [(self.heaves[i], self.cmds[i][2], self._vertical_faults.get(i))
                 for i in self.followers]
        for _ in range(n):
            for heave, vert, faults in verts:
                heave.step(vert, 1.0 if faults is None else faults.vertical_efficiency(self.t))
            self.step_index += 1

    def leaders_finished(self, margin: float = 0.5) -> bool:
        """Both leaders' true positions project within ``margin`` [m] of the centre path's
        end: the end of a mission, decided from ground truth by the world (both shells)."""
        end = self.centre.length - margin
        for i in self.leaders:
            v = self.vehicles[i]
            self._gamma[i], _ = self.centre.project((v.x, v.y), self._gamma[i])
        return all(g >= end for g in self._gamma.values())

    def truth_row(self) -> tuple[float, ...]:
        """One row of :func:`truth_columns` now."""
        row: list[float] = [self.t]
        for i in (*self.followers, *self.leaders):
            v = self.vehicles[i]
            row += [v.x, v.y, v.psi, v.u]
        row += [self.heaves[i].z for i in self.followers]
        return tuple(row)


def corrupt_reply_heading(frame: bytes, offset: float) -> bytes:
    """``frame`` with the heading byte of every MEDUSA_RANGE_REPLY in it off by ``offset``
    [rad] (nearest step) and its CRC made valid again: what a faulty leader would send.
    Other frames pass unchanged."""
    from medusa_onboard.acoustics import messages as mm

    mm._load_dialect()
    out = bytearray()
    i = 0
    while i + 12 <= len(frame):
        plen = frame[i + 1]
        end = i + 10 + plen
        msgid = frame[i + 7] | frame[i + 8] << 8 | frame[i + 9] << 16
        body = bytearray(frame[i:end])
        if frame[i] == 0xFD and msgid == mm.REPLY_MSGID and end + 2 <= len(frame):
            k = 10 + mm._REPLY_IDX[2]
            if len(body) <= k:  # truncated trailing zeros: restore up to the heading byte
                body += bytes(k + 1 - len(body))
                body[1] = len(body) - 10
            body[k] = (body[k] + mm.heading_to_byte(offset)) % 256
            crc = mm._crc(bytes(body[1:]), mm._CRC_EXTRA[msgid])
            out += body + bytes((crc & 0xFF, crc >> 8))
        else:
            out += frame[i:end + 2]
        i = end + 2
    return bytes(out + frame[i:])


def truth_columns(followers: tuple[int, ...], leaders: tuple[int, ...]) -> list[str]:
    """Truth table: time ``t`` [s], each vehicle's x, y [m NED], psi [rad], u [m/s]
    (followers in the fleet's order, then the leaders), then each follower's depth
    ``z<id>`` [m, positive down]; the paper's (1; 2, 3) are exactly the columns of before."""
    return (["t"] + [f"{k}{i}" for i in (*followers, *leaders) for k in ("x", "y", "psi", "u")]
            + [f"z{i}" for i in followers])


TRUTH_COLUMNS = truth_columns((1,), (2, 3))
"""The truth columns of a one-follower mission (follower 1, leaders 2 and 3)."""

SQRT3_2 = math.sqrt(3.0) / 2.0


def start_poses(lm: LoadedMission, centre: Path) -> dict[int, tuple[float, float, float]]:
    """Initial (x, y, psi) of each vehicle: leaders abreast at the path start, each
    follower at its slot's goal (the formation frame at the path's start: x ahead, y to
    starboard) plus its entry's ``start`` (else ``[follower.start]``) and its seeded random
    offset (:func:`follower_seeds`).

    The fleet's starts keep apart: a follower's random offset is at most half of what its
    fixed start has beyond ``[fleet.bounds] min_separation`` to the nearest other
    follower's, so two of them drawn towards each other still start ``min_separation``
    apart; fixed starts closer than that are refused (ConfigError naming both). One
    follower: no bound, the draw of before."""
    m = lm.mission
    n0, e0 = centre.point(0.0)
    h = centre.heading(0.0)
    ch, sh = math.cos(h), math.sin(h)
    poses = {}
    for i, lat in zip(lm.plan.leader_ids, lm.leader_offsets(), strict=True):
        poses[i] = (n0 - sh * lat, e0 + ch * lat, h)
    fixed = {}
    for entry in m.fleet.followers:
        st = entry.start or m.follower.start
        if entry.slot is None:  # the paper's apex, as before (bit for bit)
            along, lateral = -SQRT3_2 * m.formation.d + st.along, st.lateral
        else:
            x, y = lm.plan.slots[entry.id].position
            along, lateral = x + st.along, y + st.lateral
        fixed[entry.id] = (along, lateral)
    reach = _random_reach(lm, fixed)
    for n, entry in enumerate(m.fleet.followers):
        st = entry.start or m.follower.start
        along, lateral = fixed[entry.id]
        dpsi = st.heading_deg * DEG
        if st.random_offset_max > 0 or st.random_heading_max_deg > 0:
            rng = np.random.default_rng(follower_seeds(m.seed, n)[1])
            rad = min(st.random_offset_max, reach[entry.id]) * math.sqrt(rng.random())
            ang = 2 * math.pi * rng.random()
            along += rad * math.cos(ang)
            lateral += rad * math.sin(ang)
            dpsi += st.random_heading_max_deg * DEG * (2 * rng.random() - 1)
        poses[entry.id] = (n0 + ch * along - sh * lateral, e0 + sh * along + ch * lateral,
                           h + dpsi)
    return poses


def _random_reach(lm: LoadedMission, fixed: dict[int, tuple[float, float]]) -> dict[int, float]:
    """The largest random start offset [m] of each follower (:func:`start_poses`)."""
    sep = lm.mission.fleet.bounds.min_separation
    reach = dict.fromkeys(fixed, math.inf)
    ids = list(fixed)
    for a, i in enumerate(ids):
        for j in ids[a + 1:]:
            gap = math.dist(fixed[i], fixed[j])
            if gap < sep:
                raise ConfigError(lm.file, "fleet.followers", (
                    f"followers {i} and {j} start {gap:.2f} m apart (their slots and start "
                    f"offsets), under fleet.bounds.min_separation = {sep:g} m"))
            half = 0.5 * (gap - sep)
            reach[i], reach[j] = min(reach[i], half), min(reach[j], half)
    return reach
