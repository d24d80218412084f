"""What the daemon tells the ground station (GCS link: :mod:`medusa_onboard.links.telemetry`).

:meth:`GcsFeed.heartbeat_loop` sends a HEARTBEAT every ``heartbeat_period`` s of wall time:
STANDBY before the first control frame, ACTIVE while the vehicle link is up, CRITICAL when
it is down, armed while the thrusters are commanded; :meth:`GcsFeed.power_off` sends the
last one (POWEROFF, disarmed) at stop. :meth:`GcsFeed.publish` is called after every frame
and, at the link's ``stream_rate`` [Hz of vehicle time], sends ATTITUDE, GLOBAL_POSITION_INT
(leaders) and NAMED_VALUE_FLOAT values (names of at most 10 characters):

- follower: ``z2_hat``, ``z3_hat`` [m], ``eps_hat``, ``delta_hat`` [m], ``psi_f_hat`` [rad],
  ``v_ref`` [m/s], ``xi``, and the counts ``rng_ok``, ``rng_tout``, ``rng_rej``;
- leaders: ``gamma`` [m], ``v_c`` [m/s], ``xtrack`` [m], ``pings_ans``, ``radio_rx``,
  ``radio_tx``, and the follower's mode as its pings report it, ``f_mode``
  (MEDUSA_FOLLOWER_MODE, 0 = not heard) and ``f_heard`` (vehicle time of its last ping
  heard [s]): how the submerged vehicle's mode reaches the shore;
- both: the acoustic counts ``ac_rx``, ``ac_tx``, ``ac_err`` and ``late_tx``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging

from medusa_onboard.daemon.frame import FrameRunner
from medusa_onboard.daemon.logs import DAEMON_LOGGER
from medusa_onboard.daemon.role_core import rejected_ranges
from medusa_onboard.links.telemetry import ACTIVE, CRITICAL, POWEROFF, STANDBY, GcsLink
from medusa_onboard.roles.core_io import NavSample
from medusa_onboard.roles.follower import Follower

log = logging.getLogger(DAEMON_LOGGER)

FOLLOWER_VALUES = ("z2_hat", "z3_hat", "eps_hat", "delta_hat", "psi_f_hat", "v_ref", "xi")
"""The follower's estimates sent as NAMED_VALUE_FLOAT (keys of ``Follower.estimates``)."""


class GcsFeed:
    """Heartbeats and telemetry of ``runner``'s vehicle on ``gcs`` (see the module doc)."""

    def __init__(self, gcs: GcsLink, runner: FrameRunner, heartbeat_period: float) -> None:
        self.gcs = gcs
        self.runner = runner
        self.period = heartbeat_period  # s of wall time

    def state(self) -> int:
        """MAV_STATE of the HEARTBEAT (see the module docstring)."""
        if self.runner.stats.frames == 0:
            return STANDBY
        return ACTIVE if self.runner.links.states.get("vehicle", False) else CRITICAL

    async def heartbeat_loop(self) -> None:
        """Send a HEARTBEAT every period until cancelled (a failure is logged, not raised)."""
        gcs = self.gcs
        while True:
            try:
                gcs.armed = self.runner.armed
                gcs.heartbeat(self.state())
            except Exception:
                log.exception("gcs heartbeat failed", extra={"event": "error"})
            await asyncio.sleep(self.period)

    def power_off(self) -> None:
        """The last HEARTBEAT: disarmed, POWEROFF (never raises)."""
        with contextlib.suppress(Exception):
            self.gcs.armed = False
            self.gcs.heartbeat(POWEROFF)

    def publish(self, nav: NavSample, est: dict[str, float] | None) -> None:
        """After the frame at ``nav.t``: the telemetry, if a burst is due at that time;
        ``est`` is the follower's ``estimates(nav.t)`` (None for a leader)."""
        gcs = self.gcs
        if gcs.due(nav.t):
            gcs.armed = self.runner.armed
            gcs.publish(nav.t, nav, self.values(est))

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
        else:
            vals["gamma"] = core.gamma
            vals["v_c"] = core.v_c
            vals["xtrack"] = core.cross_track
            vals["pings_ans"] = core.responder.pings_answered
            vals["radio_rx"] = st.radio_in
            vals["radio_tx"] = st.radio_out
            vals["f_mode"] = core.follower_code  # the submerged follower's mode, relayed
            if core.follower_heard is not None:
                vals["f_heard"] = core.follower_heard
        vals["ac_rx"] = rep.packets_in
        vals["ac_tx"] = rep.packets_out
        vals["ac_err"] = rep.errors
        vals["late_tx"] = st.late_transmissions
        return vals
