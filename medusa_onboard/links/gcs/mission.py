"""The formation's centre path as a MAVLink mission (read-only), and the progress along it.

Decision (issue 10): a ground station that asks for the mission (MISSION_REQUEST_LIST) gets
the plan's centre path as waypoints, so QGroundControl and MAVProxy draw it on the map:
the start of the path, then for each segment its end point (an arc also its middle, so
the drawing follows the turn), as MAV_CMD_NAV_WAYPOINT items in MAV_FRAME_GLOBAL_INT at
altitude 0. The mission cannot be changed over the link (MISSION_COUNT from a GCS, an
upload, is answered MISSION_ACK MAV_MISSION_DENIED): the plan is the mission file, the same
on the three vehicles. Geofence and rally requests get a count of 0.

MISSION_CURRENT's ``seq`` is the index of the next waypoint along the path at the
formation's progress (a leader: its centre-path parameter gamma; the follower: its modelled
progress), ``total`` the number of items.
"""

from __future__ import annotations

from bisect import bisect_right

from medusa_onboard.common.geo import LocalFrame
from medusa_onboard.guidance.paths import Arc, Path


class PathMission:
    """Waypoints of ``path`` (local NED metres) placed by ``frame`` (see the module doc)."""

    def __init__(self, path: Path, frame: LocalFrame) -> None:
        points = [(0.0, path.segments[0].start_point)]
        s0 = 0.0
        for seg in path.segments:
            if isinstance(seg, Arc):
                points.append((s0 + 0.5 * seg.length, seg.point_at(0.5 * seg.length)))
            s0 += seg.length
            points.append((s0, seg.end_point))
        self.s = [s for s, _ in points]  # arc length of each waypoint [m]
        self.latlon_e7 = [frame.to_latlon_e7(p[0], p[1]) for _, p in points]

    def __len__(self) -> int:
        return len(self.s)

    def seq_at(self, s: float) -> int:
        """Index of the next waypoint at arc length ``s`` [m] (the last one at the end)."""
        return min(len(self.s) - 1, bisect_right(self.s, s))
