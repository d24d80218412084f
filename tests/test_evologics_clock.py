"""The host <-> modem clock map (evologics/clock_map.py): what it does with host latency
(always positive, heavy-tailed), drift, bad reads and a modem that restarts its clock.
The reads are benchmarks/evologics_clock.py's (its table: benchmarks/README.md)."""

from __future__ import annotations

import random
import sys
from pathlib import Path

import pytest

from medusa_onboard.links.modem.evologics.clock_map import ClockMap

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from evologics_clock import OFFSET, reads  # noqa: E402


def test_every_read_bounds_the_offset_and_the_map_keeps_within_them() -> None:
    for seed in range(50):
        cmap = ClockMap()
        for s in reads(random.Random(seed), 32, mean_latency=0.02, drift=0.0):
            assert cmap.add(*s)
        assert cmap.drift == pytest.approx(0.0, abs=1e-4) and cmap.restarts == 0
        lo, hi = cmap._bounds(1.0)  # the true line meets every read's bounds
        assert lo <= OFFSET <= hi and hi - lo < 0.02
        t = reads(random.Random(seed), 32, mean_latency=0.02, drift=0.0)[-1][0]
        assert abs(cmap.to_modem(t) - (OFFSET + t)) < 0.006  # the benchmark's worst, 20 ms
    assert cmap.to_host(cmap.to_modem(7.25)) == pytest.approx(7.25, abs=1e-9)


def test_drift_is_estimated_as_the_window_spans_more_time() -> None:
    cmap = ClockMap()
    samples = reads(random.Random(2), 32, mean_latency=0.002, drift=40e-6)
    cmap.add(*samples[0])
    assert cmap.drift == pytest.approx(0.0, abs=1e-9)  # one read: no rate to tell
    for s in samples[1:]:
        cmap.add(*s)
    assert cmap.drift == pytest.approx(40e-6, abs=10e-6)
    assert cmap.restarts == 0
    t = samples[-1][0] + 5.0
    assert abs(cmap.to_modem(t) - (OFFSET + (1 + 40e-6) * t)) < 2e-3


def test_impossible_reads_are_refused_and_a_restarted_modem_clock_starts_over() -> None:
    cmap = ClockMap()
    assert cmap.add(10.0, 10.02, 500.0)
    assert not cmap.add(11.0, 10.9, 501.0)  # answered before it was asked
    assert not cmap.add(11.0, 11.02, 499.9)  # the clock went back a little
    assert cmap.rejected == 2
    assert cmap.add(12.0, 12.02, 3.0)  # back by far more than a second: a restart
    assert len(cmap.samples) == 1 and cmap.to_modem(12.01) == pytest.approx(3.0)
    assert cmap.add(13.0, 13.02, 4.5)  # a step forward: no rate joins the two reads
    assert cmap.restarts == 1 and len(cmap.samples) == 1
    assert cmap.to_modem(13.01) == pytest.approx(4.5)
    cmap.reset()
    assert not cmap.known
