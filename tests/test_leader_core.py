"""The leader core's range reply: which heading it piggybacks (``piggyback``)."""

from __future__ import annotations

import math

import pytest

from medusa_onboard.acoustics.messages import HEADING_STEP, AcousticCodec, RangePing
from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.guidance.paths import Line, Path
from medusa_onboard.roles.core_io import NavSample
from medusa_onboard.roles.leader import Leader, LeaderCoreConfig

PATH_HEADING = math.radians(60.0)  # the centre path heads 060 deg
COMPASS = math.radians(71.0)  # the leader yawed 11 deg off it (path-following transient, crab)


def replied_heading(piggyback: str, ticked: bool = True) -> float:
    """The heading [rad] leader 2 (port, lateral -5 m) puts in its reply to a ping from
    the follower, after one control tick on its path (or none)."""
    far = (200.0 * math.cos(PATH_HEADING), 200.0 * math.sin(PATH_HEADING))
    leader = Leader(LeaderCoreConfig(piggyback=piggyback), 2, Path([Line((0.0, 0.0), far)]),
                    lateral=-5.0, v_d=0.5, neighbours=(3,))
    nav = NavSample(t=0.0, heading=COMPASS, yaw_rate=0.0, surge=0.5, x=40.0, y=60.0)
    leader.on_sensors(nav)
    if ticked:
        leader.tick(0.0)
        leader.tick(0.1)
    follower = AcousticCodec(1, known_systems=(2,))
    (tx,) = leader.on_packet(0.2, 0.2, follower.encode(RangePing(src=1, target=2, seq=7)))
    (reply,) = follower.decode(tx.build(tx.t_send))
    return reply.heading


@pytest.mark.parametrize(("piggyback", "expected"), [("heading", COMPASS), ("path", PATH_HEADING)])
def test_the_reply_carries_the_heading_asked_for(piggyback: str, expected: float) -> None:
    """'heading': the compass heading (the paper); 'path': the path's tangent at the
    leader's along-path point, whatever the leader's own heading; both to one byte."""
    got = replied_heading(piggyback)
    assert abs(wrap_pi(got - expected)) <= HEADING_STEP / 2 + 1e-12


def test_before_its_first_tick_a_path_leader_sends_its_compass_heading() -> None:
    """No along-path point yet: the compass heading is the best it has."""
    got = replied_heading("path", ticked=False)
    assert abs(wrap_pi(got - COMPASS)) <= HEADING_STEP / 2 + 1e-12


def _pair() -> tuple[Leader, Leader]:
    centre = Path([Line((0.0, 0.0), (500.0, 0.0))])
    cfg = LeaderCoreConfig()
    return (Leader(cfg, 2, centre, lateral=-5.0, v_d=0.5, neighbours=(3,)),
            Leader(cfg, 3, centre, lateral=5.0, v_d=0.5, neighbours=(2,)))


def _run_pair(leaders: tuple[Leader, Leader], t_end: float, hears: dict[int, int],
              t0: float = 0.0) -> float:
    """Tick both leaders at 10 Hz on their paths from ``t0`` to ``t_end`` [s] (still, on the
    common clock), delivering every radio message at once; every 4 s each leader in
    ``hears`` hears a follower ping with that status. Returns the end time."""
    follower = AcousticCodec(1, known_systems=(2, 3))
    t = t0
    while t < t_end - 1e-9:
        for ldr in leaders:
            ldr.on_sensors(NavSample(t=t, heading=0.0, yaw_rate=0.0, surge=0.0,
                                     x=10.0, y=5.0 if ldr.sysid == 3 else -5.0,
                                     common_offset=0.0))
        if round(t * 10) % 40 == 0:
            for ldr in leaders:
                if ldr.sysid in hears:
                    ping = RangePing(src=1, target=ldr.sysid, seq=0, status=hears[ldr.sysid])
                    ldr.on_packet(t, t, follower.encode(ping))
        outs = [ldr.tick(t) for ldr in leaders]
        for ldr, out in zip(leaders, outs, strict=True):
            for msg in out.radio:
                for other in leaders:
                    if other is not ldr:
                        other.on_radio(msg)
        t = round(t + 0.1, 6)
    return t


def test_the_leaders_pause_together_or_not_at_all() -> None:
    """One leader hearing the follower report lost (the other hearing it in formation)
    votes but does not stop; when both hear lost, both stop within a radio message; the
    vote is on the coordination messages."""
    from medusa_onboard.roles.leader_modes import LeaderMode
    from medusa_onboard.roles.modes import MODE_CODES, Mode

    lost, ok = MODE_CODES[Mode.LOST], MODE_CODES[Mode.IN_FORMATION]
    l2, l3 = pair = _pair()
    t = _run_pair(pair, 5.0, {2: ok, 3: ok})
    t = _run_pair(pair, 40.0, {2: lost, 3: ok}, t)
    assert l2.modes.vote and not l3.modes.vote
    assert l2.modes.mode is l3.modes.mode is LeaderMode.FOLLOWING
    t = _run_pair(pair, 70.0, {2: lost, 3: lost}, t)
    assert l2.modes.mode is l3.modes.mode is LeaderMode.PAUSED
    paused_at = [tr.t for ldr in pair for tr in ldr.drain_transitions()
                 if tr.new is LeaderMode.PAUSED]
    assert len(paused_at) == 2 and abs(paused_at[0] - paused_at[1]) <= 0.2
    _run_pair(pair, 80.0, {3: MODE_CODES[Mode.RECOVERING]}, t)  # only leader 3 hears it
    assert l2.modes.mode is l3.modes.mode is LeaderMode.FOLLOWING
