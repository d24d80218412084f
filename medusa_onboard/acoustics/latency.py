"""Calibrating a host-timed modem link's latency from ranges at a known distance.

A modem without a clock of its own (the transparent serial modem, a modem behind CAN) is
dated by the host: a packet's reception start is the read that brought its first byte
minus ``rx_latency``, a transmission starts ``tx_latency`` after the first byte written.
Whatever of those the configuration gets wrong goes into every range: with the pinger's
and the replier's errors e [s] (positive = the driver dates a reception later, or a
transmission earlier, than it happened),

    r_measured - r_true = c (e_rx,follower + e_rx,leader - e_tx,follower - e_tx,leader) / 2

One byte of first-byte delay at 500 bit/s is 16 ms: 12 m of range on each end left at the
default ``rx_latency = 0``. The ranges see only the sum, so the procedure is: put the
follower's transducer at a tape-measured distance from a leader's (on the dock, both at the
same depth), run the daemons for a few minutes (every ranging cycle is a sample; the
follower writes them to ``ranges.csv``), and fit the mean excess. With the same modem on
both ends each takes half: add ``bias / c`` to both ``rx_latency`` (the fit's
``per_end``); a leader on a modem-clock modem (EvoLogics) has no host error, and the
follower takes all of it (``total``).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class LatencyFit:
    """Result of :func:`fit_latency` for one leader's ranges.

    n          ranges used
    bias       mean measured minus true range [m]
    spread     sample standard deviation of the excess [m] (the channel's range noise)
    bias_sigma standard error of ``bias`` [m]
    total      the latency error sum the bias means, 2 bias / c [s]
    per_end    half of it [s]: what to add to ``rx_latency`` on each of two like modems
    """

    n: int
    bias: float
    spread: float
    bias_sigma: float
    total: float
    per_end: float


def fit_latency(ranges: Sequence[float], true_range: float, sound_speed: float,
                outlier: float = 5.0) -> LatencyFit:
    """Fit the latency error from ``ranges`` [m] measured at ``true_range`` [m] with the
    sound speed [m/s] the daemons use. Ranges more than ``outlier`` [m] from the median
    are multipath and left out. ValueError with fewer than 2 ranges left."""
    if not (math.isfinite(true_range) and true_range > 0.0):
        raise ValueError(f"true range must be a positive distance, got {true_range!r}")
    good = sorted(r for r in ranges if math.isfinite(r))
    if not good:
        raise ValueError("no ranges")
    median = good[len(good) // 2]
    kept = [r - true_range for r in good if abs(r - median) <= outlier]
    n = len(kept)
    if n < 2:
        raise ValueError(f"{n} range(s) within {outlier} m of the median: need at least 2")
    bias = sum(kept) / n
    spread = math.sqrt(sum((e - bias) ** 2 for e in kept) / (n - 1))
    total = 2.0 * bias / sound_speed
    return LatencyFit(n, bias, spread, spread / math.sqrt(n), total, total / 2.0)
