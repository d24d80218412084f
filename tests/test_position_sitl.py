"""The follower's position from the paper's estimator (estimator = "ranges") reaches a
ground station: a real ``medusa-sitl run`` of a one-leg paper mission (world and three
daemons as processes), a pymavlink client on its GCS port; with it its covariance and the
last range measured to each leader. Before, the follower sent no
GLOBAL_POSITION_INT at all with this estimator (MAVSDK NaN, the monitor "-")."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import pytest
from conftest import free_udp_port, short_mission
from test_gcs_sitl import Client, L, finish, run_keys, start_run, vehicles  # noqa: F401

from medusa_onboard.common.geo import LocalFrame
from medusa_onboard.dialect.install import install


@pytest.fixture(scope="module")
def paper_mission(mission_file: Callable[..., Path]) -> Path:
    return mission_file(short_mission("short_paper"), extends="paper_lawnmower.toml",
                        name="short_paper.toml")


def test_the_paper_estimators_position_and_sigma_reach_the_ground_station(
        paper_mission: Path, vehicles: Path, tmp_path: Path,  # noqa: F811
        monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MAVLINK20", "1")
    install()
    port = free_udp_port()
    client = Client(port)
    run = start_run(paper_mission, vehicles, tmp_path / "run", port)
    try:
        run_keys(tmp_path / "run")
        client.collect(60.0, lambda: len(client.of("GLOBAL_POSITION_INT", 1)) >= 5)
        client.collect(4.0)
    finally:
        finish(run)
        client.conn.close()
    fixes = client.of("GLOBAL_POSITION_INT", 1)
    assert len(fixes) >= 5, "the follower sent no position with estimator 'ranges'"
    frame = LocalFrame()
    pos = {s: frame.from_latlon_e7(client.of("GLOBAL_POSITION_INT", s)[-1].lat,
                                   client.of("GLOBAL_POSITION_INT", s)[-1].lon)
           for s in (1, 2, 3)}
    mid = [(a + b) / 2 for a, b in zip(pos[2], pos[3], strict=True)]
    assert abs(math.dist(mid, pos[1]) - L) < 3.0  # about L behind the leaders' midpoint
    values = {m.name: m.value for m in client.of("NAMED_VALUE_FLOAT", 1)}
    assert math.isfinite(values["pos_sd"]) and 0.0 < values["pos_sd"] < 5.0
    assert values["q_x"] < 0.0  # behind the leaders
    # its covariance (the range filters' variances through the trilateration's Jacobian):
    # pos_sd is its worst axis; and the last range measured to each leader, with its time
    sxx, sxy, syy = values["pos_sxx"], values["pos_sxy"], values["pos_syy"]
    worst = math.sqrt(0.5 * (sxx + syy) + math.hypot(0.5 * (sxx - syy), sxy))
    assert worst == pytest.approx(values["pos_sd"], rel=1e-3)
    for leader, z_hat in ((2, values["z2_hat"]), (3, values["z3_hat"])):
        assert abs(values[f"zm_{leader}"] - z_hat) < 3.0  # the range filter's estimate of it
        assert 0.0 < values[f"zm_{leader}_t"] <= client.of("NAMED_VALUE_FLOAT", 1)[-1] \
            .time_boot_ms * 1e-3
    raw = client.of("GPS_RAW_INT", 1)[-1]  # no GNSS: the estimate, its sigma as h_acc
    assert (raw.lat, raw.lon) != (0, 0)
    assert raw.h_acc == pytest.approx(1000.0 * values["pos_sd"], rel=0.5)
