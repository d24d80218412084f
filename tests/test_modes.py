"""The follower's mode state machine (medusa_onboard/roles/modes.py), by hand-chosen inputs.

A :class:`Scene` plays the follower's estimates: when each leader's last used range was,
the estimated errors and the estimator's sigma; it updates the machine at 10 Hz (tick k at
t = k / 10 s) and keeps the transitions. A leader "heard every 2 s" has a range used on the
ticks at 0, 2, 4, ... s, so the ages t - t_last on the ticks are multiples of 0.1 s and the
thresholds of the scenes' config (:data:`TIMING`: degraded_after 30 s, lost_after 60 s,
round numbers far apart, and the defaults in_formation_tol 3 m held 20 s,
leave_formation_tol 6 m, lost_sigma 10 m) fall on known ticks: an age of exactly 30.0 s is
not stale, 30.1 s is. Times in s, errors and sigmas in m.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import pytest

from medusa_onboard.roles.modes import (
    FollowerModeConfig,
    FollowerModes,
    Mode,
    ModeInputs,
    Transition,
)

W, A, IF, D, L, R, AB = (Mode.WAITING, Mode.ACQUIRING, Mode.IN_FORMATION, Mode.DEGRADED,
                         Mode.LOST, Mode.RECOVERING, Mode.ABORT)


TIMING = {"degraded_after": 30.0, "lost_after": 60.0}


@dataclass
class Scene:
    modes: FollowerModes = field(
        default_factory=lambda: FollowerModes(FollowerModeConfig(**TIMING)))
    t_last: dict[int, float | None] = field(default_factory=lambda: {2: None, 3: None})
    eps: float = 0.0  # estimated errors [m]
    delta: float = 0.0
    sigma: float | None = None  # estimator's position sigma [m]
    k: int = 0  # next tick (t = k / 10)
    log: list[Transition] = field(default_factory=list)

    @classmethod
    def of(cls, **cfg: object) -> Scene:
        return cls(modes=FollowerModes(FollowerModeConfig(**{**TIMING, **cfg})))

    @property
    def mode(self) -> Mode:
        return self.modes.mode

    def run(self, t_end: float, *leaders: int, every: float = 2.0) -> list[Transition]:
        """Update at 10 Hz up to and including ``t_end``, ``leaders`` heard on the ticks at
        whole multiples of ``every``; the transitions of this call."""
        n = len(self.log)
        period = round(every * 10)
        while self.k <= round(t_end * 10):
            t = self.k / 10.0
            if self.k % period == 0:
                self.t_last.update({i: t for i in leaders})
            ages = {i: None if tl is None else t - tl for i, tl in self.t_last.items()}
            tr = self.modes.update(t, ModeInputs(ages, self.sigma, self.eps, self.delta))
            if tr is not None:
                self.log.append(tr)
            self.k += 1
        return self.log[n:]


def modes_of(trs: list[Transition]) -> list[tuple[float, Mode, Mode]]:
    return [(tr.t, tr.old, tr.new) for tr in trs]


def in_formation(**cfg: object) -> Scene:
    """Both leaders heard every 2 s from 0 s with zero errors: acquiring at 0 s, in
    formation at 20.1 s (the hold counts from the first tick of acquiring); returns at
    t = 30 s, both last heard then."""
    sc = Scene.of(**cfg)
    assert modes_of(sc.run(30.0, 2, 3)) == [(0.0, W, A), (20.1, A, IF)]
    return sc


def lost_at_90(**cfg: object) -> Scene:
    """In formation, then nothing after 30 s: degraded at 60.1 s, lost at 90.1 s; returns
    at 100 s."""
    sc = in_formation(**cfg)
    assert modes_of(sc.run(100.0)) == [(60.1, IF, D), (90.1, D, L)]
    return sc
# --- the modes and the config ----------------------------------------------------------------


def test_mode_values_are_stable_lowercase_strings() -> None:
    assert [m.value for m in Mode] == ["waiting", "acquiring", "in_formation", "degraded",
                                       "lost", "recovering", "abort", "hold"]


def test_default_config_is_the_documented_one() -> None:
    c = FollowerModeConfig()
    assert (c.degraded_after, c.lost_after, c.lost_sigma) == (40.0, 12.0, 10.0)
    assert (c.in_formation_tol, c.in_formation_hold, c.leave_formation_tol) == (3.0, 20.0, 6.0)
    assert (c.degraded_speed_factor, c.lost_action, c.lost_speed) == (1.1, "coast", None)
    assert (c.lost_hold_max, c.reacquire_after, c.abort_after_lost) == (15.0, 60.0, math.inf)


@pytest.mark.parametrize("bad", [{"leave_formation_tol": 2.0}, {"degraded_speed_factor": 0.0},
                                 {"lost_action": "drift"}, {"lost_after": 0.0},
                                 {"unknown_key": 1.0}])
def test_bad_config_is_refused(bad: dict) -> None:
    with pytest.raises(ValueError):
        FollowerModeConfig(**bad)


# --- waiting, acquiring ---------------------------------------------------------------------


def test_waiting_without_any_range_for_ever() -> None:
    sc = Scene()
    assert sc.run(1000.0) == [] and sc.mode is W


def test_waiting_to_acquiring_on_the_first_range() -> None:
    sc = Scene()
    sc.run(4.9)
    (tr,) = sc.run(6.0, 3, every=1.0)
    assert (tr.t, tr.old, tr.new, tr.reason) == (5.0, W, A, "first range from leader 3")


def test_acquiring_to_in_formation_when_the_errors_are_held_within_tol() -> None:
    """Errors exactly at the tolerance count as within; the hold is in_formation_hold."""
    sc = Scene(eps=3.0, delta=-3.0)
    trs = sc.run(40.0, 2, 3)
    assert modes_of(trs) == [(0.0, W, A), (20.1, A, IF)]
    assert trs[0].reason == "first range from leader 2 and 3"
    assert trs[1].reason == "|eps_hat|, |delta_hat| within 3.0 m for 20.0 s"


@pytest.mark.parametrize("large", [{"eps": 3.5}, {"delta": -3.5}, {"eps": math.nan}])
def test_the_hold_timer_restarts_when_an_error_exceeds_tol(large: dict) -> None:
    """Errors small from 0.1 s, too large (or unknown) on the one tick at 15 s, small
    again: in formation 20 s after 15.1 s, not at 20.1 s."""
    sc = Scene()
    sc.run(14.9, 2, 3)
    for k, v in large.items():
        setattr(sc, k, v)
    assert sc.run(15.0, 2, 3) == []
    sc.eps = sc.delta = 0.0
    assert modes_of(sc.run(40.0, 2, 3)) == [(35.1, A, IF)]


def test_acquiring_to_degraded_when_a_leader_is_never_heard() -> None:
    """Leader 3 never answers: silent counted from the first range (0 s), degraded once
    that is more than degraded_after; never in formation, though the errors are zero."""
    sc = Scene()
    trs = sc.run(40.0, 2, every=4.0)
    assert modes_of(trs) == [(0.0, W, A), (30.1, A, D)]
    assert trs[1].reason == "no range from leader 3 for 30.1 s (none yet)"


def test_acquiring_to_lost_when_the_ranges_stop() -> None:
    sc = Scene(eps=5.0)  # never in formation
    sc.run(10.0, 2, 3)  # last heard at 10 s
    trs = sc.run(80.0)
    assert modes_of(trs) == [(40.1, A, D), (70.1, D, L)]
    assert trs[1].reason == "no range from either leader for 60.1 s"


# --- in formation, degraded -----------------------------------------------------------------


def test_in_formation_to_degraded_after_degraded_after() -> None:
    """Leader 3 last heard at 30 s, leader 2 still every 2 s: an age of 30.0 s at 60 s is
    not stale, 30.1 s at 60.1 s is."""
    sc = in_formation()
    assert sc.run(60.0, 2) == [] and sc.mode is IF
    (tr,) = sc.run(62.0, 2)
    assert (tr.t, tr.old, tr.new) == (60.1, IF, D)
    assert tr.reason == "no range from leader 3 for 30.1 s"


def test_degraded_to_in_formation_when_the_stale_leader_is_heard_again() -> None:
    """The errors stayed within tol through degraded: back in formation at once."""
    sc = in_formation()
    sc.run(69.9, 2)
    assert sc.mode is D
    (tr,) = sc.run(70.0, 2, 3)
    assert (tr.t, tr.old, tr.new) == (70.0, D, IF)
    assert tr.reason == "leader 3 heard again, |eps_hat|, |delta_hat| within 3.0 m for 20.0 s"


def test_degraded_to_recovering_when_heard_again_with_large_errors() -> None:
    """delta grew to 4 m while degraded: the hold restarted, so the leader heard again
    gives recovering, and in formation 20 s after delta is small again."""
    sc = in_formation()
    sc.run(65.0, 2)
    assert sc.mode is D
    sc.delta = 4.0
    sc.run(69.9, 2)
    (tr,) = sc.run(70.0, 2, 3)
    assert (tr.t, tr.old, tr.new) == (70.0, D, R)
    assert tr.reason == "leader 3 heard again, not yet in formation"
    sc.delta = 0.0
    assert modes_of(sc.run(100.0, 2, 3)) == [(90.1, R, IF)]


def test_in_formation_to_acquiring_above_leave_formation_tol() -> None:
    """Between in_formation_tol and leave_formation_tol the mode stays; above, it goes."""
    sc = in_formation()
    sc.eps = 5.9
    assert sc.run(40.0, 2, 3) == []
    sc.eps = -6.5
    (tr,) = sc.run(42.0, 2, 3)
    assert (tr.t, tr.old, tr.new) == (40.1, IF, A)
    assert tr.reason == "|eps_hat| 6.5 m, |delta_hat| 0.0 m: above 6.0 m"


# --- lost, recovering -------------------------------------------------------------------------


def test_lost_only_after_lost_after() -> None:
    """Nothing after 30 s: degraded first, lost only once both ages exceed 60 s (90.1 s)."""
    sc = in_formation()
    assert modes_of(sc.run(90.0)) == [(60.1, IF, D)]
    (tr,) = sc.run(90.1)
    assert (tr.old, tr.new, tr.reason) == (D, L, "no range from either leader for 60.1 s")


def test_lost_when_the_estimators_sigma_is_too_large_and_back() -> None:
    sc = in_formation()
    sc.sigma = 10.0  # at the bound: fine
    assert sc.run(40.0, 2, 3) == []
    sc.sigma = 12.5
    (tr,) = sc.run(42.0, 2, 3)
    assert (tr.t, tr.old, tr.new) == (40.1, IF, L)
    assert tr.reason == "position sigma 12.5 m above 10.0 m"
    sc.sigma = 2.0
    (tr,) = sc.run(44.0, 2, 3)
    assert (tr.t, tr.old, tr.new) == (42.1, L, R)
    assert tr.reason == "range from leader 2 again (0.1 s old), position sigma 2.0 m"


def test_no_sigma_no_sigma_check() -> None:
    """sigma None (the per-leader range filters): only the range ages make it lost."""
    sc = in_formation()
    assert sc.run(100.0, 2, 3) == [] and sc.mode is IF


def test_lost_stays_lost_without_ranges() -> None:
    sc = lost_at_90()
    assert sc.run(5000.0) == [] and sc.mode is L


def test_recovering_after_lost_when_a_range_comes_back() -> None:
    """One range of leader 2 after lost: recovering; leader 3, not heard since 30 s, is
    counted silent from the recovery only (no degraded at once); the hold restarted on
    entering lost, so in formation 20 s after the recovery."""
    sc = lost_at_90()
    sc.run(119.9)
    (tr,) = sc.run(120.0, 2)
    assert (tr.t, tr.old, tr.new) == (120.0, L, R)
    assert tr.reason == "range from leader 2 again (0.0 s old)"
    assert modes_of(sc.run(150.0, 2, 3)) == [(140.1, R, IF)]


def test_in_formation_needs_both_leaders_heard_since_the_recovery() -> None:
    """After lost, zero errors for 30 s with leader 2 only are not in formation; leader 3
    heard again (hold long met) is."""
    sc = lost_at_90()
    sc.run(119.9)
    assert modes_of(sc.run(149.9, 2)) == [(120.0, L, R)]
    assert modes_of(sc.run(150.0, 2, 3)) == [(150.0, R, IF)]


def test_recovering_to_degraded_when_the_other_leader_stays_silent() -> None:
    sc = lost_at_90()
    sc.run(119.9)
    sc.eps = 4.0  # not in formation
    trs = sc.run(160.0, 2)
    assert modes_of(trs) == [(120.0, L, R), (150.1, R, D)]
    assert trs[1].reason == "no range from leader 3 for 30.1 s (last one 120.1 s ago)"


def test_recovering_to_lost() -> None:
    sc = lost_at_90()
    sc.run(119.9)
    sc.eps = 4.0
    sc.run(120.0, 2, 3)
    trs = sc.run(200.0)
    assert modes_of(trs) == [(150.1, R, D), (180.1, D, L)]
    assert trs[0].reason == ("no range from leader 2 for 30.1 s; "
                             "no range from leader 3 for 30.1 s")


# --- abort ------------------------------------------------------------------------------------


def test_lost_to_abort_after_abort_after_lost() -> None:
    sc = lost_at_90(abort_after_lost=100.0)
    assert sc.run(190.1) == [] and sc.mode is L  # 100.0 s lost: not more than the limit
    (tr,) = sc.run(190.2)
    assert (tr.old, tr.new, tr.reason) == (L, AB, "lost for 100.1 s")


SCENES: dict[Mode, Callable[[], Scene]] = {
    W: Scene,
    A: lambda: _then(Scene(eps=5.0), 10.0, 2, 3),
    IF: in_formation,
    D: lambda: _then(in_formation(), 70.0),
    L: lost_at_90,
    R: lambda: _then(lost_at_90(), 120.0, 2),
}


def _then(sc: Scene, t_end: float, *leaders: int) -> Scene:
    sc.run(t_end, *leaders)
    return sc


@pytest.mark.parametrize("mode", list(SCENES), ids=lambda m: m.value)
def test_external_abort_from_any_mode(mode: Mode) -> None:
    sc = SCENES[mode]()
    assert sc.mode is mode
    tr = sc.modes.abort(130.0, "operator abort")
    assert tr == Transition(130.0, mode, AB, "operator abort")
    assert sc.mode is AB


def test_abort_is_terminal() -> None:
    """Nothing leaves abort: fresh ranges and small errors, no ranges, a second abort."""
    sc = in_formation()
    sc.modes.abort(30.0, "operator abort")
    assert sc.run(200.0, 2, 3) == [] and sc.run(500.0) == []
    assert sc.modes.abort(500.0, "again") is None
    assert sc.mode is AB


# --- the leaders ---------------------------------------------------------------------------

from medusa_onboard.roles.leader_modes import (  # noqa: E402
    LEADER_MODE_CODES,
    LeaderMode,
    LeaderModeInputs,
    LeaderModes,
    mode_code,
)
from medusa_onboard.roles.modes import MODE_CODES  # noqa: E402

LOST_CODE, OK_CODE = MODE_CODES[Mode.LOST], MODE_CODES[Mode.IN_FORMATION]


def _lm(t: float, lm: LeaderModes, code: int = OK_CODE, age: float | None = 1.0,
        fix: bool = True, done: bool = False, partner: bool | None = None
        ) -> Transition | None:
    return lm.update(t, LeaderModeInputs(fix, done, code, age, partner))


def test_mode_codes_are_the_dialects() -> None:
    from medusa_onboard.dialect import medusa as d

    assert MODE_CODES[Mode.WAITING] == d.MEDUSA_FOLLOWER_MODE_WAITING
    assert MODE_CODES[Mode.LOST] == d.MEDUSA_FOLLOWER_MODE_LOST
    assert MODE_CODES[Mode.ABORT] == d.MEDUSA_FOLLOWER_MODE_ABORT
    assert LEADER_MODE_CODES[LeaderMode.PAUSED] == d.MEDUSA_LEADER_MODE_PAUSED
    assert mode_code(LeaderMode.DONE) == d.MEDUSA_LEADER_MODE_DONE
    assert MODE_CODES[Mode.HOLD] == d.MEDUSA_FOLLOWER_MODE_HOLD == 8
    assert mode_code(LeaderMode.ABORT) == d.MEDUSA_LEADER_MODE_ABORT == 5


def test_leader_waits_for_a_fix_then_follows() -> None:
    lm = LeaderModes(True, 15.0, 30.0)
    assert _lm(0.0, lm, fix=False) is None and lm.mode is LeaderMode.WAITING
    tr = _lm(0.1, lm)
    assert (tr.old, tr.new, tr.reason) == (LeaderMode.WAITING, LeaderMode.FOLLOWING,
                                           "position fix")


def test_leader_pauses_once_the_follower_reported_lost_for_pause_after() -> None:
    lm = LeaderModes(True, 15.0, 30.0)
    _lm(0.0, lm)
    assert _lm(10.0, lm, LOST_CODE) is None  # first lost report
    assert _lm(24.9, lm, LOST_CODE) is None
    tr = _lm(25.0, lm, LOST_CODE)
    assert tr.new is LeaderMode.PAUSED and tr.reason == "follower reports lost for 15.0 s"
    tr = _lm(40.0, lm, MODE_CODES[Mode.RECOVERING])
    assert (tr.new, tr.reason) == (LeaderMode.FOLLOWING, "follower recovering again")


def test_a_short_lost_report_does_not_pause() -> None:
    lm = LeaderModes(True, 15.0, 30.0)
    _lm(0.0, lm)
    _lm(10.0, lm, LOST_CODE)
    assert _lm(20.0, lm, OK_CODE) is None  # the episode ended
    assert _lm(30.0, lm, LOST_CODE) is None  # a new one starts its own clock
    assert _lm(44.9, lm, LOST_CODE) is None and lm.mode is LeaderMode.FOLLOWING


def test_leader_pauses_when_the_follower_falls_silent_and_never_without_pause() -> None:
    lm = LeaderModes(True, 15.0, 30.0)
    _lm(0.0, lm, age=None)
    assert _lm(100.0, lm, 0, age=None) is None  # never heard: nothing to miss
    tr = _lm(131.0, lm, OK_CODE, age=30.1)
    assert tr.new is LeaderMode.PAUSED and tr.reason == "no ping from the follower for 30.1 s"
    off = LeaderModes(False, 15.0, 30.0)
    _lm(0.0, off)
    assert _lm(100.0, off, LOST_CODE, age=99.0) is None and off.mode is LeaderMode.FOLLOWING


def test_leader_done_is_terminal() -> None:
    lm = LeaderModes(True, 15.0, 30.0)
    _lm(0.0, lm)
    assert _lm(5.0, lm, done=True).new is LeaderMode.DONE
    assert _lm(6.0, lm, LOST_CODE, age=1e6) is None and lm.mode is LeaderMode.DONE


def test_leaders_pause_together_or_not_at_all() -> None:
    """The vote: a leader that finds the follower lost waits for the other's vote; one that
    has not heard the other decides alone; either one's vote ending resumes both."""
    lm = LeaderModes(True, 15.0, 30.0)
    _lm(0.0, lm)
    _lm(10.0, lm, LOST_CODE, partner=False)
    assert _lm(25.0, lm, LOST_CODE, partner=False) is None  # it votes, the other does not
    assert lm.vote and lm.mode is LeaderMode.FOLLOWING
    tr = _lm(26.0, lm, LOST_CODE, partner=True)
    assert tr.new is LeaderMode.PAUSED and tr.reason.endswith("(both leaders)")
    tr = _lm(30.0, lm, LOST_CODE, partner=False)  # the other hears the follower again
    assert (tr.new, tr.reason) == (LeaderMode.FOLLOWING, "the other leader hears the follower")
    assert lm.vote  # its own view has not changed
    alone = LeaderModes(True, 15.0, 30.0)
    _lm(0.0, alone)
    _lm(10.0, alone, LOST_CODE)
    assert _lm(25.0, alone, LOST_CODE, partner=None).new is LeaderMode.PAUSED  # not heard
    assert _lm(30.0, alone, OK_CODE, partner=True).new is LeaderMode.FOLLOWING
    assert not alone.vote


def test_a_deaf_leader_votes_but_never_pauses_the_formation_alone() -> None:
    """A leader whose own modem hears nothing counts the follower silent; the other leader
    hears it in formation and votes no: nobody stops."""
    deaf = LeaderModes(True, 15.0, 30.0)
    _lm(0.0, deaf)
    assert _lm(40.0, deaf, OK_CODE, age=40.0, partner=False) is None
    assert deaf.vote and deaf.mode is LeaderMode.FOLLOWING
