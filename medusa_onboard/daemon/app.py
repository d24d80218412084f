"""``medusa-onboard``: the onboard daemon, one asyncio process per vehicle.

    medusa-onboard --config configs/vehicles/NAME.toml [--profile sim|hardware]
                   [--mission M.toml] [--port-base B] [--log-dir DIR]

Start-up: the vehicle config (:mod:`medusa_onboard.daemon.vehicle_config`) and the mission's plan
(:mod:`medusa_onboard.roles.plan`; the mission's ``[vehicle]`` table, if any, gives the vehicle
model the inner loops assume, as in the in-process simulator) are validated, the role core
is built (sysid 1: :class:`~medusa_onboard.roles.follower.Follower`; 2 and 3:
:class:`~medusa_onboard.roles.leader.Leader`), then the links are opened: vehicle interface,
acoustic modem, surface radio (leaders), GCS telemetry.

Control loop, for each sensor sample ``nav`` at vehicle time ``t`` (SITL: one per lockstep
frame, the clock already advanced to ``t``), in exactly the order of ``sitl/simulate.py``:

a. ``modem.drain()`` (SITL); every packet of ``modem.ready()`` goes to
   ``core.on_packet(t, p.t_rx_start, p.data)``;
b. leaders: every radio message waiting goes to ``core.on_radio``;
c. ``core.on_sensors(nav)``; ``out = core.tick(t)``;
d. the transmissions from (a) and (c) are handed to the modem. In SITL one is handed over
   in the frame where it becomes due (it starts before ``t + frame_period``), so that it is
   built in that frame *after* (c), with the freshest state, as the in-process simulator
   builds it (the simulated modem would otherwise build it in the next frame's (a), before
   that frame's sensors); then ``modem.drain()``. Hardware drivers get it at once (they
   time it themselves);
e. leaders: ``out.radio`` on the surface radio;
f. ``vehicle.command(t, out.cmd_port, out.cmd_stbd)``: in SITL this answer releases the
   world, so (d) and (e) are already on the wire (loopback UDP is in the receiver's queue
   when ``sendto`` returns).

Then the logs and telemetry of the frame (a failure there never touches control). On the
hardware profile the loop is the same, with at most ``control_rate`` ticks per second (a
sample is taken when at least 0.9 / control_rate s have passed since the last tick).
An exception inside a frame is logged and answered with zero thrust; 10 in a row stop
the daemon (exit 1).

Logs, in ``--log-dir`` (default ``logs/``), appended, flushed every ``flush_period``
(<= 1 s of wall time) and on stop: ``NAME.tlog`` (every MAVLink frame sent or received on
the acoustic, radio and GCS links; :mod:`medusa_onboard.daemon.logs`), ``NAME.log`` (JSON lines,
one object per event: ``start``, ``config``, ``link`` up/down, ``error``, ``stop``, and
records from the drivers), and for the follower ``estimates.csv`` (every tick) and
``ranges.csv`` (every range, accepted or not).

Stop: SIGINT / SIGTERM -> zero thrust, close the links, flush and close the logs, exit 0.

Exit codes:

==  ======================================================================================
0   stopped by SIGINT or SIGTERM
1   internal error (10 failed control frames in a row; see NAME.log)
2   bad configuration (vehicle config, mission or arguments): the message names the file,
    the key and the reason
3   a link (or a log file) could not be opened at start
4   link lost: in SITL no sensor frame from the world for ``link_timeout`` s of wall time
    (``start_timeout`` before the first one); thrust is zeroed first
==  ======================================================================================
"""

from __future__ import annotations

import argparse
import asyncio
import contextlib
import gc
import heapq
import logging
import math
import os
import signal
import sys
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

from medusa_onboard.common.clock import Clock, LockstepClock, MonotonicClock
from medusa_onboard.common.config import ConfigError, validate
from medusa_onboard.control.vehicle_model import VehicleModel
from medusa_onboard.daemon.logs import CsvLog, JsonLinesHandler, TlogWriter
from medusa_onboard.daemon.vehicle_config import (
    HARDWARE,
    PROFILES,
    SIM,
    DaemonSettings,
    load_vehicle_config,
)
from medusa_onboard.links.modem import make_driver
from medusa_onboard.links.modem.simulated import SimulatedModem
from medusa_onboard.links.radio import RadioLink
from medusa_onboard.links.telemetry import ACTIVE, CRITICAL, POWEROFF, STANDBY, GcsLink
from medusa_onboard.links.vehicle import HardwareVehicle, make_vehicle
from medusa_onboard.links.vehicle.base import MavParser
from medusa_onboard.roles import follower as follower_mod
from medusa_onboard.roles.core_io import NavSample, TickOutput, Transmission
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.leader import Leader
from medusa_onboard.roles.plan import LEADERS, Plan, load_plan, read_with_extends

log = logging.getLogger("medusa_onboard.daemon")  # also when run as __main__

EXIT_OK, EXIT_INTERNAL, EXIT_CONFIG, EXIT_LINK_START, EXIT_LINK_LOST = 0, 1, 2, 3, 4

ESTIMATE_COLUMNS, RANGE_COLUMNS = follower_mod.ESTIMATE_COLUMNS, follower_mod.RANGE_LOG_COLUMNS

MAX_ERRORS_IN_ROW = 10
RADIO_QUIET = 30.0  # s of wall time without a radio message: the radio link is "down"
GCS_QUIET = 5.0  # s of wall time without a GCS HEARTBEAT: no ground station
_SLACK = 1e-9

Core = Follower | Leader


class LinkError(Exception):
    """A link could not be opened at start (exit 3)."""


@dataclass
class DaemonStats:
    """Counters of the control loop."""

    samples: int = 0  # sensor samples received
    frames: int = 0  # control frames run (ticks)
    skipped: int = 0  # hardware: samples between ticks
    packets: int = 0  # acoustic packets handed to the core
    transmissions: int = 0  # acoustic transmissions handed to the modem
    late_transmissions: int = 0  # handed over after their start time (started late)
    radio_in: int = 0
    radio_out: int = 0
    frame_errors: int = 0  # frames that raised (answered with zero thrust)
    log_errors: int = 0  # failures writing logs / telemetry (control unaffected)


# ---------------------------------------------------------------------- building blocks
def mission_vehicle_model(mission: Path) -> VehicleModel:
    """The mission's ``[vehicle]`` table (the simulator's hull and thrusters), or MEDUSA's
    defaults: the model the inner loops' feed-forward and thrust allocation assume."""
    data = read_with_extends(mission)
    return validate(VehicleModel, data.get("vehicle", {}), mission, "vehicle")


def build_core(settings: DaemonSettings, plan: Plan, model: VehicleModel | None = None) -> Core:
    """The role core of ``settings.sysid`` for ``plan`` (ConfigError if they disagree)."""
    if settings.role == "follower":
        if plan.follower.sysid != settings.sysid:
            raise ConfigError(plan.file, "follower.core.sysid",
                              f"is {plan.follower.sysid}, the vehicle config says "
                              f"{settings.sysid}")
        return Follower(plan.follower, model)
    sysid = settings.sysid
    if sysid not in plan.follower.ranging.leaders:
        raise ConfigError(plan.file, "ranging.leaders",
                          f"does not include this leader's sysid {sysid}")
    neighbours = tuple(j for j in LEADERS if j != sysid)
    return Leader(plan.leader, sysid, plan.centre_path(), plan.leader_offset(sysid),
                  plan.formation.speed, neighbours=neighbours, model=model)


class _StderrFilter(logging.Filter):
    """Start, stop and link events and everybody's warnings on stderr; the JSON log has
    everything."""

    def filter(self, record: logging.LogRecord) -> bool:
        return record.levelno >= logging.WARNING or (
            record.name == log.name and getattr(record, "event", "") in ("start", "stop", "link")
        )


class RunLogs:
    """The log files of one daemon run (see the module docstring)."""

    def __init__(self, log_dir: Path, name: str, follower: bool) -> None:
        log_dir.mkdir(parents=True, exist_ok=True)
        self.dir = log_dir
        self._open: list[Any] = []
        try:
            self.tlog = self._keep(TlogWriter(log_dir / f"{name}.tlog"))
            self.json = self._keep(JsonLinesHandler(log_dir / f"{name}.log"))
            self.estimates = (self._keep(CsvLog(log_dir / "estimates.csv", ESTIMATE_COLUMNS))
                              if follower else None)
            self.ranges = (self._keep(CsvLog(log_dir / "ranges.csv", RANGE_COLUMNS))
                           if follower else None)
        except OSError:
            self.close()
            raise
        self.stderr = logging.StreamHandler(sys.stderr)
        self.stderr.setFormatter(logging.Formatter(f"medusa-onboard[{name}] %(levelname)s: "
                                                   "%(message)s"))
        self.stderr.addFilter(_StderrFilter())

    def _keep(self, obj: Any) -> Any:
        self._open.append(obj)
        return obj

    def attach(self) -> None:
        root = logging.getLogger()
        root.setLevel(logging.INFO)
        root.addHandler(self.json)
        root.addHandler(self.stderr)

    def flush(self) -> None:
        for f in self._open:
            f.flush()

    def close(self) -> None:
        root = logging.getLogger()
        for h in (getattr(self, "json", None), getattr(self, "stderr", None)):
            if h is not None and h in root.handlers:
                root.removeHandler(h)
        for f in self._open:
            with contextlib.suppress(Exception):
                f.flush()
                f.close()
        self._open = []


# ---------------------------------------------------------------------- the daemon
class Daemon:
    """One vehicle's shell around its role core (see the module docstring)."""

    def __init__(self, settings: DaemonSettings, plan: Plan, core: Core, logs: RunLogs) -> None:
        self.s = settings
        self.plan = plan
        self.core = core
        self.logs = logs
        self.follower = core if isinstance(core, Follower) else None
        self.clock: Clock = LockstepClock() if settings.lockstep else MonotonicClock()
        self.vehicle = make_vehicle(settings.vehicle, settings.sysid, self.clock, settings.origin)
        self.modem = make_driver(settings.modem, self.clock, settings.sysid)
        self._drain: Callable[[], int] | None = (
            self.modem.drain if isinstance(self.modem, SimulatedModem) else None)
        self._lead = settings.modem.frame_period if settings.lockstep else math.inf
        tap = self._tap
        self.radio: RadioLink | None = None
        if settings.radio is not None:
            accept = tuple(j for j in LEADERS if j != settings.sysid)
            self.radio = RadioLink(settings.sysid, settings.radio.local, settings.radio.peers,
                                   accept=accept, tap=tap)
        self.gcs: GcsLink | None = None
        if settings.gcs is not None:
            g = settings.gcs
            self.gcs = GcsLink(
                settings.sysid, g.local, g.targets, stream_rate=g.stream_rate,
                origin=settings.origin, max_peers=g.max_peers, hil=settings.lockstep, tap=tap,
                params={"SYSID_THISMAV": float(settings.sysid),
                        "FORM_D": plan.formation.d, "FORM_SPEED": plan.formation.speed},
            )
        self.stats = DaemonStats()
        self._parser = MavParser()  # splits acoustic packets into frames for the tlog
        self._tx: list[tuple[float, int, Transmission]] = []
        self._tx_n = 0
        self._t_tick: float | None = None
        self._min_tick = 0.9 / settings.control_rate if settings.control_rate else 0.0
        self._stop: str | None = None
        self._reason = ""
        self._waiting = False
        self._task: asyncio.Task | None = None
        self._tasks: list[asyncio.Task] = []
        self._errors_in_row = 0
        self._links: dict[str, bool] = {}
        self._radio_rx_wall: float | None = None
        self._armed = False
        self._log_error_wall = -math.inf
        self._cpu0: float | None = None  # process CPU time at the first sample [s]

    # ------------------------------------------------------------------ frames
    def _tap(self, frame: bytes) -> None:
        self.logs.tlog.write(frame)

    def _tap_packet(self, data: bytes) -> None:
        for m in self._parser.parse_packet(data):
            self.logs.tlog.write(m.get_msgbuf())

    def _tapped(self, build: Callable[[float], bytes]) -> Callable[[float], bytes]:
        def tapped(t_tx: float) -> bytes:
            data = build(t_tx)
            self._tap_packet(data)
            return data

        return tapped

    async def frame(self, nav: NavSample) -> TickOutput:
        """One control frame at ``t = nav.t``, steps (a) to (f) of the module docstring."""
        t = nav.t
        core = self.core
        modem = self.modem
        st = self.stats
        if self._drain is not None:
            self._drain()
        txs: list[Transmission] = []
        for p in modem.ready():
            st.packets += 1
            self._tap_packet(p.data)
            txs += core.on_packet(t, p.t_rx_start, p.data)
        radio = self.radio
        if radio is not None:
            msgs = radio.ready()
            if msgs:
                self._radio_rx_wall = time.monotonic()
                st.radio_in += len(msgs)
                for msg in msgs:
                    core.on_radio(msg)  # type: ignore[union-attr]  # leaders only
        core.on_sensors(nav)
        out = core.tick(t)
        txs += out.acoustic
        await self._transmit(t, txs)
        if radio is not None:
            for msg in out.radio:
                radio.send(msg)
                st.radio_out += 1
        await self.vehicle.command(t, out.cmd_port, out.cmd_stbd)
        self._armed = True
        st.frames += 1
        return out

    async def _transmit(self, t: float, txs: list[Transmission]) -> None:
        """Step (d): hand over what is due now, earliest first (see the module docstring)."""
        heap = self._tx
        for tx in txs:
            self._tx_n += 1
            heapq.heappush(heap, (tx.t_send, self._tx_n, tx))
        horizon = t + self._lead - _SLACK
        st = self.stats
        while heap and heap[0][0] < horizon:
            t_send, _, tx = heapq.heappop(heap)
            if t_send < t - _SLACK:
                st.late_transmissions += 1
            st.transmissions += 1
            await self.modem.send(t_send, self._tapped(tx.build))
        if self._drain is not None:
            self._drain()

    def after_frame(self, nav: NavSample, out: TickOutput) -> None:
        """Logs and telemetry of the frame just run (never affects control)."""
        t = nav.t
        f = self.follower
        est: dict[str, float] | None = None
        if f is not None:
            est = f.estimates(t)
            logs = self.logs
            if logs.estimates is not None:
                logs.estimates.write([t, *(est[c] for c in ESTIMATE_COLUMNS[1:])])
            for ev in f.drain_events():
                mm = ev.measurement
                if logs.ranges is not None:
                    logs.ranges.write([ev.t, mm.t_mid, mm.leader, mm.range, ev.accepted,
                                       mm.heading])
        gcs = self.gcs
        if gcs is not None and gcs.due(t):
            gcs.armed = self._armed
            gcs.publish(t, nav, self._telemetry_values(t, est))

    def _telemetry_values(self, t: float, est: dict[str, float] | None) -> dict[str, float]:
        rep = self.modem.report()
        vals: dict[str, float] = {}
        if self.follower is not None and est is not None:
            f = self.follower
            for k in ("z2_hat", "z3_hat", "eps_hat", "delta_hat", "psi_f_hat", "v_ref", "xi"):
                vals[k] = est[k]
            rs = f.ranging.stats
            vals["rng_ok"] = rs.ok
            vals["rng_tout"] = rs.timeouts
            vals["rng_rej"] = sum(o.rejected for o in f.outliers.values())
        elif isinstance(self.core, Leader):
            ld = self.core
            vals["gamma"] = ld.gamma
            vals["v_c"] = ld.v_c
            vals["xtrack"] = ld.cross_track
            vals["pings_ans"] = ld.responder.pings_answered
            vals["radio_rx"] = self.stats.radio_in
            vals["radio_tx"] = self.stats.radio_out
        vals["ac_rx"] = rep.packets_in
        vals["ac_tx"] = rep.packets_out
        vals["ac_err"] = rep.errors
        vals["late_tx"] = self.stats.late_transmissions
        return vals

    # ------------------------------------------------------------------ lifecycle
    async def open(self) -> None:
        """Open every link; raises LinkError naming the one that failed."""
        s = self.s
        try:
            await self.vehicle.open()
        except OSError as e:
            raise LinkError(f"vehicle link: cannot bind {self._vehicle_where()}: {e}") from None
        if isinstance(self.vehicle, HardwareVehicle):
            await self._wait_vehicle_port()
        await self.modem.open()
        rep = self.modem.report()
        if isinstance(self.modem, SimulatedModem):
            if self.modem.local_address is None:
                raise LinkError(f"acoustic modem: {rep.last_error}")
        elif not rep.up:
            raise LinkError(f"acoustic modem ({s.modem.kind}): {rep.last_error}")
        else:
            self._link("modem", True)
        if self.radio is not None:
            try:
                self.radio.open()
            except OSError as e:
                raise LinkError(f"surface radio: cannot bind {self.radio.local[0]}:"
                                f"{self.radio.local[1]}: {e}") from None
        if self.gcs is not None:
            try:
                self.gcs.open()
            except OSError as e:
                raise LinkError(f"GCS link: cannot bind {self.gcs.local[0]}:"
                                f"{self.gcs.local[1]}: {e}") from None
            asyncio.get_running_loop().add_reader(self.gcs.fileno(), self.gcs.poll)
            self._tasks.append(asyncio.create_task(self._heartbeat_loop(), name="gcs-heartbeat"))
        self._tasks.append(asyncio.create_task(self._monitor_loop(), name="flush-monitor"))

    def _vehicle_where(self) -> str:
        v = self.s.vehicle
        if hasattr(v, "base_port") and self.s.ports is not None:
            return f"127.0.0.1:{self.s.ports.hil_vehicle}"
        return getattr(v, "port", "?")

    async def _wait_vehicle_port(self) -> None:
        v = self.vehicle
        assert isinstance(v, HardwareVehicle)
        deadline = time.monotonic() + self.s.open_timeout
        while not v.port_open and self._stop is None:
            if time.monotonic() >= deadline:
                raise LinkError(f"vehicle link: {v.cfg.port} did not open within "
                                f"{self.s.open_timeout:g} s ({v.last_error})")
            await asyncio.sleep(0.02)

    def _on_signal(self, sig: signal.Signals) -> None:
        if self._stop is None:
            self._stop = sig.name
            self._reason = f"{sig.name} received"
        if self._waiting and self._task is not None:
            self._task.cancel()

    async def main(self) -> int:
        """Open, run, shut down; returns the exit code."""
        loop = asyncio.get_running_loop()
        self._task = asyncio.current_task()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.add_signal_handler(sig, self._on_signal, sig)
        s = self.s
        log.info("start: %s, sysid %d (%s), profile %s, mission %s", s.name, s.sysid, s.role,
                 s.profile, s.mission,
                 extra={"event": "start", "vehicle": s.name, "sysid": s.sysid, "role": s.role,
                        "profile": s.profile, "pid": os.getpid(), "argv": sys.argv})
        log.info("config", extra={"event": "config", "settings": s.summary(),
                                  "plan": {"file": str(self.plan.file),
                                           "formation": self.plan.formation.model_dump(),
                                           "follower": self.plan.follower.model_dump(),
                                           "leader": self.plan.leader.model_dump()}})
        code = EXIT_OK
        try:
            await self.open()
            code = await self.run()
        except LinkError as e:
            log.error("%s", e, extra={"event": "error", "what": "link failure at start"})
            self._reason = str(e)
            code = EXIT_LINK_START
        except Exception as e:
            log.exception("internal error: %s", e, extra={"event": "error"})
            self._reason = f"internal error: {type(e).__name__}: {e}"
            code = EXIT_INTERNAL
        await self.shutdown(code)
        return code

    async def run(self) -> int:
        """The control loop; returns the exit code."""
        s = self.s
        # everything built so far lives for the whole run: keep it out of the garbage
        # collector's full passes, which otherwise stall a frame for tens of ms
        gc.collect()
        gc.freeze()
        it = self.vehicle.samples().__aiter__()
        first = True
        while self._stop is None:
            timeout = (s.start_timeout if first else s.link_timeout) if s.lockstep else None
            self._waiting = True
            try:
                async with asyncio.timeout(timeout):
                    nav = await anext(it)
            except TimeoutError:
                what = "no first sensor frame" if first else "no sensor frame"
                self._reason = f"world silent: {what} for {timeout:g} s"
                self._link("vehicle", False)
                log.error("%s", self._reason, extra={"event": "error", "what": "link lost"})
                return EXIT_LINK_LOST
            except StopAsyncIteration:
                self._reason = "vehicle link closed"
                return EXIT_LINK_LOST
            except asyncio.CancelledError:
                if self._stop is None:
                    raise
                asyncio.current_task().uncancel()  # type: ignore[union-attr]
                break
            finally:
                self._waiting = False
            self.stats.samples += 1
            if first:
                first = False
                self._cpu0 = time.process_time()
                self._link("vehicle", True)
            if self._min_tick and self._t_tick is not None and nav.t - self._t_tick < \
                    self._min_tick:
                self.stats.skipped += 1
                continue
            self._t_tick = nav.t
            try:
                out = await self.frame(nav)
                self._errors_in_row = 0
            except Exception as e:
                self.stats.frame_errors += 1
                self._errors_in_row += 1
                log.exception("control frame at t=%.3f failed: %s", nav.t, e,
                              extra={"event": "error", "t": nav.t})
                with contextlib.suppress(Exception):
                    await self.vehicle.zero()
                self._armed = False
                if self._errors_in_row >= MAX_ERRORS_IN_ROW:
                    self._reason = f"{MAX_ERRORS_IN_ROW} control frames failed in a row"
                    return EXIT_INTERNAL
                continue
            try:
                self.after_frame(nav, out)
            except Exception as e:  # a full disk must not stop the vehicle
                self.stats.log_errors += 1
                now = time.monotonic()
                if now - self._log_error_wall > 10.0:
                    self._log_error_wall = now
                    log.exception("logs/telemetry at t=%.3f failed: %s", nav.t, e,
                                  extra={"event": "error", "t": nav.t})
            if not s.lockstep:
                # a backlog of samples never suspends anext(): let the flush and GCS tasks
                # run (in lockstep the world waits for us, so the queue is empty by now)
                await asyncio.sleep(0)
        return EXIT_OK

    async def _heartbeat_loop(self) -> None:
        gcs = self.gcs
        assert gcs is not None and self.s.gcs is not None
        period = self.s.gcs.heartbeat_period
        while True:
            try:
                gcs.armed = self._armed
                gcs.heartbeat(self._gcs_state())
            except Exception:
                log.exception("gcs heartbeat failed", extra={"event": "error"})
            await asyncio.sleep(period)

    def _gcs_state(self) -> int:
        if self.stats.frames == 0:
            return STANDBY
        return ACTIVE if self._links.get("vehicle", False) else CRITICAL

    async def _monitor_loop(self) -> None:
        while True:
            await asyncio.sleep(self.s.flush_period)
            try:
                self._check_links()
                self.logs.flush()
            except Exception:
                log.exception("flush / link monitor failed", extra={"event": "error"})

    def _check_links(self) -> None:
        if isinstance(self.vehicle, HardwareVehicle):
            self._link("vehicle", self.vehicle.link_up)
        self._link("modem", self.modem.report().up)
        if self.radio is not None and self._radio_rx_wall is not None:
            self._link("radio", time.monotonic() - self._radio_rx_wall <= RADIO_QUIET)
        if self.gcs is not None and self.gcs.last_gcs_heartbeat is not None:
            self._link("gcs_heartbeat", self.gcs.gcs_alive(GCS_QUIET))

    def _link(self, name: str, up: bool) -> None:
        """Record a link's state; log a ``link`` event when it changes."""
        if self._links.get(name) == up:
            return
        if name not in self._links and not up:
            self._links[name] = up
            return
        self._links[name] = up
        state = "up" if up else "down"
        t = self.clock.now()
        log.log(logging.INFO if up else logging.WARNING, "link %s %s at t=%.3f", name, state, t,
                extra={"event": "link", "link": name, "state": state, "t": t})

    def reports(self) -> dict[str, Any]:
        """Counters of the daemon, its links and its core (for the stop event)."""
        core = self.core
        rep: dict[str, Any] = {
            "daemon": {**asdict(self.stats), "cpu_seconds": time.process_time(),
                       "loop_cpu_seconds": (time.process_time() - self._cpu0
                                            if self._cpu0 is not None else 0.0)},
            "vehicle": self.vehicle.report(),
            "modem": asdict(self.modem.report()),
            "codec": core.codec.stats.as_dict(),
        }
        if self.radio is not None:
            rep["radio"] = self.radio.report()
        if self.gcs is not None:
            rep["gcs"] = self.gcs.report()
        if isinstance(core, Follower):
            rs = core.ranging.stats
            rep["ranging"] = {"requested": rs.requested, "ok": rs.ok, "timeouts": rs.timeouts,
                              "stale": rs.stale, "invalid": rs.invalid,
                              "outliers_rejected": sum(o.rejected for o in core.outliers.values()),
                              "out_of_order": core.out_of_order}
        else:
            rep["leader"] = {"pings_answered": core.responder.pings_answered,
                             "pings_ignored": core.responder.pings_ignored,
                             "broadcasts": core.coordinator.broadcasts,
                             "gamma": core.gamma, "done": core.done}
        return rep

    async def shutdown(self, code: int) -> None:
        """Zero thrust, close the links, write the stop event, flush the logs."""
        with contextlib.suppress(Exception):
            await self.vehicle.zero()
        self._armed = False
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(BaseException):
                await task
        self._tasks = []
        reports: dict[str, Any] = {}
        try:
            reports = self.reports()
        except Exception:
            log.exception("collecting the reports failed", extra={"event": "error"})
        loop = asyncio.get_running_loop()
        for sig in (signal.SIGINT, signal.SIGTERM):
            loop.remove_signal_handler(sig)
        gcs = self.gcs
        if gcs is not None:
            with contextlib.suppress(Exception):
                loop.remove_reader(gcs.fileno())
            with contextlib.suppress(Exception):
                gcs.armed = False
                gcs.heartbeat(POWEROFF)
            gcs.close()
        for name, closer in (("vehicle", self.vehicle.close), ("modem", self.modem.close)):
            try:
                await asyncio.wait_for(closer(), 5.0)
            except Exception as e:
                log.warning("closing the %s link failed: %s", name, e, extra={"event": "error"})
        if self.radio is not None:
            self.radio.close()
        t = self.clock.now()
        log.info("stop: exit %d (%s)", code, self._reason or "done",
                 extra={"event": "stop", "exit_code": code, "reason": self._reason, "t": t,
                        "reports": reports})
        self.logs.close()  # "stop" is the last line of the JSON log, whatever logs later


# ---------------------------------------------------------------------- command line
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="medusa-onboard",
                                description="MEDUSA onboard daemon (one process per vehicle)")
    p.add_argument("--config", required=True, help="vehicle config (configs/vehicles/NAME.toml)")
    p.add_argument("--profile", choices=PROFILES, default=SIM,
                   help=f"link implementations: {SIM} (SITL) or {HARDWARE} (default {SIM})")
    p.add_argument("--mission", default=None,
                   help="mission TOML (default: the vehicle config's, relative to that file)")
    p.add_argument("--port-base", type=int, default=None,
                   help="sim: base UDP port B of the run (default: profile.sim.vehicle.base_port)")
    p.add_argument("--log-dir", default="logs", help="log folder (default logs/)")
    return p


def main(argv: list[str] | None = None) -> int:
    """Console-script entry point; returns the exit code (see the module docstring)."""
    args = build_parser().parse_args(argv)
    try:
        settings = load_vehicle_config(args.config, args.profile, args.port_base, args.mission)
        plan = load_plan(settings.mission)
        core = build_core(settings, plan, mission_vehicle_model(settings.mission))
    except ConfigError as e:
        print(f"medusa-onboard: configuration error: {e}", file=sys.stderr)
        return EXIT_CONFIG
    try:
        logs = RunLogs(Path(args.log_dir), settings.name, settings.role == "follower")
    except OSError as e:
        print(f"medusa-onboard: cannot open the logs in {args.log_dir}: {e}", file=sys.stderr)
        return EXIT_LINK_START
    logs.attach()
    try:
        return asyncio.run(Daemon(settings, plan, core, logs).main())
    finally:
        logs.close()


if __name__ == "__main__":
    sys.exit(main())
