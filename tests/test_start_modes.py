"""The mode machine and the robust start: an estimate that has not passed the start's
consistency check never makes the follower in_formation, however small its errors."""

from __future__ import annotations

from medusa_onboard.roles.modes import FollowerModeConfig, FollowerModes, Mode, ModeInputs


def run(consistent_from: float, t_end: float = 60.0) -> list[tuple[float, Mode]]:
    """Both leaders heard every 2 s, zero estimated errors; the estimate consistent from
    ``consistent_from`` [s]. The (time, new mode) transitions at 10 Hz."""
    modes = FollowerModes(FollowerModeConfig())
    out = []
    for k in range(round(t_end * 10) + 1):
        t = k / 10.0
        age = t % 2.0
        tr = modes.update(t, ModeInputs({2: age, 3: age}, None, 0.0, 0.0,
                                        consistent=t >= consistent_from))
        if tr is not None:
            out.append((tr.t, tr.new))
    return out


def test_acquiring_until_consistent_then_the_hold_counts() -> None:
    hold = FollowerModeConfig().in_formation_hold
    assert run(consistent_from=0.0) == [(0.0, Mode.ACQUIRING), (hold + 0.1, Mode.IN_FORMATION)]
    # not consistent for 35 s: acquiring all that time; the hold counts from then
    assert run(consistent_from=35.0) == [(0.0, Mode.ACQUIRING),
                                         (35.0 + hold, Mode.IN_FORMATION)]
    assert run(consistent_from=1e9) == [(0.0, Mode.ACQUIRING)]
