"""What the daemon tells the ground station (GCS link: :mod:`medusa_onboard.links.gcs`).

:meth:`GcsFeed.heartbeat_loop` sends a HEARTBEAT every ``heartbeat_period`` s of wall time:
STANDBY before the first control frame, ACTIVE while the vehicle link is up, CRITICAL when
it is down, FLIGHT_TERMINATION once the vehicle aborted (terminal: thrusters off for good,
never armed again), armed while the core is armed, not aborted, and the thrusters are
commanded;
:meth:`GcsFeed.power_off` sends the last one (POWEROFF, disarmed) at stop.
:meth:`GcsFeed.publish` is called after every frame and hands the link a
:class:`~medusa_onboard.links.gcs.VehicleStatus` when a periodic message is due (rates of
the vehicle config's ``gcs.rates``, Hz of vehicle time):

- the position: the leaders' GNSS; the follower's estimate, the midpoint of its model of
  the formation (the plan's centre path at its modelled progress) + R(psi_f_hat) q, with
  q its position in the formation frame (x along the formation heading, y to starboard)
  and the estimate's 1-sigma (``Follower.position_estimate``); none until both are known;
- the follower's depth, the one its pings carry (``Follower.depth_to_send``: its
  pressure sensor's reading with a depth plan; None on the surface missions, whose
  telemetry stays as it was, on the leaders, and without a valid reading):
  GLOBAL_POSITION_INT ``alt`` and ``relative_alt``, VFR_HUD ``alt`` (minus the depth) and
  SCALED_PRESSURE (:mod:`medusa_onboard.links.gcs.stream`);
- the acoustic failure rate (SYS_STATUS drop_rate_comm): the follower's failed ranging
  exchanges (1 - ok / requested), a leader's modem errors per packet;
- the progress along the path mission (MISSION_CURRENT): a leader's gamma, the follower's
  modelled progress;
- NAMED_VALUE_FLOAT values (names of at most 10 characters):

  - follower: ``z2_hat``, ``z3_hat`` [m], ``eps_hat``, ``delta_hat`` [m], ``psi_f_hat``
    [rad], ``v_ref`` [m/s], ``xi``, the counts ``rng_ok``, ``rng_tout``, ``rng_rej``, and
    ``q_x``, ``q_y`` [m] (its estimated position in the formation frame), ``pos_sd``
    [m] (its 1-sigma: the worst axis) and ``pos_sxx``, ``pos_sxy``, ``pos_syy`` [m^2] (its
    covariance in the formation frame, x along the formation heading, y to starboard;
    every estimator: the joint's and the owtt filter's P[:2, :2], the range filters'
    variances through the trilateration's Jacobian), and per leader heard the last
    measured range ``zm_<id>`` [m] (slant, as received; ``owtt``: the pseudo-range minus
    the estimated clock offset) and ``zm_<id>_t`` (the vehicle time of its exchange
    midpoint [s]; the age is the message's time_boot_ms minus it), ``<id>`` the leader's
    system id (:mod:`medusa_onboard.links.gcs.measured_names`);
  - leaders: ``gamma`` [m], ``v_c`` [m/s], ``xtrack`` [m], ``pings_ans``, ``radio_rx``,
    ``radio_tx``, and each follower's mode as its pings report it, ``f_mode``
    (MEDUSA_FOLLOWER_MODE, 0 = not heard) and ``f_heard`` (vehicle time of its last ping
    heard [s]): how the submerged vehicles' modes reach the shore; once a ping carried
    its depth, ``f_depth`` [m, positive down, 0.25 m steps] and ``f_depth_t`` (vehicle
    time of that ping [s]); these names for the fleet's first follower, and with more
    than one follower ``f<id>_mode``, ``f<id>_heard``, ``f<id>_depth``, ``f<id>_dep_t``
    for each (:mod:`medusa_onboard.links.gcs.relay_names`, :func:`relay_values`);
  - both: the acoustic counts ``ac_rx``, ``ac_tx``, ``ac_err`` and ``late_tx``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math

from medusa_onboard.daemon.frame import FrameRunner
from medusa_onboard.daemon.logs import DAEMON_LOGGER
from medusa_onboard.daemon.role_core import rejected_ranges
from medusa_onboard.dialect import medusa as mavlink
from medusa_onboard.links.gcs import (
    ACTIVE,
    CRITICAL,
    POWEROFF,
    STANDBY,
    GcsLink,
    PathMission,
    VehicleStatus,
    measured_names,
    relay_names,
)
from medusa_onboard.roles.core_io import NavSample, TickOutput
from medusa_onboard.roles.follower import Follower
from medusa_onboard.roles.leader_followers import HeardFollowers
from medusa_onboard.roles.leader_modes import LeaderMode
from medusa_onboard.roles.modes import Mode

log = logging.getLogger(DAEMON_LOGGER)

FOLLOWER_VALUES = ("z2_hat", "z3_hat", "eps_hat", "delta_hat", "psi_f_hat", "v_ref", "xi")
"""The follower's estimates sent as NAMED_VALUE_FLOAT (keys of ``Follower.estimates``)."""

_PAUSED = {Mode.HOLD, Mode.ABORT, LeaderMode.PAUSED, LeaderMode.ABORT}
_ABORT = {Mode.ABORT, LeaderMode.ABORT}


class GcsFeed:
    """Heartbeats and telemetry of ``runner``'s vehicle on ``gcs`` (see the module doc)."""

    def __init__(self, gcs: GcsLink, runner: FrameRunner, heartbeat_period: float,
                 mission: PathMission | None = None) -> None:
        self.gcs = gcs
        self.runner = runner
        self.period = heartbeat_period  # s of wall time
        self.mission = mission

    def aborted(self) -> bool:
        """The role core is in its terminal abort mode."""
        return self.runner.core.modes.mode in _ABORT

    def state(self) -> int:
        """MAV_STATE of the HEARTBEAT (see the module docstring)."""
        if self.aborted():
            return mavlink.MAV_STATE_FLIGHT_TERMINATION
        if self.runner.stats.frames == 0:
            return STANDBY
        return ACTIVE if self.runner.links.states.get("vehicle", False) else CRITICAL

    def armed(self) -> bool:
        return self.runner.armed and self.runner.core.armed and not self.aborted()

    async def heartbeat_loop(self) -> None:
        """Send a HEARTBEAT every period until cancelled (a failure is logged, not raised)."""
        gcs = self.gcs
        while True:
            try:
                gcs.armed = self.armed()
                gcs.heartbeat(self.state())
            except Exception:
                log.exception("gcs heartbeat failed", extra={"event": "error"})
            await asyncio.sleep(self.period)

    def power_off(self) -> None:
        """The last HEARTBEAT: disarmed, POWEROFF (never raises)."""
        with contextlib.suppress(Exception):
            self.gcs.armed = False
            self.gcs.heartbeat(POWEROFF)

    def publish(self, nav: NavSample, out: TickOutput, est: dict[str, float] | None) -> None:
        """After the frame at ``nav.t``: the telemetry, if some is due at that time; ``out``
        the frame's output, ``est`` the follower's ``estimates(nav.t)`` (None: a leader)."""
        gcs = self.gcs
        if gcs.due(nav.t):
            gcs.armed = self.armed()
            gcs.publish(self.status(nav, out, est))

    def status(self, nav: NavSample, out: TickOutput,
               est: dict[str, float] | None) -> VehicleStatus:
        """The snapshot of this frame (see the module docstring)."""
        runner = self.runner
        core = runner.core
        rep = runner.links.modem.report()
        values = self.values(est)
        if isinstance(core, Follower):
            position, sd, s = self._follower_position(nav.t, values)
            rs = core.ranging.stats
            fail = 1.0 - rs.ok / rs.requested if rs.requested else None
            gnss = False
            depth = core.depth_to_send()
            mode: object = core.modes.mode
            waiting = mode is Mode.WAITING
        else:
            has_fix = nav.x is not None and nav.y is not None
            position = (nav.x, nav.y) if has_fix else None  # type: ignore[assignment]
            sd, s, gnss, depth = None, core.gamma, True, None
            n = rep.packets_in + rep.errors
            fail = rep.errors / n if n else None
            mode = core.modes.mode
            waiting = mode is LeaderMode.WAITING
        seq = total = 0
        state = mavlink.MISSION_STATE_NO_MISSION
        if self.mission is not None:
            total = len(self.mission)
            seq = self.mission.seq_at(s) if s is not None else 0
            state = (mavlink.MISSION_STATE_NOT_STARTED if waiting
                     else mavlink.MISSION_STATE_COMPLETE if mode is LeaderMode.DONE
                     else mavlink.MISSION_STATE_PAUSED if mode in _PAUSED
                     else mavlink.MISSION_STATE_ACTIVE)
        return VehicleStatus(
            t=nav.t, heading=nav.heading, yaw_rate=nav.yaw_rate, surge=nav.surge,
            position=position, position_sd=sd, gnss=gnss,
            throttle=0.5 * (abs(out.cmd_port) + abs(out.cmd_stbd)),
            link_ok=runner.links.states.get("vehicle", False),
            comm_fail_rate=fail, comm_errors=rep.errors,
            mission_seq=seq, mission_total=total, mission_state=state, values=values,
            depth=depth)

    def _follower_position(self, t: float, values: dict[str, float]
                           ) -> tuple[tuple[float, float] | None, float | None, float | None]:
        """(local NED position [m] or None, its 1-sigma [m], the modelled progress [m]);
        adds q_x, q_y, pos_sd to ``values``."""
        core = self.runner.core
        assert isinstance(core, Follower)
        s = core.progress.s(t) if core.progress is not None else None
        q = core.position_estimate(t)
        if q is None:
            return None, None, s
        values.update(q_x=q[0], q_y=q[1], pos_sd=q[2])
        cov = core.position_covariance(t)
        if cov is not None and all(math.isfinite(c) for c in cov):
            values.update(pos_sxx=cov[0], pos_sxy=cov[1], pos_syy=cov[2])
        ned = core.position_ned(t)
        return (None if ned is None else (ned[0], ned[1])), q[2], s

    def values(self, est: dict[str, float] | None) -> dict[str, float]:
        """The NAMED_VALUE_FLOAT values of this frame (see the module docstring)."""
        runner = self.runner
        st = runner.stats
        core = runner.core
        rep = runner.links.modem.report()
        vals: dict[str, float] = {}
        if isinstance(core, Follower):
            if est is not None:
                for k in FOLLOWER_VALUES:
                    vals[k] = est[k]
                rs = core.ranging.stats
                vals["rng_ok"] = rs.ok
                vals["rng_tout"] = rs.timeouts
                vals["rng_rej"] = rejected_ranges(core)
            for leader, m in core.measured_ranges().items():
                name, name_t = measured_names.names(leader)
                vals[name] = m.range
                vals[name_t] = m.t_mid
        else:
            vals["gamma"] = core.gamma
            vals["v_c"] = core.v_c
            vals["xtrack"] = core.cross_track
            vals["pings_ans"] = core.responder.pings_answered
            vals["radio_rx"] = st.radio_in
            vals["radio_tx"] = st.radio_out
            relay_values(core.heard, vals)  # the submerged followers, as heard
        vals["ac_rx"] = rep.packets_in
        vals["ac_tx"] = rep.packets_out
        vals["ac_err"] = rep.errors
        vals["late_tx"] = st.late_transmissions
        return vals


def relay_values(heard: HeardFollowers, vals: dict[str, float]) -> None:
    """Add to ``vals`` what a leader relays of the followers (``heard``, in the fleet's
    order): the first's under the unkeyed names, and with more than one follower every
    one's under its keyed names too, before them (so a ground station knows from the first
    burst whose the unkeyed ones are; :mod:`~medusa_onboard.links.gcs.relay_names`)."""
    keys: list[int | None] = [None] if len(heard.order) == 1 else [*heard.order, None]
    for key in keys:
        f = heard.first if key is None else heard.by_id[key]
        vals[relay_names.name("mode", key)] = f.code
        if f.heard is not None:
            vals[relay_names.name("heard", key)] = f.heard
        if f.depth is not None and f.depth_heard is not None:
            vals[relay_names.name("depth", key)] = f.depth  # relayed like its mode
            vals[relay_names.name("depth_t", key)] = f.depth_heard
