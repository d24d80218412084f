"""Event-triggered coordination of the leaders on the centre-path parameter (REFERENCE.md 4).

The coordination variable ``gamma`` [m] is the arc length along the *centre* path, shared by
both leaders. A leader on the path offset by ``l`` from the centre gets its ``gamma`` from its
own projection: ``PathFollowingOutput.gamma_base`` (its own path's arc length converted to the
centre path's with :meth:`medusa_onboard.guidance.paths.Path.to_base`, i.e. the centre-path
parameter of the point on the same normal line). Equal ``gamma`` = both leaders on one normal of the
centre path = the segment joining them perpendicular to their velocities.

Coordination law (DSOR style, after Ribeiro, MSc thesis, IST 2011):

    v_c = -k * tanh(gamma_i - mean_j gamma_hat_j),   gamma_hat_j(t) = gamma_j + v_d (t - t_j),

where ``(gamma_j, t_j)`` is the last value received from neighbour ``j`` and the time the
neighbour stamped it with. Every time here (``t`` of :meth:`Coordinator.step`, the stamps
sent and received) is on the *common clock* the leaders share (simulated time in SITL, GNSS
time on hardware: see :class:`medusa_onboard.roles.core_io.NavSample`); a prediction
compares a neighbour's stamp with our own time, so leaders on different clocks settle
``v_d`` times their clock difference apart. Each leader tracks the centre-path speed
``v_d + v_c``, i.e. surge reference
``(v_d + v_c) * speed_scale`` on its offset path (see
:mod:`medusa_onboard.guidance.path_following`).

Event trigger: a leader broadcasts its ``gamma`` when the prediction its neighbours hold of
it, ``gamma_b + v_d (t - t_b)`` from its own last broadcast ``(gamma_b, t_b)``, is off by more
than ``c0 + c1 exp(-alpha (t - t_start))``, with ``t_start`` the time of the first
:meth:`Coordinator.step`. It also broadcasts on its first step, and (a safeguard against
lost packets, which the trigger alone cannot see) whenever ``refresh_period`` seconds have
passed since its last broadcast. Messages go over the surface radio (UDP), not acoustics.

Which message is held, per neighbour (:meth:`Coordinator.on_broadcast`): the first one; then
a message stamped at or after the held one replaces it; one stamped before it by at most
``reorder_window`` is a datagram the network reordered or duplicated and is dropped
(counted in ``dropped``); one stamped before it by *more* than ``reorder_window`` means that
the neighbour's clock went back, which on a common clock only a restart on a clock that is
not the common one, or a correction of the neighbour's time, can do: it replaces the held one
(counted in ``restarts``) rather than having the neighbour ignored for the rest of the
mission. A datagram delayed by longer than the window and accepted this way does little
harm: on the common clock its prediction ``gamma_j + v_d (t - t_j)`` is still right, only
older, and the next message replaces it.

Stamps off our own clock (issue 10). Before any of the above, a message stamped more than
``future_window`` after our own time (that of our last :meth:`Coordinator.step`), or more
than ``max_age`` before it, is refused (counted in ``future`` / ``stale``); messages held
before the first step are judged at it. On a common clock a stamp can be ahead of our time
only by the two leaders' clock disagreement and one control period, and behind it by the
radio's delay: anything further is a forged frame or a wrong clock. Without the bounds,
one forged message stamped far ahead was held as the neighbour's (prediction minus 10^13
m, ``v_c`` saturated until the neighbour's next message: a ~0.6 m swing, measured in
``tests/test_coordination.py``), and a neighbour whose clock was wrong by an hour drove
both leaders apart at ``2 k`` for the rest of the mission (each predicted the other 1800 m
away); now neither is used, each leader goes on at ``v_d`` and the counters show why. So
the restart rule above takes a neighbour whose clock went back by more than
``reorder_window`` and at most ``max_age``; one restarted on its own clock since start (far
behind ours) is refused as stale, as is the rest of that clock's stamps (the leaders need
the common clock: issue 9).

Units: metres, seconds, m/s. Pure and deterministic: time is an argument.
"""

from __future__ import annotations

import math
from collections.abc import Collection

from pydantic import Field

from medusa_onboard.common.config import Model


class CoordinationGains(Model):
    """Gains of :class:`Coordinator` (defaults: DSOR's simulation values)."""

    k: float = Field(1.0, gt=0, description="correction speed gain = largest |v_c| [m/s]")
    c0: float = Field(0.001, ge=0, description="steady broadcast threshold [m]")
    c1: float = Field(5.0, ge=0, description="initial extra broadcast threshold [m]")
    alpha: float = Field(1.0, ge=0, description="decay rate of the extra threshold [1/s]")
    refresh_period: float = Field(
        10.0,
        gt=0,
        allow_inf_nan=True,  # its documented inf; nan fails gt
        description="broadcast at least this often [s] so that a lost message is repaired "
        "(inf = pure event triggering)",
    )
    reorder_window: float = Field(
        2.0,
        ge=0,
        description="a neighbour's message stamped before the one held by at most this much "
        "[s] is a reordered datagram and dropped; by more, the neighbour's clock went back "
        "(it restarted): the message is taken",
    )
    future_window: float = Field(
        1.0,
        ge=0,
        description="a neighbour's message stamped more than this after our own time [s] is "
        "refused: on a common clock a stamp is ahead of ours only by the leaders' clock "
        "disagreement (GNSS: ms; NTP hosts: ~20 ms) plus one control period (0.1 s), so 1 s "
        "refuses forged and wrong-clock stamps while costing at most v_d x 1 s = 0.5 m "
        "along the path for a clock error it lets through",
    )
    max_age: float = Field(
        10.0,
        gt=0,
        description="a neighbour's message stamped more than this before our own time [s] "
        "when it arrives is refused: the radio delays a datagram by well under a second "
        "(the missions' relay: 0.05 s), so an older stamp is on another clock; 10 s is the "
        "refresh period, a lost-and-repaired message's age",
    )


class Coordinator:
    """Event-triggered consensus on the centre-path parameter for one leader.

    ``own_id`` is this vehicle's system id, ``neighbours`` the ids whose broadcasts count,
    ``v_d`` [m/s] the desired formation speed along the centre path.
    """

    def __init__(
        self, own_id: int, neighbours: Collection[int], gains: CoordinationGains, v_d: float
    ) -> None:
        if own_id in neighbours:
            raise ValueError("a vehicle cannot be its own neighbour")
        self.own_id = own_id
        self.neighbours = frozenset(neighbours)
        self.v_d = v_d
        self.set_gains(gains)
        self._t_now: float | None = None  # our own time at the last step [s, common]
        self._heard: dict[int, tuple[float, float]] = {}  # src -> (gamma_j, t_j)
        self._t_start: float | None = None
        self._b_gamma = 0.0
        self._b_t = 0.0
        self.broadcasts = 0
        """Number of broadcasts requested so far."""
        self.last_error = 0.0
        """Last coordination error ``gamma_i - mean_j gamma_hat_j`` [m] (0 before any news)."""
        self.dropped = 0
        """Neighbours' messages dropped as reordered (older than the held one, within the
        reorder window)."""
        self.restarts = 0
        """Neighbours' messages taken although older than the held one by more than the
        reorder window (the neighbour's clock went back: a restart)."""
        self.future = 0
        """Neighbours' messages refused: stamped more than ``future_window`` after our time."""
        self.stale = 0
        """Neighbours' messages refused: stamped more than ``max_age`` before our time."""

    def set_gains(self, gains: CoordinationGains) -> None:
        """Tuning from now on (a parameter set); the neighbours' state is kept."""
        self.gains = gains
        self._k = gains.k
        self._c0 = gains.c0
        self._c1 = gains.c1
        self._alpha = gains.alpha
        self._refresh = gains.refresh_period
        self._reorder = gains.reorder_window
        self._ahead = gains.future_window
        self._behind = gains.max_age

    def _off_our_clock(self, t: float, now: float) -> bool:
        """True (and counted) if stamp ``t`` is outside ``[now - max_age, now +
        future_window]``."""
        if t > now + self._ahead:
            self.future += 1
            return True
        if t < now - self._behind:
            self.stale += 1
            return True
        return False

    def on_broadcast(self, t: float, src: int, gamma: float) -> bool:
        """Neighbour ``src``'s ``gamma`` [m] stamped ``t`` [s, common clock]; other sources
        are ignored. Off our own time by more than ``future_window`` / ``max_age``: refused;
        older than the held message by at most ``reorder_window``: dropped; by more: taken
        as the neighbour's restart (module docstring). Returns whether it was taken."""
        if src not in self.neighbours:
            return False
        if self._t_now is not None and self._off_our_clock(t, self._t_now):
            return False
        held = self._heard.get(src)
        if held is not None and t < held[1]:
            if held[1] - t <= self._reorder:
                self.dropped += 1
                return False
            self.restarts += 1
        self._heard[src] = (gamma, t)
        return True

    def predicted(self, t: float, src: int) -> float | None:
        """Prediction [m] of neighbour ``src``'s gamma at ``t`` [s, common clock] (``None`` if
        never heard)."""
        held = self._heard.get(src)
        if held is None:
            return None
        return held[0] + self.v_d * (t - held[1])

    def threshold(self, t: float) -> float:
        """Broadcast threshold [m] at time ``t``."""
        t0 = self._t_start if self._t_start is not None else t
        return self._c0 + self._c1 * math.exp(-self._alpha * (t - t0))

    def step(self, t: float, gamma: float, force: bool = False) -> tuple[float, bool]:
        """Own centre-path parameter ``gamma`` [m] at ``t`` [s, common clock] ->
        ``(v_c [m/s], broadcast)``.

        When ``broadcast`` is true (always with ``force``: the caller has news of its own
        for the neighbours), the caller sends ``gamma`` stamped ``t`` to the neighbours now.
        """
        heard = self._heard
        if self._t_now is None:  # what was heard before our first step, judged now
            for src in [j for j, (_, t_j) in heard.items() if self._off_our_clock(t_j, t)]:
                del heard[src]
        self._t_now = t
        if heard:
            v_d = self.v_d
            acc = 0.0
            for g_j, t_j in heard.values():
                acc += g_j + v_d * (t - t_j)
            err = gamma - acc / len(heard)
            self.last_error = err
            v_c = -self._k * math.tanh(err)
        else:
            v_c = 0.0
        if self._t_start is None:
            self._t_start = t
            send = True
        else:
            dt = t - self._b_t
            thr = self._c0 + self._c1 * math.exp(-self._alpha * (t - self._t_start))
            send = (force or abs(gamma - self._b_gamma - self.v_d * dt) > thr
                    or dt >= self._refresh)
        if send:
            self._b_gamma = gamma
            self._b_t = t
            self.broadcasts += 1
        return v_c, send
