"""The world end of the HIL vehicle links: sensors out, thruster answers in, synchronous.

One :class:`HilWorldLink` per vehicle, a plain non-blocking UDP socket on loopback, so the
world's lockstep loop stays synchronous: each step it calls :meth:`HilWorldLink.send_sensors`
for every vehicle, then :meth:`HilWorldLink.wait_actuators` with the step's stamp for every
vehicle, applies the thruster commands and steps the physics. The protocol (addresses,
field encodings, answers) is defined once, in :mod:`medusa_onboard.links.vehicle.hil`.

What to send: the values as the vehicle's sensors read them (with the world's noise) for
heading, yaw rate and surge; a GNSS fix for every vehicle. For a leader the fix is its
navigation GNSS (noisy); for the follower pass the true position: the follower never
navigates on it and logs it as ground truth. The follower's pressure-depth reading goes in
HIL_SENSOR.abs_pressure, its vertical command comes back in controls[2]
(:mod:`medusa_onboard.links.vehicle.hil_depth`).
"""

from __future__ import annotations

import math
import select
import time
from typing import NamedTuple

from medusa_onboard.common.geo import GeoOrigin, LocalFrame
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.datagram import DatagramEndpoint
from medusa_onboard.links.run_token import HilAuth
from medusa_onboard.links.vehicle.base import MavParser, pack
from medusa_onboard.links.vehicle.hil import (
    SENSOR_FIELDS,
    WORLD_COMPID,
    WORLD_SYSID,
    check_loopback,
    heading_to_mag,
    hil_ports,
    surge_to_pressure,
)
from medusa_onboard.links.vehicle.hil_depth import VERT, encode_depth

_INT16_MAX = 32767
MAX_DATAGRAMS_PER_DRAIN = 256
"""Datagrams read per drain at most (the lockstep loop then goes on; the rest wait)."""


class ActuatorAnswer(NamedTuple):
    """A vehicle's answer: the stamp it answers [us] and thruster commands [%] (vert: the
    vertical thrusters, + pushes down)."""

    time_usec: int
    port: float
    stbd: float
    vert: float = 0.0


def _cm_s(v: float) -> int:
    """Speed [m/s] -> MAVLink int16 [cm/s], saturated."""
    return max(-_INT16_MAX, min(_INT16_MAX, round(v * 100.0)))


class HilWorldLink:
    """World end of the HIL link of vehicle ``sysid``.

    Binds ``host:local_port`` and talks only to ``vehicle_addr``; :meth:`for_vehicle`
    derives both ports from the run's base port
    (:func:`~medusa_onboard.links.vehicle.hil.hil_ports`).
    ``origin`` must be the vehicles' origin. ``eph`` is the HIL_GPS HDOP * 100 sent.
    """

    def __init__(
        self,
        sysid: int,
        vehicle_addr: tuple[str, int],
        local_port: int,
        origin: GeoOrigin | None = None,
        host: str = "127.0.0.1",
        eph: int = 100,
        satellites: int = 10,
        token: bytes | None = None,
    ) -> None:
        self.sysid = sysid
        self.vehicle_addr = (check_loopback(vehicle_addr[0]), int(vehicle_addr[1]))
        self.frame = LocalFrame(origin)
        self.eph = eph
        self.satellites = satellites
        self._mav = mavlink.MAVLink(None, WORLD_SYSID, WORLD_COMPID)
        self._parser = MavParser()
        # connected: the kernel queues only the vehicle's datagrams, a flood from any other
        # socket never fills our buffer (and what still comes is read at most
        # MAX_DATAGRAMS_PER_DRAIN per call)
        self._udp = DatagramEndpoint((check_loopback(host), local_port), name="hil world",
                                     peer=self.vehicle_addr).open()
        self.latest: ActuatorAnswer | None = None
        self.stamp_sent: int | None = None  # the latest HIL_SENSOR's stamp [us]
        self.latest_mode: int | None = None
        self.last_heartbeat: mavlink.MAVLink_heartbeat_message | None = None
        self.sensor_frames = 0
        self.gps_frames = 0
        self.answers = 0
        self.heartbeats = 0
        self.malformed = 0
        self.foreign = 0
        self.socket_errors = 0
        self.refused = 0  # frames not signed by the daemon of this run (with a token)
        # the run's token: every frame signed both ways (medusa_onboard.links.run_token)
        self._auth = None if token is None else HilAuth(token, self._mav, 0)

    @classmethod
    def for_vehicle(
        cls, sysid: int, base_port: int, origin: GeoOrigin | None = None,
        token: bytes | None = None,
    ) -> HilWorldLink:
        world_port, vehicle_port = hil_ports(base_port, sysid)
        return cls(sysid, ("127.0.0.1", vehicle_port), world_port, origin, token=token)

    def close(self) -> None:
        self._udp.close()

    def __enter__(self) -> HilWorldLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # ------------------------------------------------------------------ sending
    def send_sensors(
        self,
        t: float,
        heading: float,
        yaw_rate: float,
        surge: float,
        x: float | None = None,
        y: float | None = None,
        vn: float = 0.0,
        ve: float = 0.0,
        depth: float | None = None,
    ) -> int:
        """Send one step's sensors stamped with simulated time ``t`` [s]; returns the stamp.

        heading [rad, NED], yaw_rate [rad/s], surge speed through water [m/s]; with x, y
        (north, east [m, local]) also a HIL_GPS fix (sent first) with ground velocity vn, ve
        [m/s]; ``depth`` [m, positive down]: a pressure-depth reading (None: no sensor).
        The stamp is round(t * 1e6) us: wait for the answer with that value. Both frames
        go in one datagram (the vehicle's parser takes every frame of a datagram in order):
        one send and one wake-up of the daemon per step instead of two.
        """
        stamp = round(t * 1e6)
        if self._auth is not None:
            self._auth.fresh()
        gps = b""
        if x is not None and y is not None:
            gps = self.gps_frame(stamp, x, y, vn, ve)
            self.gps_frames += 1
        xmag, ymag, zmag = heading_to_mag(heading)
        abs_pressure, depth_bit = encode_depth(depth)
        msg = self._mav.hil_sensor_encode(
            stamp, 0.0, 0.0, 0.0, 0.0, 0.0, yaw_rate, xmag, ymag, zmag,
            abs_pressure, surge_to_pressure(surge), 0.0, 0.0, SENSOR_FIELDS | depth_bit,
        )  # fmt: skip
        self._send(gps + pack(self._mav, msg))
        self.sensor_frames += 1
        self.stamp_sent = stamp
        return stamp

    def gps_frame(self, stamp: int, x: float, y: float, vn: float, ve: float) -> bytes:
        """The HIL_GPS frame of a fix at local (x, y) [m] with ground velocity [m/s]."""
        lat, lon = self.frame.to_latlon_e7(x, y)
        speed = math.hypot(vn, ve)
        cog = round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0) % 36000 if speed else 65535
        msg = self._mav.hil_gps_encode(
            stamp, mavlink.GPS_FIX_TYPE_3D_FIX, lat, lon, 0, self.eph, 65535,
            min(65534, round(speed * 100.0)), _cm_s(vn), _cm_s(ve), 0, cog, self.satellites,
        )  # fmt: skip
        return pack(self._mav, msg)

    def _send(self, frame: bytes) -> None:
        if not self._udp.send_to(frame, self.vehicle_addr):
            self.socket_errors += 1

    # ------------------------------------------------------------------ receiving
    def poll_actuators(self) -> ActuatorAnswer | None:
        """Non-blocking: handle every datagram waiting; the newest answer among them, or None."""
        answers = self._drain()
        return answers[-1] if answers else None

    def wait_actuators(self, time_usec: int, timeout: float) -> ActuatorAnswer | None:
        """Block until an answer stamped ``time_usec`` or later arrives (returned), or until
        ``timeout`` [s, wall clock] has passed (None). An answer stamped after the latest
        sensor frame sent is not one: after the vehicle's clock stepped back (``clock_jump``
        < 0) it answers a frame of the old time line."""
        deadline = time.monotonic() + timeout
        newest = self.stamp_sent
        while True:
            for a in self._drain():
                if a.time_usec >= time_usec and (newest is None or a.time_usec <= newest):
                    return a
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return None
            select.select([self._udp.socket()], [], [], remaining)

    def _drain(self) -> list[ActuatorAnswer]:
        out: list[ActuatorAnswer] = []
        errors0 = self._udp.receive_errors
        for k, (data, addr) in enumerate(self._udp.datagrams()):
            self._on_datagram(data, addr, out)
            if k + 1 >= MAX_DATAGRAMS_PER_DRAIN:  # a flood: the rest wait, the loop goes on
                break
        self.socket_errors += self._udp.receive_errors - errors0
        return out

    def _on_datagram(self, data: bytes, addr: tuple, out: list[ActuatorAnswer]) -> None:
        if (addr[0], addr[1]) != self.vehicle_addr:
            self.foreign += 1
            return
        msgs, malformed = self._parser.parse_datagram(data)
        if malformed:
            self.malformed += 1
        for m in msgs:
            if m.get_srcSystem() != self.sysid:
                self.foreign += 1
                continue
            if self._auth is not None and not self._auth.ok(m):
                self.refused += 1
                continue
            mid = m.get_msgId()
            if mid == mavlink.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
                port, stbd, vert = m.controls[0], m.controls[1], m.controls[VERT]
                if not (math.isfinite(port) and math.isfinite(stbd) and math.isfinite(vert)):
                    self.malformed += 1
                    continue
                a = ActuatorAnswer(
                    m.time_usec,
                    100.0 * max(-1.0, min(1.0, port)),
                    100.0 * max(-1.0, min(1.0, stbd)),
                    100.0 * max(-1.0, min(1.0, vert)),
                )
                self.latest, self.latest_mode = a, m.mode
                self.answers += 1
                out.append(a)
            elif mid == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
                self.last_heartbeat = m
                self.heartbeats += 1
            else:
                self.foreign += 1

    def report(self) -> dict:
        hb = self.last_heartbeat
        return {
            "sysid": self.sysid,
            "sensor_frames": self.sensor_frames,
            "gps_frames": self.gps_frames,
            "answers": self.answers,
            "heartbeats": self.heartbeats,
            "malformed": self.malformed,
            "foreign": self.foreign,
            "refused": self.refused,
            "socket_errors": self.socket_errors,
            "latest": self.latest._asdict() if self.latest is not None else None,
            "armed": bool(self.latest_mode is not None
                          and self.latest_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
            "vehicle_type": hb.type if hb is not None else None,
        }
