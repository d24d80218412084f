"""Estimation (paper Fig. 3, the "range filters" and "heading estimator" blocks): pure.

``range_filter`` (hybrid constant-velocity Kalman filters that turn 4 s acoustic ranges into
continuous ones; also the angle-wrapped heading filter), ``outlier`` (the sliding-window
outlier filter), ``heading_estimator`` (the range-only formation heading of paper II-D),
``joint`` (an EKF of the follower's position relative to the leaders from both leaders'
ranges and its own motion, with a one-sided gate; the alternative to the first two),
``slant`` (slant ranges under water: the horizontal side, its sigma, a slot's geometry),
``owtt`` (an EKF of the position and the clock's offset and drift from one-way
pseudo-ranges and two-way ranges).

No I/O and no clock: time is an argument. Imports: ``medusa_onboard.common`` only.
"""
