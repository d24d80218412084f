"""LOS path following on a kinematic unicycle with first-order heading and speed responses."""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest

from medusa_onboard.common.angles import wrap_pi
from medusa_onboard.guidance.path_following import (
    PathFollower,
    PathFollowingGains,
    PathFollowingOutput,
    offset_speed,
)
from medusa_onboard.guidance.paths import Line, Path, lawnmower

D = 13.0
V_F = 0.5


def paper_path() -> Path:
    return lawnmower((120.0, 120.0), -math.pi / 2, 120.0, 60.0, 3, "left")


@dataclass
class Unicycle:
    """Kinematic stand-in for a MEDUSA with its inner loops: heading follows its reference
    with time constant ``tau_psi`` and a yaw-rate limit (u / R_min, R_min = 5 m), speed follows
    its reference with time constant ``tau_u``; an optional water current (NED m/s)."""

    x: float
    y: float
    psi: float
    u: float = V_F
    tau_psi: float = 1.0
    tau_u: float = 1.0
    r_max: float = 0.1
    current: tuple[float, float] = (0.0, 0.0)

    def advance(self, dt: float, psi_ref: float, u_ref: float) -> None:
        self.u += (u_ref - self.u) * (1.0 - math.exp(-dt / self.tau_u))
        r = wrap_pi(psi_ref - self.psi) / self.tau_psi
        r = max(-self.r_max, min(self.r_max, r))
        self.psi = wrap_pi(self.psi + r * dt)
        self.x += (self.u * math.cos(self.psi) + self.current[0]) * dt
        self.y += (self.u * math.sin(self.psi) + self.current[1]) * dt


def run(
    path: Path,
    veh: Unicycle,
    gains: PathFollowingGains | None = None,
    duration: float | None = None,
    v: float = V_F,
) -> list[tuple[float, PathFollowingOutput]]:
    """Follower at 10 Hz, vehicle integrated at 20 Hz; stops 5 s after ``done``."""
    pf = PathFollower(path, gains or PathFollowingGains())
    dt = 0.05
    log: list[tuple[float, PathFollowingOutput]] = []
    t_end = duration if duration is not None else path.length / v + 120.0
    t_done = None
    n = 0
    out = pf.step(0.0, veh.x, veh.y, veh.psi, veh.u)
    while n * dt < t_end:
        t = n * dt
        if n % 2 == 0:
            out = pf.step(t, veh.x, veh.y, veh.psi, veh.u)
            log.append((t, out))
            if out.done and t_done is None:
                t_done = t
            if t_done is not None and t > t_done + 5.0:
                break
        u_ref = 0.0 if out.done else v * out.speed_scale
        veh.advance(dt, out.psi_ref, u_ref)
        n += 1
    return log


LINE = Path([Line((0.0, 0.0), (400.0, 0.0))])  # due north along x


def test_offset_speed_formula_and_sign() -> None:
    # left turn (kappa < 0): the port leader (l < 0) is inside and slows down
    assert offset_speed(0.5, -1 / 30, -6.5) == pytest.approx(0.5 * 23.5 / 30)
    assert offset_speed(0.5, -1 / 30, +6.5) == pytest.approx(0.5 * 36.5 / 30)
    # right turn: mirrored
    assert offset_speed(0.5, 1 / 30, -6.5) == pytest.approx(0.5 * 36.5 / 30)
    assert offset_speed(0.5, 0.0, 6.5) == 0.5


def test_output_speed_scale_matches_the_half_circles() -> None:
    centre = paper_path()
    for lat in (-D / 2, D / 2):
        own = centre.offset(lat)
        pf = PathFollower(own, PathFollowingGains())
        for s_c, kappa in ((60.0, 0.0), (150.0, -1 / 30), (120 + 30 * math.pi + 150.0, 1 / 30)):
            x, y = own.point(own.from_base(s_c))
            out = pf.step(0.0, x, y, own.heading(own.from_base(s_c)), V_F)
            pf.reset()
            assert out.gamma_base == pytest.approx(s_c, abs=1e-6)
            assert out.speed_scale == pytest.approx(offset_speed(1.0, kappa, lat))
            # the scaled speed covers the offset arc in the time the centre point takes
            seg = own.segments[own.segment_index(out.gamma)]
            base_seg = centre.segments[own.segment_index(out.gamma)]
            assert seg.length / out.speed_scale == pytest.approx(base_seg.length)


def test_steers_towards_the_path() -> None:
    pf = PathFollower(LINE, PathFollowingGains(lookahead=5.0))
    out = pf.step(0.0, 50.0, 5.0, 0.0, V_F)  # 5 m to starboard (east) of a northward line
    assert out.cross_track == pytest.approx(5.0)
    assert out.psi_ref == pytest.approx(-math.pi / 4)  # atan(5/5) to port
    out = PathFollower(LINE, PathFollowingGains()).step(0.0, 50.0, -5.0, 0.0, V_F)
    assert out.psi_ref == pytest.approx(math.pi / 4)
    assert out.gamma == pytest.approx(50.0) and not out.done


@pytest.mark.parametrize("integral_gain", [0.0, 0.2])
def test_converges_to_a_line_from_10_m_off(integral_gain: float) -> None:
    gains = PathFollowingGains(integral_gain=integral_gain)
    log = run(LINE, Unicycle(0.0, 10.0, 0.0), gains, duration=150.0)
    es = [(t, out.cross_track) for t, out in log]
    assert es[0][1] == pytest.approx(10.0)
    assert max(abs(e) for t, e in es if t >= 100.0) < 0.2
    assert min(e for _, e in es) > -0.5  # overshoot to the other side stays small
    gammas = [out.gamma for _, out in log]
    assert all(b >= a - 1e-9 for a, b in zip(gammas, gammas[1:], strict=False))


def test_integral_term_removes_the_offset_of_a_cross_current() -> None:
    current = (0.0, 0.1)  # 0.1 m/s to the east, across a northward line
    plain = run(
        LINE,
        Unicycle(0.0, 0.0, 0.0, current=current),
        PathFollowingGains(integral_gain=0.0),
        duration=400.0,
    )
    ilos = run(LINE, Unicycle(0.0, 0.0, 0.0, current=current), PathFollowingGains(), duration=400.0)
    e_plain = plain[-1][1].cross_track
    e_ilos = max(abs(out.cross_track) for t, out in ilos if t > 250.0)
    assert e_plain > 0.8  # LOS alone: Delta * tan(crab angle) ~ 1 m
    assert e_ilos < 0.05


@pytest.mark.parametrize("lat", [-D / 2, D / 2])
def test_follows_the_offset_lawnmower_and_finishes(lat: float) -> None:
    own = paper_path().offset(lat)
    x, y = own.point(0.0)
    log = run(own, Unicycle(x, y, own.heading(0.0)))
    worst = max(abs(out.cross_track) for _, out in log)
    assert worst < 0.15  # measured about 0.06 m (tau_psi = 1 s, tau_u = 1 s)
    done = [t for t, out in log if out.done]
    assert done, "never reported done"
    t_done = done[0]
    assert not any(out.done for t, out in log if t < t_done)
    assert t_done == pytest.approx(own.length / V_F, rel=0.02)
    assert log[-1][1].gamma >= own.length - 0.5


def test_done_only_at_the_end() -> None:
    pf = PathFollower(LINE, PathFollowingGains(done_distance=0.5))
    assert not pf.step(0.0, 399.0, 0.0, 0.0, V_F).done
    assert pf.step(2.0, 399.6, 0.0, 0.0, V_F).done
    assert pf.step(4.0, 420.0, 1.0, 0.0, V_F).done  # beyond the end: still done
    out = pf.step(5.0, 420.0, 1.0, 0.0, V_F)
    assert out.cross_track == pytest.approx(1.0)  # relative to the extended last tangent


def test_local_search_does_not_jump_to_the_next_leg() -> None:
    centre = paper_path()
    pf = PathFollower(centre, PathFollowingGains())
    pf.step(0.0, 120.0, 60.0, -math.pi / 2, V_F)  # on leg 1
    out = pf.step(0.1, 89.0, 60.0, -math.pi / 2, V_F)  # thrown 31 m sideways: closer to leg 2
    assert out.gamma == pytest.approx(60.0, abs=0.1)
    assert out.cross_track == pytest.approx(-31.0)
