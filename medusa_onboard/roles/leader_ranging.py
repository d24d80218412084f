"""The leader's side of ``ranging.scheme`` (:mod:`medusa_onboard.acoustics.scheme_config`).

* ``tdma``: today's :class:`~medusa_onboard.acoustics.ranging.RangingResponder`, unchanged:
  a ping addressed to this leader is answered after the fixed turnaround.
* ``broadcast``: a ping addressed to every leader (``target_system`` 0,
  :data:`~medusa_onboard.acoustics.messages.BROADCAST`) is answered after this leader's
  own delay (:meth:`~medusa_onboard.acoustics.schemes.ReplyTiming.reply_for`), so the
  leaders' replies reach the follower one after the other; a ping addressed to one leader
  only is not answered (a tdma follower in a broadcast mission is a configuration error
  the plan refuses).
* ``owtt``: the same answer to a follower's two-way ping (in its status slot), and the
  leader's own scheduled frame (:class:`~medusa_onboard.acoustics.messages.LeaderFrame`)
  at the start of each of its slots on the common clock (GNSS time, ``t + common_offset``;
  world time in SITL): :meth:`LeaderRanging.due_frames`. A status frame (``target_system``
  the follower's own id) is answered by nobody; the leader core still hears the
  follower's mode and depth on it.

Time: ``t_rx`` and the replies' instants are on the vehicle clock (as the responder's);
the schedule is on the common clock, turned into the vehicle clock with the sample's
``common_offset`` [s].
"""

from __future__ import annotations

from collections.abc import Sequence

from medusa_onboard.acoustics.messages import BROADCAST, RangePing
from medusa_onboard.acoustics.ranging import RangingResponder, ScheduledReply
from medusa_onboard.acoustics.scheme_config import RangingPlan

FRAME_LOOKAHEAD = 0.5
"""[s] a frame is queued once its slot starts within this of the tick (the shell holds a
timed transmission until its instant); more than one control period of 0.1 s."""


class LeaderRanging:
    """What leader ``own_id`` answers and sends under ``plan.scheme``; the counters
    (``pings_answered``, ``pings_ignored``) are the responder's for every scheme."""

    def __init__(self, plan: RangingPlan, own_id: int, followers: Sequence[int]) -> None:
        self.scheme = plan.scheme
        self.own_id = own_id
        self.followers = tuple(followers)
        self.tdma = RangingResponder(plan, own_id, self.followers)
        self.owtt = plan.with_followers(self.followers).owtt
        self.timing = self.owtt.timing if self.scheme == "owtt" else plan.broadcast.timing
        self.pings_answered = 0
        self.pings_ignored = 0
        self.frames_queued = 0
        self._next_n: int | None = None  # the first slot not yet queued

    def on_ping(self, t_rx: float, ping: RangePing, t_rx_modem: float | None = None
                ) -> ScheduledReply | None:
        """The reply to a ping whose reception started at ``t_rx`` [s, vehicle clock], or
        None (not ours to answer; a status frame)."""
        if self.scheme == "tdma":
            sched = self.tdma.on_ping(t_rx, ping, t_rx_modem)
            self.pings_answered = self.tdma.pings_answered
            self.pings_ignored = self.tdma.pings_ignored
            return sched
        if ping.target != BROADCAST or ping.src not in self.followers:
            self.pings_ignored += 1
            return None
        self.pings_answered += 1
        return self.timing.reply_for(self.own_id, t_rx, ping.src, ping.seq, t_rx_modem)

    def due_frames(self, t_raw: float, common_offset: float | None) -> list[tuple[int, float]]:
        """``owtt``: the slots ``n`` of this leader that start within
        :data:`FRAME_LOOKAHEAD` of ``t_raw`` [s, vehicle clock] and are not queued yet,
        each with its start on the vehicle clock [s]; none before GNSS time
        (``common_offset`` None) or under another scheme. A slot that started already
        (a late tick) is skipped, never sent late: its frame would date a wrong range."""
        if self.scheme != "owtt" or common_offset is None:
            return []
        t_common = t_raw + common_offset
        n, t_n = self.owtt.next_leader_slot(t_common, self.own_id)
        if self._next_n is not None and n < self._next_n:
            n = self._next_n
            t_n = self.owtt.leader_slot_time(n)
        out = []
        while t_n <= t_common + FRAME_LOOKAHEAD:
            out.append((n, t_n - common_offset))
            n, t_n = self.owtt.next_leader_slot(t_n + 1e-6, self.own_id)
        if out:
            self._next_n = out[-1][0] + 1
            self.frames_queued += len(out)
        return out
