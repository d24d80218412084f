"""Path geometry: segments, the paper's lawnmower, projection, offsets, the TOML section and
its validation (degenerate segments are configuration errors, exit code 2)."""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import tomllib
import warnings

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pydantic import ValidationError

from medusa_onboard.common.config import ConfigError, validate
from medusa_onboard.guidance.paths import (
    Arc,
    LawnmowerConfig,
    Line,
    Path,
    PathConfig,
    lawnmower,
    path_from_config,
)
from sitl.mission import load_mission

D = 13.0


def paper_path() -> Path:
    return lawnmower((120.0, 120.0), -math.pi / 2, 120.0, 60.0, 3, "left")


def paper_path_right() -> Path:
    return lawnmower((120.0, 120.0), -math.pi / 2, 120.0, 60.0, 3, "right")


PAPER = paper_path()


def close(a: tuple[float, float], b: tuple[float, float], tol: float = 1e-9) -> bool:
    return math.hypot(a[0] - b[0], a[1] - b[1]) <= tol


def angle_close(a: float, b: float, tol: float = 1e-9) -> bool:
    return abs(math.remainder(a - b, 2 * math.pi)) <= tol


# --- segments ----------------------------------------------------------------------------


def test_line_geometry_in_ned() -> None:
    p = Path([Line((0.0, 0.0), (0.0, 10.0))])  # due east
    assert p.length == pytest.approx(10.0)
    assert close(p.point(4.0), (0.0, 4.0))
    assert angle_close(p.heading(4.0), math.pi / 2)
    assert p.curvature(4.0) == 0.0
    assert close(p.point(-5.0), (0.0, 0.0)) and close(p.point(50.0), (0.0, 10.0))  # clamped


def test_arc_conventions_clockwise_and_anticlockwise() -> None:
    # start north of the centre, a clockwise quarter: moves east first, ends east of the centre
    cw = Path([Arc((0.0, 0.0), 10.0, 0.0, math.pi / 2)])
    assert cw.length == pytest.approx(10.0 * math.pi / 2)
    assert close(cw.point(0.0), (10.0, 0.0))
    assert angle_close(cw.heading(0.0), math.pi / 2)
    assert close(cw.point(cw.length), (0.0, 10.0))
    assert angle_close(cw.heading(cw.length), math.pi)
    assert cw.curvature(1.0) == pytest.approx(0.1)  # + = turning to starboard
    ccw = Path([Arc((0.0, 0.0), 10.0, 0.0, -math.pi / 2)])
    assert angle_close(ccw.heading(0.0), -math.pi / 2)  # moves west first
    assert close(ccw.point(ccw.length), (0.0, -10.0))
    assert ccw.curvature(1.0) == pytest.approx(-0.1)


def test_invalid_segments_and_discontinuity_rejected() -> None:
    with pytest.raises(ValueError):
        Line((1.0, 1.0), (1.0, 1.0))
    with pytest.raises(ValueError):
        Arc((0.0, 0.0), 0.0, 0.0, 1.0)
    with pytest.raises(ValueError):
        Arc((0.0, 0.0), 1.0, 0.0, 0.0)
    with pytest.raises(ValueError):
        Path([])
    with pytest.raises(ValueError, match="segment 1"):
        Path([Line((0.0, 0.0), (10.0, 0.0)), Line((10.0, 0.001), (20.0, 0.0))])
    Path([Line((0.0, 0.0), (10.0, 0.0)), Line((10.0, 5e-7), (20.0, 0.0))])  # within 1e-6 m


def test_corner_warns_and_cannot_be_offset() -> None:
    with pytest.warns(UserWarning, match="heading jumps"):
        p = Path([Line((0.0, 0.0), (10.0, 0.0)), Line((10.0, 0.0), (10.0, 10.0))])
    assert not p.smooth
    with pytest.raises(ValueError, match="smooth"):
        p.offset(1.0)


# --- the paper's mission -------------------------------------------------------------------


def test_paper_lawnmower_goes_south_inside_the_box() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a lawnmower is tangent-continuous
        p = paper_path()
    assert p.smooth
    assert p.length == pytest.approx(3 * 120.0 + 2 * math.pi * 30.0)
    # leg 1: x = 120, y from 120 to 0, heading west
    assert close(p.point(0.0), (120.0, 120.0))
    assert close(p.point(120.0), (120.0, 0.0), 1e-9)
    assert angle_close(p.heading(60.0), -math.pi / 2)
    # first half circle turns left (south), centre (90, 0), bulges to y = -30
    assert p.curvature(121.0) == pytest.approx(-1 / 30)
    assert close(p.point(120.0 + 15.0 * math.pi), (90.0, -30.0), 1e-9)
    # leg 2: x = 60, y from 0 to 120, heading east
    s2 = 120.0 + 30.0 * math.pi
    assert close(p.point(s2), (60.0, 0.0), 1e-9)
    assert close(p.point(s2 + 120.0), (60.0, 120.0), 1e-9)
    assert angle_close(p.heading(s2 + 60.0), math.pi / 2)
    # second half circle turns right, leg 3: x = 0, y from 120 to 0, heading west
    assert p.curvature(s2 + 121.0) == pytest.approx(1 / 30)
    s3 = s2 + 120.0 + 30.0 * math.pi
    assert close(p.point(s3), (0.0, 120.0), 1e-9)
    assert close(p.point(p.length), (0.0, 0.0), 1e-9)
    # legs sweep the 120 m x 120 m box southwards; the turns stay within its north-south extent
    xs = [p.point(p.length * k / 2000)[0] for k in range(2001)]
    assert min(xs) >= -1e-9 and max(xs) <= 120.0 + 1e-9
    # the other turn direction would leave the box to the north
    assert paper_path_right().point(paper_path_right().length)[0] == pytest.approx(240.0)


def test_lawnmower_arguments_checked() -> None:
    with pytest.raises(ValueError):
        lawnmower((0.0, 0.0), 0.0, 100.0, 20.0, 2, "up")
    with pytest.raises(ValueError):
        lawnmower((0.0, 0.0), 0.0, -1.0, 20.0, 2)
    single = lawnmower((0.0, 0.0), 0.0, 50.0, 20.0, 1)
    assert len(single.segments) == 1 and single.length == pytest.approx(50.0)


# --- projection ----------------------------------------------------------------------------


def starboard(p: Path, s: float) -> tuple[float, float]:
    h = p.heading(s)
    return -math.sin(h), math.cos(h)


@settings(max_examples=300, deadline=None)
@given(st.floats(0.0, 1.0), st.floats(-25.0, 25.0))
def test_project_recovers_s_and_lateral(frac: float, lat: float) -> None:
    p = PAPER
    s = frac * p.length
    (x, y), (nx, ny) = p.point(s), starboard(p, s)
    q = (x + lat * nx, y + lat * ny)
    s_g, e_g = p.project(q)
    assert s_g == pytest.approx(s, abs=1e-6)
    assert e_g == pytest.approx(lat, abs=1e-6)
    s_l, e_l = p.project(q, s_hint=s + 7.0, window=20.0)  # local search, off-centre hint
    assert s_l == pytest.approx(s, abs=1e-6) and e_l == pytest.approx(lat, abs=1e-6)


def test_project_sign_and_ends() -> None:
    p = PAPER
    s, e = p.project((100.0, 60.0))  # 20 m south of leg 1 (heading west): port
    assert s == pytest.approx(60.0) and e == pytest.approx(-20.0)
    _, e = p.project((125.0, -10.0))  # outside the first (left) turn: starboard
    assert e == pytest.approx(math.hypot(35.0, 10.0) - 30.0)
    s, e = p.project((125.0, 130.0))  # before the start: s = 0, cross-track of the extension
    assert s == 0.0 and e == pytest.approx(5.0)
    s, e = p.project((-3.0, -10.0))  # past the end (leg 3 heads west): 3 m south = port
    assert s == pytest.approx(p.length) and e == pytest.approx(-3.0)


def test_local_projection_stays_on_its_leg() -> None:
    p = PAPER
    q = (91.0, 60.0)  # 29 m from leg 1 (x = 120), 31 m from leg 2 (x = 60)
    s_global, _ = p.project(q)
    assert s_global == pytest.approx(60.0)
    s2_mid = 120.0 + 30.0 * math.pi + 60.0
    s_local, e_local = p.project((89.0, 60.0), s_hint=s2_mid, window=20.0)  # closer to leg 1
    assert s_local == pytest.approx(s2_mid) and e_local == pytest.approx(-29.0)
    # a hint outside the path searches at the nearer end
    s_end, _ = p.project((0.0, 5.0), s_hint=p.length + 100.0, window=20.0)
    assert s_end == pytest.approx(p.length)


# --- offsets -------------------------------------------------------------------------------


def test_offset_lawnmower_radii_and_lengths() -> None:
    port = PAPER.offset(-D / 2)  # leader 2
    stbd = PAPER.offset(+D / 2)  # leader 3
    assert [getattr(g, "radius", None) for g in port.segments] == [None, 23.5, None, 36.5, None]
    assert [getattr(g, "radius", None) for g in stbd.segments] == [None, 36.5, None, 23.5, None]
    assert port.length == pytest.approx(stbd.length) == pytest.approx(PAPER.length)
    assert port.base is PAPER and port.lateral == -D / 2
    # heading west, port is south (smaller x), starboard north (larger x)
    assert close(port.point(10.0), (113.5, 110.0)) and close(stbd.point(10.0), (126.5, 110.0))
    with pytest.raises(ValueError, match="collapses"):
        PAPER.offset(-31.0)
    again = port.offset(+D)  # offsetting an offset keeps the original base
    assert again.base is PAPER and again.lateral == pytest.approx(D / 2)


def test_port_offset_start_point() -> None:
    port = PAPER.offset(-D / 2)
    # first leg heads west from (120, 120); port of west is south (smaller x)
    assert close(port.point(0.0), (113.5, 120.0))


@settings(max_examples=200, deadline=None)
@given(st.floats(0.0, 1.0), st.sampled_from([-D / 2, D / 2]))
def test_offset_points_lie_on_the_base_normal(frac: float, lat: float) -> None:
    off = PAPER.offset(lat)
    s = frac * off.length
    sb = off.to_base(s)
    assert off.from_base(sb) == pytest.approx(s, abs=1e-9)
    (bx, by), (nx, ny) = PAPER.point(sb), starboard(PAPER, sb)
    assert close(off.point(s), (bx + lat * nx, by + lat * ny), 1e-6)
    assert angle_close(off.heading(s), PAPER.heading(sb), 1e-9)
    # projecting the offset point onto the centre path gives the same parameter
    s_c, e_c = PAPER.project(off.point(s))
    assert s_c == pytest.approx(sb, abs=1e-6) and e_c == pytest.approx(lat, abs=1e-6)


def test_speed_scale_on_the_half_circles() -> None:
    port, stbd = PAPER.offset(-D / 2), PAPER.offset(D / 2)
    s_turn1 = port.from_base(120.0 + 10.0)  # first turn, left: port leader inside
    assert port.speed_scale(s_turn1) == pytest.approx(23.5 / 30.0)
    assert stbd.speed_scale(stbd.from_base(130.0)) == pytest.approx(36.5 / 30.0)
    s_turn2 = 120.0 + 30.0 * math.pi + 130.0  # second turn, right: port leader outside
    assert port.speed_scale(port.from_base(s_turn2)) == pytest.approx(36.5 / 30.0)
    assert port.speed_scale(port.from_base(50.0)) == 1.0
    assert PAPER.speed_scale(130.0) == 1.0
    # the scale is the ratio of segment lengths
    assert port.segments[1].length / PAPER.segments[1].length == pytest.approx(23.5 / 30.0)


# --- configuration -------------------------------------------------------------------------


def test_config_default_lawnmower_is_the_paper_mission() -> None:
    p = path_from_config(PathConfig(lawnmower=LawnmowerConfig()))
    assert p.length == pytest.approx(PAPER.length)
    for s in (0.0, 100.0, 250.0, 400.0, p.length):
        assert close(p.point(s), PAPER.point(s), 1e-9)


def test_config_from_toml_segments() -> None:
    text = """
[path]
segments = [
  {type = "line", start = [0.0, 0.0], end = [0.0, 50.0]},
  {type = "arc", center = [10.0, 50.0], radius = 10.0, start_deg = 180.0, sweep_deg = -180.0},
  {type = "line", start = [20.0, 50.0], end = [20.0, 0.0]},
]
"""
    cfg = validate(PathConfig, tomllib.loads(text)["path"], "mission.toml")
    p = path_from_config(cfg)
    assert p.smooth and p.length == pytest.approx(100.0 + 10.0 * math.pi)
    assert p.curvature(55.0) == pytest.approx(-0.1)  # heading east, turning left (north)
    assert close(p.point(p.length), (20.0, 0.0), 1e-9)


def test_config_rejects_bad_sections() -> None:
    with pytest.raises(ValidationError):
        PathConfig()
    with pytest.raises(ValidationError):
        PathConfig(lawnmower=LawnmowerConfig(), segments=[])
    with pytest.raises(ValidationError):
        PathConfig(segments=[])
    with pytest.raises(ConfigError, match="lawnmower.spacing"):
        validate(PathConfig, {"lawnmower": {"spacing": -1.0}}, "m.toml")
    with pytest.raises(ConfigError, match="lawnmower.leg_lenght"):
        validate(PathConfig, {"lawnmower": {"leg_lenght": 100.0}}, "m.toml")
    with pytest.raises(ConfigError, match="segments.0"):
        validate(PathConfig, {"segments": [{"type": "spline"}]}, "m.toml")


# --- degenerate segments are configuration errors --------------------------------------------


def test_degenerate_segments_rejected_when_built() -> None:
    nan = math.nan
    with pytest.raises(ValueError, match="zero length"):
        Line((1.0, 1.0), (1.0, 1.0 + 1e-7))  # shorter than MIN_SEGMENT_LENGTH = 1e-6 m
    with pytest.raises(ValueError, match="start_north must be finite"):
        Line((nan, 0.0), (10.0, 0.0))
    with pytest.raises(ValueError, match="end_east must be finite"):
        Line((0.0, 0.0), (10.0, math.inf))
    with pytest.raises(ValueError, match="center_east must be finite"):
        Arc((0.0, nan), 10.0, 0.0, 1.0)
    with pytest.raises(ValueError, match="sweep must be finite"):
        Arc((0.0, 0.0), 10.0, 0.0, nan)
    with pytest.raises(ValueError, match="arc of zero length"):
        Arc((0.0, 0.0), 10.0, 0.0, 1e-8)  # 0.1 um of arc
    Line((0.0, 0.0), (0.0, 2e-6))  # short but not degenerate


SEGMENT = {"type": "line", "start": [0.0, 0.0], "end": [0.0, 50.0]}
ARC = {"type": "arc", "center": [10.0, 50.0], "radius": 10.0, "start_deg": 180.0,
       "sweep_deg": -180.0}


@pytest.mark.parametrize(
    ("segment", "key", "reason"),
    [
        ({**SEGMENT, "end": [0.0, 0.0]}, "segments.1.line", "zero length"),
        ({**SEGMENT, "start": [math.nan, 0.0]}, "segments.1.line.start.0", "finite"),
        ({**ARC, "sweep_deg": 0.0}, "segments.1.arc", "sweep"),
        ({**ARC, "radius": 0.0}, "segments.1.arc.radius", "greater than 0"),
        ({**ARC, "radius": math.nan}, "segments.1.arc.radius", "finite"),
        ({**ARC, "radius": math.inf}, "segments.1.arc.radius", "finite"),
        ({**ARC, "start_deg": math.nan}, "segments.1.arc.start_deg", "finite"),
    ],
)
def test_config_rejects_degenerate_segments_naming_the_key(
    segment: dict, key: str, reason: str
) -> None:
    with pytest.raises(ConfigError, match=reason) as e:
        validate(PathConfig, {"segments": [SEGMENT, segment]}, "m.toml")
    assert e.value.key == key and e.value.file == "m.toml"


def test_config_rejects_a_non_finite_lawnmower() -> None:
    with pytest.raises(ConfigError) as e:
        validate(PathConfig, {"lawnmower": {"leg_length": math.inf}}, "m.toml")
    assert e.value.key == "lawnmower.leg_length"


ZERO_LINE_MISSION = """
name = "zero"
[path]
segments = [
  {type = "line", start = [0.0, 0.0], end = [0.0, 50.0]},
  {type = "line", start = [0.0, 50.0], end = [0.0, 50.0]},
]
"""


def test_load_mission_turns_a_zero_length_line_into_a_config_error(tmp_path) -> None:
    f = tmp_path / "zero.toml"
    f.write_text(ZERO_LINE_MISSION)
    with pytest.raises(ConfigError, match="zero length") as e:
        load_mission(f)
    assert e.value.file == str(f) and e.value.key == "path.segments.1.line"
    f.write_text(ZERO_LINE_MISSION.replace("end = [0.0, 50.0]}", "end = [0.0, nan]}", 1))
    with pytest.raises(ConfigError, match="finite") as e:
        load_mission(f)
    assert e.value.key == "path.segments.0.line.end.1"


def test_cli_exits_2_on_a_zero_length_line(tmp_path) -> None:
    f = tmp_path / "zero.toml"
    f.write_text(ZERO_LINE_MISSION)
    exe = shutil.which("medusa-sitl")
    cmd = [exe] if exe else [sys.executable, "-m", "sitl.cli"]
    p = subprocess.run([*cmd, "simulate", str(f), "--out", str(tmp_path / "o"), "--quiet"],
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, p.stdout + p.stderr
    assert str(f) in p.stderr and "path.segments.1.line" in p.stderr
    assert "zero length" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "o").exists()


PATH_MISSION = """
name = "shape"
[formation]
d = 13.0
[path]
segments = [{segments}]
"""


@pytest.mark.parametrize(
    ("segments", "reason"),
    [
        ('{type = "line", start = [0.0, 0.0], end = [100.0, 0.0]}, '
         '{type = "line", start = [105.0, 0.0], end = [200.0, 0.0]}', "5 m away"),
        ('{type = "line", start = [0.0, 0.0], end = [100.0, 0.0]}, '
         '{type = "line", start = [100.0, 0.0], end = [100.0, 100.0]}', "has a corner"),
        ('{type = "line", start = [0.0, 0.0], end = [100.0, 0.0]}, '
         '{type = "arc", center = [100.0, 4.0], radius = 4.0, start_deg = -90.0, '
         'sweep_deg = 180.0}', "collapses an arc of radius 4.0 m"),
    ],
    ids=["gap", "corner", "turn tighter than d/2"],
)
def test_a_path_the_leaders_cannot_follow_is_a_config_error(tmp_path, segments, reason) -> None:
    """A gap, a corner (no offset path exists) or a turn tighter than d / 2 (a leader's
    offset arc would collapse) is refused when the mission loads, naming ``path``."""
    f = tmp_path / "shape.toml"
    f.write_text(PATH_MISSION.format(segments=segments))
    with pytest.raises(ConfigError, match=reason) as e:
        load_mission(f)
    assert e.value.file == str(f) and e.value.key == "path"
