"""The links of one daemon run: built from the settings, opened, watched, closed.

:class:`Links` holds the vehicle interface (``hil`` lockstep or ``hardware`` serial), the
acoustic modem driver (``simulated``, ``serial`` or ``can``), the surface radio (leaders
only) and the GCS telemetry link. :meth:`Links.open` opens them in that order and raises
:class:`LinkError` naming the first one that fails (exit 3); :meth:`Links.close` closes
them (each close bounded to 5 s of wall time). :meth:`Links.mark` records a link's state
and logs a ``link`` event (``link``, ``state`` up/down, ``t`` [s, vehicle clock]) when it
changes, with a STATUSTEXT to the ground station (a fault); :meth:`Links.check` is called
every flush period: serial vehicle heartbeat, modem report, radio silent for more than
:data:`RADIO_QUIET` s, GCS HEARTBEAT silent for more than :data:`GCS_QUIET` s (all wall
time); it also saves the radio's outgoing signing timestamp.

The surface radio is signed with the fleet key when the settings have one
(``DaemonSettings.fleet_key``), its replay-protection files in ``signing_state``
(:func:`~medusa_onboard.links.signing.rx_state_path` / ``tx_state_path``, link
``"NAME.radio"``: the vehicles of a SITL run share one log folder);
without one it is unsigned and :meth:`Links.open` logs a warning.
"""

from __future__ import annotations

import asyncio
import contextlib
import errno
import logging
import time
from collections.abc import Callable
from dataclasses import asdict
from typing import Any

from medusa_onboard.common.clock import Clock
from medusa_onboard.common.geo import LocalFrame
from medusa_onboard.common.udp_ports import holder
from medusa_onboard.daemon.logs import DAEMON_LOGGER
from medusa_onboard.daemon.vehicle_config import DaemonSettings
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.gcs import GcsLink, PathMission, StreamRates
from medusa_onboard.links.modem import make_driver
from medusa_onboard.links.modem.simulated import SimulatedModem
from medusa_onboard.links.radio import RadioLink
from medusa_onboard.links.signing import rx_state_path, tx_state_path
from medusa_onboard.links.vehicle import HardwareVehicle, make_vehicle
from medusa_onboard.roles.plan import Plan

log = logging.getLogger(DAEMON_LOGGER)

RADIO_QUIET = 30.0  # s of wall time without a radio message: the radio link is "down"
GCS_QUIET = 5.0  # s of wall time without a GCS HEARTBEAT: no ground station
CLOSE_TIMEOUT = 5.0  # s of wall time a vehicle or modem close may take


def _holder_note(e: OSError, port: int | None) -> str:
    """`` (held by pid N (...))`` for a port in use when /proc tells who holds it."""
    if port is None or e.errno != errno.EADDRINUSE:
        return ""
    who = holder(port)
    return f" (held by {who})" if who else ""


class LinkError(Exception):
    """A link could not be opened at start (exit 3)."""


class Links:
    """Every link of one vehicle (see the module docstring).

    ``tap`` receives every MAVLink frame the radio and GCS links send or receive (the
    ``.tlog``); the acoustic frames are tapped by the control frame, which sees them.
    """

    def __init__(self, settings: DaemonSettings, plan: Plan, clock: Clock,
                 tap: Callable[[bytes], None]) -> None:
        s = settings
        self.s = s
        self.clock = clock
        self.vehicle = make_vehicle(s.vehicle, s.sysid, clock, s.origin, role=s.role)
        self.modem = make_driver(s.modem, clock, s.sysid)
        self.radio: RadioLink | None = None
        if s.radio is not None:
            accept = tuple(j for j in plan.leader_ids if j != s.sysid)
            state = s.signing_state
            self.radio = RadioLink(
                s.sysid, s.radio.local, s.radio.peers, accept=accept, tap=tap,
                key=s.fleet_key,
                rx_state=None if state is None else rx_state_path(state, f"{s.name}.radio"),
                tx_state=None if state is None else tx_state_path(state, f"{s.name}.radio"))
        self.gcs: GcsLink | None = None
        if s.gcs is not None:
            g = s.gcs
            # the commands' and parameters' handler and the signature check are the
            # daemon's (Daemon.__init__), which owns the core and the log folder
            self.gcs = GcsLink(
                s.sysid, g.local, g.targets, role=s.role, rates=StreamRates(**g.rates.model_dump()),
                origin=s.origin, mission=self.mission(plan), allow_others=g.allow_others,
                max_peers=g.max_peers, peer_timeout=g.peer_timeout, hil=s.lockstep, tap=tap,
            )
        self.states: dict[str, bool] = {}  # link name -> up, once known
        self.radio_rx_wall: float | None = None  # monotonic time of the last radio message
        self._tx_saved = True  # the last save of the radio's signing timestamp worked

    def mission(self, plan: Plan) -> PathMission:
        """The plan's centre path as the GCS link's read-only mission."""
        return PathMission(plan.centre_path(), LocalFrame(self.s.origin))

    # ------------------------------------------------------------------ open / close
    async def open(self, stopping: Callable[[], bool]) -> None:
        """Open every link; raises LinkError naming the one that failed. ``stopping()``
        true ends the wait for a serial vehicle port early (a signal arrived)."""
        try:
            await self.vehicle.open()
        except OSError as e:
            raise LinkError(f"vehicle link: cannot bind {self._vehicle_where()}: {e}"
                            f"{_holder_note(e, self._vehicle_port())}") from None
        if isinstance(self.vehicle, HardwareVehicle):
            await self._wait_vehicle_port(self.vehicle, stopping)
        await self._open_modem()
        self._prepare_signing()
        for what, udp in (("surface radio", self.radio), ("GCS link", self.gcs)):
            if udp is None:
                continue
            try:
                udp.open()
            except OSError as e:
                raise LinkError(f"{what}: cannot bind {udp.local[0]}:{udp.local[1]}: "
                                f"{e}{_holder_note(e, udp.local[1])}") from None
            except ValueError as e:  # a broken signing state file, named
                raise LinkError(f"{what}: {e}") from None
        if self.gcs is not None:
            asyncio.get_running_loop().add_reader(self.gcs.fileno(), self.gcs.poll)

    def _prepare_signing(self) -> None:
        """Create the signing state folder when a key is configured (LinkError if it
        cannot be); log whether the radio is signed (a warning when it is not)."""
        s = self.s
        state = s.signing_state
        if state is not None and (s.fleet_key is not None or s.command_key is not None):
            try:
                state.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise LinkError(f"signing: cannot create the state folder {state}: "
                                f"{e}") from None
        if self.radio is None:
            return
        if not self.radio.signed:
            log.warning("surface radio unsigned: no fleet key ([security] fleet_key or "
                        "--keys): any host on the radio network can steer coordination",
                        extra={"event": "security", "radio_signed": False})
        else:
            log.info("surface radio signed with %s", s.fleet_key_file,
                     extra={"event": "security", "radio_signed": True,
                            "fleet_key": str(s.fleet_key_file)})

    async def _open_modem(self) -> None:
        await self.modem.open()
        rep = self.modem.report()
        if isinstance(self.modem, SimulatedModem):
            if self.modem.local_address is None:
                raise LinkError(f"acoustic modem: {rep.last_error}")
        elif not rep.up:
            raise LinkError(f"acoustic modem ({self.s.modem.kind}): {rep.last_error}")
        else:
            self.mark("modem", True)

    def _vehicle_port(self) -> int | None:
        """The UDP port the sim vehicle link binds (None on hardware: a serial port)."""
        v = self.s.vehicle
        return self.s.ports.hil_vehicle if hasattr(v, "base_port") and self.s.ports else None

    def vehicle_where(self) -> str:
        """Where the vehicle link listens: ``UDP 127.0.0.1:PORT (from the world)`` in SITL,
        the serial port on hardware."""
        port = self._vehicle_port()
        return (f"UDP 127.0.0.1:{port} (from the world process)" if port is not None
                else f"{self._vehicle_where()} (the low-level controller)")

    def _vehicle_where(self) -> str:
        v = self.s.vehicle
        if hasattr(v, "base_port") and self.s.ports is not None:
            return f"127.0.0.1:{self.s.ports.hil_vehicle}"
        return getattr(v, "port", "?")

    async def _wait_vehicle_port(self, v: HardwareVehicle, stopping: Callable[[], bool]) -> None:
        deadline = time.monotonic() + self.s.open_timeout
        while not v.port_open and not stopping():
            if time.monotonic() >= deadline:
                raise LinkError(f"vehicle link: {v.cfg.port} did not open within "
                                f"{self.s.open_timeout:g} s ({v.last_error})")
            await asyncio.sleep(0.02)

    async def close(self) -> None:
        """Close the GCS link, the vehicle and the modem (a failure is logged), the radio."""
        gcs = self.gcs
        if gcs is not None:
            with contextlib.suppress(Exception):
                asyncio.get_running_loop().remove_reader(gcs.fileno())
            gcs.close()
        for name, closer in (("vehicle", self.vehicle.close), ("modem", self.modem.close)):
            try:
                await asyncio.wait_for(closer(), CLOSE_TIMEOUT)
            except Exception as e:
                log.warning("closing the %s link failed: %s", name, e, extra={"event": "error"})
        if self.radio is not None:
            self.radio.close()

    # ------------------------------------------------------------------ up / down
    def mark(self, name: str, up: bool) -> None:
        """Record a link's state; log a ``link`` event when it changes (a link first seen
        down is recorded silently: it never was up)."""
        if self.states.get(name) == up:
            return
        if name not in self.states and not up:
            self.states[name] = up
            return
        self.states[name] = up
        state = "up" if up else "down"
        t = self.clock.now()
        log.log(logging.INFO if up else logging.WARNING, "link %s %s at t=%.3f", name, state, t,
                extra={"event": "link", "link": name, "state": state, "t": t})
        if self.gcs is not None and name != "gcs_heartbeat":  # a fault: tell the shore
            self.gcs.statustext(f"link {name} {state} at t={t:.1f} s",
                                mavlink.MAV_SEVERITY_INFO if up else mavlink.MAV_SEVERITY_ERROR)

    def check(self) -> None:
        """Update the states that are polled rather than events (see the module doc)."""
        if isinstance(self.vehicle, HardwareVehicle):
            self.mark("vehicle", self.vehicle.link_up)
        self.mark("modem", self.modem.report().up)
        if self.radio is not None:
            saved = self.radio.save_signing_state()
            if not saved and self._tx_saved:  # logged once per failure, not every second
                log.warning("surface radio: cannot save the signing timestamp in %s",
                            self.radio.tx_state, extra={"event": "error"})
            self._tx_saved = saved
            if self.radio_rx_wall is not None:
                self.mark("radio", time.monotonic() - self.radio_rx_wall <= RADIO_QUIET)
        if self.gcs is not None and self.gcs.last_gcs_heartbeat is not None:
            self.mark("gcs_heartbeat", self.gcs.gcs_alive(GCS_QUIET))

    def reports(self) -> dict[str, Any]:
        """Counters of every link for the stop event: ``vehicle``, ``modem``, and ``radio``
        and ``gcs`` when present."""
        rep: dict[str, Any] = {"vehicle": self.vehicle.report(),
                               "modem": asdict(self.modem.report())}
        if self.radio is not None:
            rep["radio"] = self.radio.report()
        if self.gcs is not None:
            rep["gcs"] = self.gcs.report()
        return rep
