"""Guidance of the leaders (paper Fig. 3, "path following" and "coordination"): pure.

``paths`` (line and arc segments, offset paths, the lawnmower), ``path_following``
(integral line-of-sight guidance), ``coordination`` (event-triggered coordination on the
path parameter gamma).

No I/O and no clock. Imports: ``medusa_onboard.common`` only.
"""
