"""Faults from the mission file (sitl/faults.py) in the in-process simulator: validation,
the kinds the world applies, and the refusal of the process kinds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from medusa_onboard.acoustics.messages import AcousticCodec, RangeReply, byte_to_heading
from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.common.config import ConfigError
from sitl.cli import main
from sitl.faults import Fault, Faults
from sitl.mission import load_mission
from sitl.results.metrics import true_errors
from sitl.simulate import simulate_mission
from sitl.world import corrupt_reply_heading

SHORT = {"duration": 200.0}


def _with_faults(tmp_path, body: str):
    f = tmp_path / "m.toml"
    f.write_text('extends = "' + str(_missions() / "paper_lawnmower_improved.toml") + '"\n'
                 'name = "faulty"\nduration = 200.0\n' + body)
    return f


def _missions():
    from pathlib import Path

    return Path(__file__).resolve().parent.parent / "configs" / "missions"


@pytest.mark.parametrize("body, key", [
    ('[[faults]]\nkind = "modem_silent"\nstart = 10.0\n', "faults.0"),  # no target
    ('[[faults]]\nkind = "loss_burst"\ntarget = 2\nstart = 10.0\n', "faults.0"),
    ('[[faults]]\nkind = "loss_burst"\nstart = 10.0\nend = 5.0\n', "faults.0"),
    ('[[faults]]\nkind = "heading_corrupt"\ntarget = 1\nstart = 10.0\n', "faults.0"),
    ('[[faults]]\nkind = "clock_jump"\ntarget = 2\nstart = 10.0\nend = 20.0\n', "faults.0"),
    ('[[faults]]\nkind = "earthquake"\nstart = 10.0\n', "faults.0.kind"),
])
def test_a_bad_fault_is_refused_naming_file_and_key(tmp_path, body, key) -> None:
    f = _with_faults(tmp_path, body)
    with pytest.raises(ConfigError) as e:
        load_mission(f)
    assert str(f) in str(e.value) and key in str(e.value)


def test_simulate_refuses_the_process_faults_with_exit_2(tmp_path, capsys) -> None:
    f = _with_faults(tmp_path, '[[faults]]\nkind = "kill"\ntarget = 1\nstart = 50.0\n')
    assert main(["simulate", str(f), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "kill" in capsys.readouterr().err


def test_fault_windows() -> None:
    fs = Faults([Fault(kind="modem_silent", target=2, start=10.0, end=20.0),
                 Fault(kind="outlier_storm", start=5.0, outlier_prob=0.7),
                 Fault(kind="clock_jump", target=3, start=30.0, clock_offset=12.5)])
    assert not fs.silent(9.99, 2) and fs.silent(10.0, 2) and not fs.silent(20.0, 2)
    assert not fs.silent(15.0, 3)
    assert fs.outlier_prob(4.0) is None and fs.outlier_prob(1e6) == 0.7
    assert fs.clock_offset(29.0, 3) == 0.0 and fs.clock_offset(31.0, 3) == 12.5


def test_corrupted_reply_heading_is_off_by_the_offset_with_a_valid_crc() -> None:
    leader, follower = AcousticCodec(2, [1]), AcousticCodec(1, [2])
    for h in (0.0, 1.0, -2.5):  # 0: the heading byte truncated away on the wire
        frame = leader.encode(RangeReply(2, 1, 7, h))
        (got,) = follower.decode(corrupt_reply_heading(frame, math.radians(90.0)))
        assert abs(wrap_pi(got.heading - byte_to_heading(round(h / (2 * math.pi / 256)) % 256)
                           - math.pi / 2)) < 1e-9
        assert got.seq == 7


def _ranges_in(r, a: float, b: float, leader: int | None = None) -> int:
    rg = r.ranges
    sel = (rg["t"] >= a) & (rg["t"] < b)
    if leader is not None:
        sel &= rg["leader"] == leader
    return int(sel.sum())


def test_loss_burst_loses_every_frame_and_the_follower_goes_lost_then_recovers(tmp_path):
    f = _with_faults(tmp_path, '[[faults]]\nkind = "loss_burst"\nstart = 60.0\nend = 120.0\n')
    r = simulate_mission(str(f), seed=1)
    assert _ranges_in(r, 60.5, 120.0) == 0 and _ranges_in(r, 130.0, 200.0) > 10
    follower = [(t, m) for t, s, m, _ in r.modes if s == 1]
    lost = [t for t, m in follower if m == "lost"]
    assert lost and 60.0 < lost[0] <= 75.0
    assert any(m == "recovering" and t > 120.0 for t, m in follower)


def test_one_silent_modem_silences_only_that_leader(tmp_path):
    f = _with_faults(tmp_path, '[[faults]]\nkind = "modem_silent"\ntarget = 2\nstart = 60.0\n'
                               'end = 100.0\n')
    r = simulate_mission(str(f), seed=1)
    assert _ranges_in(r, 60.5, 100.0, leader=2) == 0
    assert _ranges_in(r, 60.5, 100.0, leader=3) >= 3
    assert _ranges_in(r, 110.0, 200.0, leader=2) >= 3


def test_an_outlier_storm_lengthens_most_ranges_in_its_window(tmp_path):
    f = _with_faults(tmp_path, '[[faults]]\nkind = "outlier_storm"\nstart = 60.0\nend = 120.0\n'
                               'outlier_prob = 0.9\n')
    r = simulate_mission(str(f), seed=1)
    rg = r.ranges
    win = (rg["t"] > 61.0) & (rg["t"] < 119.0)
    assert np.mean(rg["outlier"][win] > 0) > 0.6
    assert np.mean(rg["outlier"][~win] > 0) < 0.1


def test_a_clock_jump_of_the_follower_is_a_gap_it_recovers_from(tmp_path):
    """The follower's clock steps 30 s ahead at 100 s: on its clock no range came for 30 s,
    so it reports lost at once, recovers on the next range and is back in formation (from
    ground truth) a minute later; its ranges are timed on its own clock, so they stay true."""
    f = _with_faults(tmp_path, '[[faults]]\nkind = "clock_jump"\ntarget = 1\nstart = 100.0\n'
                               'clock_offset = 30.0\n')
    r = simulate_mission(str(f), seed=1)
    follower = [(t, m) for t, s, m, _ in r.modes if s == 1]
    assert [m for t, m in follower if 100.0 <= t < 160.0][:2] == ["lost", "recovering"]
    eps, delta = true_errors(r.truth, 13.0)
    late = r.truth["t"] > 160.0
    assert np.abs(eps[late]).max() < 3.0 and np.abs(delta[late]).max() < 3.0
