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
