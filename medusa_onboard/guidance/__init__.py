"""Guidance of the leaders (paper Fig. 3, "path following" and "coordination"), and the
formation's progress along its plan as the follower sees it: pure.

``paths`` (line and arc segments, offset paths, the lawnmower), ``path_following``
(integral line-of-sight guidance), ``coordination`` (event-triggered coordination on the
path parameter gamma), ``path_progress`` (the formation's arc length on the planned path
from the piggybacked headings, for the follower's formation heading), ``slots`` (a
follower's slot in the formation, its formation errors and the slots' bounds).

No I/O and no clock. Imports: ``medusa_onboard.common`` only.
"""
