"""A leader's modes (:class:`LeaderModes`: waiting for a fix, following, paused for its
followers, done, abort), pure (no I/O, no clock; time is an argument), and the dialect's
codes and severities of any role's mode (:func:`mode_code`, :func:`severity_of`). The
follower's modes, whose reports drive a leader's pause, are :mod:`.modes`.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass

from medusa_onboard.roles.modes import MODE_CODES, MODE_OF_CODE, Mode, Transition


class LeaderMode(enum.Enum):
    """A leader's mode; the value is what logs carry."""

    WAITING = "waiting"  # no position fix yet: thrusters off
    FOLLOWING = "following"  # coordinated path following
    PAUSED = "paused"  # holding on the path while the follower is lost
    DONE = "done"  # end of the path: thrusters off
    ABORT = "abort"  # commanded: thrusters off for good


LEADER_MODE_CODES: dict[LeaderMode, int] = {m: i for i, m in enumerate(LeaderMode, start=1)}
"""LeaderMode -> MEDUSA_LEADER_MODE (1 waiting .. 4 done, 5 abort; 0 = not reported)."""

HOLD_COMMANDED = "hold commanded"
"""The reason of a leader's commanded pause (released only by :meth:`LeaderModes.resume`)."""

_PAUSE_FOR = frozenset({MODE_CODES[Mode.LOST], MODE_CODES[Mode.ABORT], MODE_CODES[Mode.HOLD]})
"""Follower modes in which it stands still: reported for pause_after, the leaders pause."""


@dataclass(frozen=True)
class FollowerReport:
    """One follower as a leader heard it: its system id, its last reported mode
    (MEDUSA_FOLLOWER_MODE code, 0 = never heard) and the time since any of its pings was
    last heard [s] (None = never)."""

    sysid: int
    code: int
    age: float | None


@dataclass(frozen=True)
class LeaderModeInputs:
    """What one leader update looks at: a position fix now, the end of the path reached,
    the follower's last reported mode (MEDUSA_FOLLOWER_MODE code, 0 = never heard) with
    the time since any of its pings was last heard [s] (None = never), and the other
    leader's pause vote as last heard over the radio (None = not heard recently: this
    leader decides alone). ``fleet``: every follower's report (the first is
    ``follower_code``, ``follower_age``); empty: that one follower only."""

    has_fix: bool
    done: bool
    follower_code: int
    follower_age: float | None
    partner_vote: bool | None = None
    fleet: tuple[FollowerReport, ...] = ()

    def reports(self) -> tuple[FollowerReport, ...]:
        return self.fleet or (FollowerReport(0, self.follower_code, self.follower_age),)


_DEGRADED = MODE_CODES[Mode.DEGRADED]


class LeaderModes:
    """A leader's state machine, pure (time is an argument). Starts in ``waiting``.

    - waiting -> following: a position fix.
    - following -> paused (only with ``pause``): this leader *votes* to pause, and the
      other leader votes too (or has not been heard recently). A leader votes while the
      follower has reported lost, abort or hold on every ping it heard for ``pause_after``
      s (it holds its heading that long before it stops: a short loss of the channel does
      not stop the formation), or degraded (one leader unheard) for ``pause_after_degraded``
      s (None: never; the follower holds still then), or no ping of it heard for
      ``silent_after`` s (a channel that died: its own report cannot arrive) once it was
      heard at all. With several followers (``LeaderModeInputs.fleet``) each has its own
      timers and any one of them lost is a vote (the formation waits for it; the reason
      names it). The vote travels
      on every coordination message (:attr:`vote`): one leader alone never stops, which
      would bend the triangle (on a lossy channel one leader can miss the pings that the
      other hears), and a leader whose own modem went deaf does not stop the formation.
    - paused -> following: this leader's vote ends (a ping heard from the follower again
      with another mode) or the other leader's does.
    - following, paused -> done: the end of the path (terminal).

    Commands: :meth:`hold` pauses (reason :data:`HOLD_COMMANDED`) until :meth:`resume`,
    whatever the follower reports; :meth:`abort` is terminal (``abort``); with ``started``
    False (``start_on_command``) waiting ends only after :meth:`start`.
    """

    def __init__(self, pause: bool, pause_after: float, silent_after: float,
                 started: bool = True, pause_after_degraded: float | None = None) -> None:
        self.pause = pause
        self.pause_after = pause_after
        self.silent_after = silent_after
        self.pause_after_degraded = pause_after_degraded
        self._degraded_since: dict[int, float] = {}  # follower: first ping reporting degraded [s]
        self.started = started
        self.held = False  # a commanded hold is on
        self._mode = LeaderMode.WAITING
        self._lost_since: dict[int, float] = {}  # follower: first ping reporting lost [s]
        self.vote = False
        """This leader finds the follower lost and votes to pause (sent to the other)."""

    @property
    def mode(self) -> LeaderMode:
        return self._mode

    def update(self, t: float, x: LeaderModeInputs) -> Transition | None:
        reports = x.reports()
        for r in reports:
            _since(self._lost_since, r.sysid, r.code in _PAUSE_FOR, t)
            _since(self._degraded_since, r.sysid, r.code == _DEGRADED, t)
        named = len(reports) > 1
        lost = next((why for why in (self._follower_lost(t, r, named) for r in reports)
                     if why is not None), None)
        self.vote = lost is not None and self._mode not in (LeaderMode.DONE, LeaderMode.ABORT)
        nxt = self._next(x, lost)
        if nxt is None:
            return None
        return self._enter(t, *nxt)

    def _enter(self, t: float, new: LeaderMode, reason: str) -> Transition:
        old, self._mode = self._mode, new
        return Transition(t, old, new, reason)

    def hold(self, t: float) -> Transition | None:
        """Commanded hold at ``t`` [s]: ``paused`` until :meth:`resume` (None when it
        changes no mode: already paused, or waiting, done, abort, where the thrusters are
        off anyway; the hold is kept for when waiting ends)."""
        if self._mode in (LeaderMode.DONE, LeaderMode.ABORT):
            return None
        self.held = True
        if self._mode is not LeaderMode.FOLLOWING:
            return None
        return self._enter(t, LeaderMode.PAUSED, HOLD_COMMANDED)

    def resume(self, t: float, reason: str) -> Transition | None:
        """Release the commanded hold at ``t`` [s]; paused -> following (the next update
        pauses again if the follower is lost)."""
        self.held = False
        if self._mode is not LeaderMode.PAUSED:
            return None
        return self._enter(t, LeaderMode.FOLLOWING, reason)

    def abort(self, t: float, reason: str) -> Transition | None:
        """Commanded abort at ``t`` [s] (terminal); None when already aborted."""
        if self._mode is LeaderMode.ABORT:
            return None
        return self._enter(t, LeaderMode.ABORT, reason)

    def _next(self, x: LeaderModeInputs, lost: str | None) -> tuple[LeaderMode, str] | None:
        mode = self._mode
        if mode in (LeaderMode.DONE, LeaderMode.ABORT):
            return None
        if mode is LeaderMode.WAITING:
            if not self.started:  # start_on_command: waiting for the start command
                return None
            return (LeaderMode.FOLLOWING, "position fix") if x.has_fix else None
        if self.held:  # commanded hold: paused until resume, whatever the follower says
            if x.done:
                return LeaderMode.DONE, "end of the path"
            return None if mode is LeaderMode.PAUSED else (LeaderMode.PAUSED, HOLD_COMMANDED)
        if x.done:
            return LeaderMode.DONE, "end of the path"
        if mode is LeaderMode.FOLLOWING and lost is not None and x.partner_vote is not False:
            return LeaderMode.PAUSED, lost + (" (both leaders)" if x.partner_vote else "")
        if mode is LeaderMode.PAUSED and lost is None:
            if x.fleet[1:]:
                return LeaderMode.FOLLOWING, "every follower heard again"
            heard = MODE_OF_CODE.get(x.follower_code)
            return LeaderMode.FOLLOWING, (f"follower {heard.value if heard else 'heard'} "
                                          "again")
        if mode is LeaderMode.PAUSED and x.partner_vote is False:
            return LeaderMode.FOLLOWING, "the other leader hears the follower"
        return None

    def _follower_lost(self, t: float, r: FollowerReport, named: bool) -> str | None:
        """Why follower ``r`` counts as lost at ``t`` [s] (None: it does not); ``named``:
        the reason names it (a fleet)."""
        if not self.pause or r.age is None:
            return None
        who = f"follower {r.sysid}" if named else "the follower"
        if r.age > self.silent_after:
            return f"no ping from {who} for {r.age:.1f} s"
        who = who.removeprefix("the ")
        since = self._lost_since.get(r.sysid)
        if since is not None and t - since >= self.pause_after:
            return f"{who} reports {MODE_OF_CODE[r.code].value} for {t - since:.1f} s"
        after = self.pause_after_degraded
        since = self._degraded_since.get(r.sysid)
        if after is not None and since is not None and t - since >= after:
            return f"{who} reports degraded (one leader unheard) for {t - since:.1f} s"
        return None


def _since(table: dict[int, float], key: int, on: bool, t: float) -> None:
    """Keep in ``table`` when ``key``'s condition began (``t`` [s]) while it is ``on``."""
    if not on:
        table.pop(key, None)
    elif key not in table:
        table[key] = t


def mode_code(mode: enum.Enum) -> int:
    """The dialect's code of a follower or leader mode (HEARTBEAT custom_mode)."""
    if isinstance(mode, Mode):
        return MODE_CODES[mode]
    assert isinstance(mode, LeaderMode)
    return LEADER_MODE_CODES[mode]


_SEVERITY = {Mode.LOST: 2, Mode.ABORT: 1, Mode.DEGRADED: 4, Mode.HOLD: 4,
             LeaderMode.PAUSED: 4, LeaderMode.ABORT: 1}


def severity_of(mode: enum.Enum) -> int:
    """MAV_SEVERITY of a change into ``mode``: ALERT (1) abort, CRITICAL (2) lost, WARNING
    (4) degraded, hold or paused, NOTICE (5) otherwise."""
    return _SEVERITY.get(mode, 5)
