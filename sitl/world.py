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
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.guidance.paths import Path
from medusa_onboard.roles.core_io import NavSample, RadioMessage
from sitl.depth_sensor import DepthSensor
from sitl.faults import Faults
from sitl.mission import LoadedMission, Mission
from sitl.physics.channel import AcousticChannel
from sitl.physics.dynamics import MedusaDynamics
from sitl.physics.heave import HeaveDynamics

FOLLOWER = 1
LEADERS = (2, 3)
VEHICLES = (FOLLOWER, *LEADERS)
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


class World:
    """Vehicles' physics, sensors, acoustic channel and surface radio on simulated time."""

    def __init__(
        self, mission: Mission, starts: dict[int, tuple[float, float, float]], centre: Path
    ) -> None:
        self.mission = mission
        self.centre = centre
        self._gamma = {i: 0.0 for i in LEADERS}
        seeds = Seeds.from_seed(mission.seed)
        self.vehicles = {
            i: MedusaDynamics(mission.vehicle, x, y, psi, dt=mission.dt)
            for i, (x, y, psi) in starts.items()
        }
        self.faults = Faults(mission.faults)
        self.heave = HeaveDynamics(mission.vehicle, z=mission.follower.start_depth,
                                   dt=mission.dt)
        self.depth_sensor = DepthSensor(mission.sensors, self.faults,
                                        Noise(np.random.default_rng(seeds.depth)))
        self._vertical_faults = bool(self.faults.of("vertical_thruster"))
        self._clock_faults = bool(self.faults.of("clock_jump"))
        self._drift = {f.id: f.clock_drift_ppm * 1e-6 for f in mission.fleet.followers
                       if f.clock_drift_ppm}  # [s/s], from the surface at t = 0
        self._tr_leaders = mission.transducers.leaders
        self._tr_follower = mission.transducers.follower
        self.channel = AcousticChannel(mission.channel, VEHICLES, seed=seeds.channel,
                                       faults=self.faults)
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

    def transducer_depth(self, i: int) -> float:
        """True depth [m, positive down] of vehicle ``i``'s acoustic transducer."""
        if i == FOLLOWER:
            return self.heave.z + self._tr_follower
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
        if i in LEADERS:
            return NavSample(t, heading, yaw_rate, surge,
                             x=v.x + s.gps_sigma * n(), y=v.y + s.gps_sigma * n())
        return NavSample(t, heading, yaw_rate, surge,
                         depth=self.depth_sensor.read(t, self.heave.z))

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
        vert = self.cmds[FOLLOWER][2]
        for _ in range(n):
            eff = self.faults.vertical_efficiency(self.t) if self._vertical_faults else 1.0
            self.heave.step(vert, eff)
            self.step_index += 1

    def leaders_finished(self, margin: float = 0.5) -> bool:
        """Both leaders' true positions project within ``margin`` [m] of the centre path's
        end: the end of a mission, decided from ground truth by the world (both shells)."""
        end = self.centre.length - margin
        for i in LEADERS:
            v = self.vehicles[i]
            self._gamma[i], _ = self.centre.project((v.x, v.y), self._gamma[i])
        return all(g >= end for g in self._gamma.values())

    def truth_row(self) -> tuple[float, ...]:
        row: list[float] = [self.t]
        for i in VEHICLES:
            v = self.vehicles[i]
            row += [v.x, v.y, v.psi, v.u]
        row.append(self.heave.z)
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


TRUTH_COLUMNS = ["t"] + [f"{k}{i}" for i in VEHICLES for k in ("x", "y", "psi", "u")] + ["z1"]
"""Truth table: time [s], each vehicle's x, y [m NED], psi [rad], u [m/s], then the
follower's depth z1 [m, positive down]."""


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
