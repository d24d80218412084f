"""Ranging on the modems' own clocks, and a late reply that says how late it left.

A two-way range timed on the host clock carries every millisecond of host latency as
0.75 m of range; timed on the pinger's modem clock (synchronous instant messages), or
corrected by the lateness the leader's driver measured, it does not.
"""

from __future__ import annotations

import math

import pytest

from medusa_onboard.acoustics.messages import (
    LATE_STEP,
    LATE_UNKNOWN,
    AcousticCodec,
    RangePing,
    RangeReply,
    late_to_steps,
)
from medusa_onboard.acoustics.ranging import RangingConfig, RangingMaster, RangingResponder
from medusa_onboard.dialect import medusa as dialect
from medusa_onboard.guidance.paths import Line, Path
from medusa_onboard.roles.core_io import NavSample
from medusa_onboard.roles.leader import Leader, LeaderCoreConfig

CFG = RangingConfig(leaders=(2, 3), slot=2.0, turnaround=0.4, reply_timeout=1.9)
C = CFG.sound_speed
DIST = 13.0


def test_lateness_field_round_trips_to_10_us_and_costs_nothing_when_zero() -> None:
    leader, follower = AcousticCodec(2, (1,)), AcousticCodec(1, (2,))
    plain = leader.encode(RangeReply(2, 1, 7, 0.5))
    assert len(plain) == 15  # the paper's reply, byte for byte as long as before
    frame = leader.encode(RangeReply(2, 1, 8, 0.5, crab=0.01, late=0.012344))
    assert len(frame) == 18
    (got,) = follower.decode(frame)
    assert abs(got.late - 0.012344) <= LATE_STEP / 2
    # pymavlink reads our field as the dialect defines it
    mav = dialect.MAVLink(None)
    msg = mav.parse_char(frame)
    assert msg.get_type() == "MEDUSA_RANGE_REPLY" and msg.late == 1234
    (unknown,) = follower.decode(leader.encode(RangeReply(2, 1, 9, 0.5, late=math.inf)))
    assert unknown.late == math.inf
    assert late_to_steps(-1e-9) == 0 and late_to_steps(10.0) == LATE_UNKNOWN


def _master_and_ping(t: float) -> tuple[RangingMaster, RangePing]:
    m = RangingMaster(CFG, 1)
    ping = m.poll(t)
    assert ping is not None
    return m, ping


def test_modem_clock_range_ignores_host_latency_on_both_ends() -> None:
    """The pinger's modem stamps its send (T_tx) and the reply's reception (T_rx): the
    range comes from those alone, whatever the host instants say."""
    m, ping = _master_and_ping(10.0)
    modem0 = 5000.0  # the modem clock: its own epoch, unrelated to the vehicle clock
    m.on_transmitted(ping.seq, 10.0 + 0.031, t_tx_modem=modem0)  # host saw it 31 ms late
    responder = RangingResponder(CFG, ping.target)
    leader_modem_rx = 777.0  # the leader's modem clock is yet another one
    sched = responder.on_ping(10.0 + DIST / C + 0.044, ping, t_rx_modem=leader_modem_rx)
    assert sched is not None and sched.t_send_modem == pytest.approx(leader_modem_rx + 0.4)
    t_rx_modem = modem0 + 2 * DIST / C + CFG.turnaround  # exactly what the modems do
    reply = RangeReply(ping.target, 1, sched.seq, 0.0, late=sched.lateness(0.0, sched.t_send_modem))
    got = m.on_reply(10.0 + 0.4 + 2 * DIST / C + 0.049, reply, t_rx_modem=t_rx_modem)
    assert got is not None and got.range == pytest.approx(DIST, abs=1e-6)


def test_host_clock_range_takes_off_the_lateness_the_reply_reports() -> None:
    m, ping = _master_and_ping(10.0)
    m.on_transmitted(ping.seq, 10.0)
    sched = RangingResponder(CFG, ping.target).on_ping(10.0 + DIST / C, ping)
    assert sched is not None and sched.t_send_modem is None
    t_left = sched.t_send + 0.0173  # the leader's host sent it 17.3 ms late
    late = sched.lateness(t_left)
    reply = RangeReply(ping.target, 1, sched.seq, 0.0, late=late)
    got = m.on_reply(t_left + DIST / C, reply)
    assert got is not None and got.range == pytest.approx(DIST, abs=1e-9)
    # without the correction the same exchange is 13 m of range wrong
    m2, ping2 = _master_and_ping(10.0)
    m2.on_transmitted(ping2.seq, 10.0)
    wrong = m2.on_reply(t_left + DIST / C, RangeReply(ping2.target, 1, ping2.seq, 0.0))
    assert wrong is not None and wrong.range == pytest.approx(DIST + C * 0.0173 / 2)


def test_a_reply_whose_lateness_is_unknown_is_no_range() -> None:
    m, ping = _master_and_ping(0.0)
    m.on_transmitted(ping.seq, 0.0)
    reply = RangeReply(ping.target, 1, ping.seq, 0.0, late=math.inf)
    assert m.on_reply(0.4 + 2 * DIST / C, reply) is None
    assert m.stats.invalid == 1


def test_leader_core_schedules_on_the_modem_clock_and_reports_its_lateness() -> None:
    leader = Leader(LeaderCoreConfig(), 2, Path([Line((0.0, 0.0), (100.0, 0.0))]),
                    lateral=-5.0, v_d=0.5, neighbours=(3,))
    leader.on_sensors(NavSample(t=0.0, heading=0.3, yaw_rate=0.0, surge=0.5, x=0.0, y=-5.0))
    follower = AcousticCodec(1, known_systems=(2,))
    ping = follower.encode(RangePing(src=1, target=2, seq=3))
    (tx,) = leader.on_packet(0.3, 0.2, ping, t_rx_modem=61.25)
    assert tx.t_send == pytest.approx(0.6) and tx.t_send_modem == pytest.approx(61.65)
    (exact,) = follower.decode(tx.build(0.6 + 0.02, 61.65))  # the modem sent it on time
    assert exact.late == 0.0
    (tx2,) = leader.on_packet(2.3, 2.2, follower.encode(RangePing(src=1, target=2, seq=4)))
    (late,) = follower.decode(tx2.build(2.6 + 0.0051))  # a host-timed modem, 5.1 ms late
    assert abs(late.late - 0.0051) <= LATE_STEP / 2
