"""The fleet in the in-process simulator (issue 19): N followers in the world, each on its
own slot, kept apart, scored on its slot; one follower exactly as before; bad entries
refused."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from medusa_onboard.common.config import ConfigError
from sitl.campaign.grid import RunPoint
from sitl.campaign.report import RunRecord, metric_columns, write_summary
from sitl.mission import load_mission
from sitl.results.fleet import closest_approach, paper_view
from sitl.results.metrics import formation_heading, record_verdict
from sitl.results.outputs import write_run
from sitl.simulate import Simulation
from sitl.world import start_poses, truth_columns

MISSIONS = Path(__file__).resolve().parents[1] / "configs" / "missions"
K2 = MISSIONS / "fleet_tdma_k2.toml"


@pytest.fixture(scope="module")
def k2():
    lm = load_mission(K2, seed=1)
    return lm, Simulation(lm).run()


def _in_formation_frame(truth: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray]:
    """Follower ``i``'s (x ahead, y starboard) [m] from the leaders' midpoint, per row."""
    mid_n, mid_e = 0.5 * (truth["x2"] + truth["x3"]), 0.5 * (truth["y2"] + truth["y3"])
    h = formation_heading(truth)
    dn, de = truth[f"x{i}"] - mid_n, truth[f"y{i}"] - mid_e
    return dn * np.cos(h) + de * np.sin(h), -dn * np.sin(h) + de * np.cos(h)


def test_two_followers_keep_apart_and_each_converges_to_its_own_slot(k2):
    lm, res = k2
    m = res.metrics
    sep = lm.mission.fleet.bounds.min_separation
    assert m["closest_approach_min"] >= sep
    assert set(m["closest_approach"]) == {"1-4", "1-2", "1-3", "4-2", "4-3", "2-3"}
    assert m["closest_approach_min"] == min(m["closest_approach"].values())
    failed = record_verdict(m, lm.mission)
    assert failed == [] and m["passed"]
    for i in (1, 4):
        fm = m["followers"][str(i)]
        assert fm["converged"] and fm["passed"] and fm["following_fraction"] > 0.95
        x, y = _in_formation_frame(res.truth, i)
        last = res.truth["t"] >= res.truth["t"][-1] - 60.0
        gx, gy = lm.plan.slots[i].position
        assert np.max(np.hypot(x[last] - gx, y[last] - gy)) < 1.5, i  # its own slot
    assert m["eps_rms"] == m["followers"]["1"]["eps_rms"]  # the top is the first follower's
    assert m["eps_rms_worst"] == max(fm["eps_rms"] for fm in m["followers"].values())


def test_a_fleets_tables_name_each_row_s_follower(k2, tmp_path):
    lm, res = k2
    assert list(res.truth.dtype.names) == truth_columns((1, 4), (2, 3))
    assert res.estimates.dtype.names[0] == res.ranges.dtype.names[0] == "follower"
    assert set(np.unique(res.estimates["follower"])) == {1.0, 4.0}
    for i in (1, 4):
        sel = res.ranges[res.ranges["follower"] == i]
        assert len(sel) > 250 and np.all(np.abs(sel["range"] - sel["true_range"]) < 1.5)
    assert {sysid for _, sysid, _, _ in res.modes} == {1, 2, 3, 4}
    write_run(res, lm, tmp_path, figures=True)
    for name in ("fig_paths.png", "fig_errors.png", "fig_ranges.png"):
        assert (tmp_path / name).stat().st_size > 10_000
    saved = json.loads((tmp_path / "metrics.json").read_text())
    assert set(saved["followers"]) == {"1", "4"}


def test_one_follower_written_as_a_fleet_is_the_mission_of_before():
    cut = {"duration": 150.0}
    base = Simulation(load_mission(MISSIONS / "paper_lawnmower.toml", overrides=cut)).run()
    fleet = Simulation(load_mission(MISSIONS / "paper_lawnmower.toml", overrides={
        **cut, "fleet": {"followers": [{"id": 1}]}})).run()
    for name in ("truth", "estimates", "ranges"):
        a, b = getattr(base, name), getattr(fleet, name)
        assert a.dtype == b.dtype and a.tobytes() == b.tobytes(), name
    assert base.modes == fleet.modes
    assert "followers" not in fleet.metrics  # the paper's flat layout
    # ... with the closest approach of each of its three pairs, as a fleet's
    assert set(fleet.metrics["closest_approach"]) == {"1-2", "1-3", "2-3"}
    assert fleet.metrics["closest_approach"] == base.metrics["closest_approach"]
    assert base.metrics["closest_approach_min"] == min(base.metrics["closest_approach"].values())


def test_one_follower_too_close_to_a_leader_fails_the_run():
    lm = load_mission(MISSIONS / "paper_lawnmower.toml", overrides={"duration": 150.0})
    res = Simulation(lm).run()
    closest = res.metrics["closest_approach_min"]
    assert closest > 8.0  # the paper's triangle keeps 12 m or so
    assert record_verdict(dict(res.metrics), lm.mission) == []
    near = {**res.metrics, "closest_approach_min": 3.5}  # the same run, had it come closer
    assert record_verdict(near, lm.mission) == [
        "closest approach 3.50 m < fleet.bounds.min_separation = 4 m"]
    assert near["passed"] is False


def _fleet(**entries) -> dict:
    return {"fleet": {"followers": [{"id": i, **e} for i, e in entries.items()]}}


@pytest.mark.parametrize("followers, words", [
    ([{"id": 1}, {"id": 1}], "repeat"),
    ([{"id": 1}, {"id": 3}], "is a leader"),
    ([{"id": 1, "slot": {"name": "a", "offset": [11.0, -2.0]}},
      {"id": 4, "slot": {"name": "b", "offset": [11.0, 2.0]}}], "apart"),
    ([{"id": 1}, {"id": 4, "slot": {"name": "front", "offset": [-5.0, 0.0]}}], "behind"),
    ([{"id": 1}, {"id": 4, "slot": {"name": "x", "ranges": [3.0, 30.0]}}], "close a triangle"),
    ([{"id": 1}, {"id": 4, "start_depth": -1.0}], "start_depth"),
])
def test_bad_fleet_entries_are_refused_naming_the_key(followers, words):
    with pytest.raises(ConfigError, match=words) as e:
        load_mission(K2, overrides={"fleet": {"followers": followers}})
    assert "fleet.followers" in str(e.value)


def test_fixed_starts_that_bring_two_followers_together_are_refused():
    lm = load_mission(K2, overrides={"fleet": {"followers": [
        {"id": 1, "slot": {"name": "port", "offset": [10.0, -4.5]},
         "start": {"lateral": 3.0}},
        {"id": 4, "slot": {"name": "starboard", "offset": [10.0, 4.5]},
         "start": {"lateral": -3.0}}]}})
    with pytest.raises(ConfigError, match="followers 1 and 4 start 3.00 m apart"):
        Simulation(lm)


def test_random_starts_of_a_fleet_keep_min_separation_and_the_first_draw_is_kept():
    spread = {"random_offset_max": 20.0, "random_heading_max_deg": 30.0}
    over = {"follower": {"start": spread}, **_fleet(**{
        "1": {"slot": {"name": "a", "offset": [10.0, -3.75]}},
        "4": {"slot": {"name": "b", "offset": [10.0, 3.75]}},
        "5": {"slot": {"name": "c", "offset": [20.0, 0.0]}}})}
    over["fleet"]["followers"] = [{**f, "id": int(f["id"])} for f in over["fleet"]["followers"]]
    gaps = []
    for seed in range(1, 41):
        lm = load_mission(K2, seed=seed, overrides=over)
        poses = start_poses(lm, lm.plan.centre_path())
        ids = (1, 4, 5)
        gaps += [math.dist(poses[a][:2], poses[b][:2]) for a in ids for b in ids if a < b]
    sep = lm.mission.fleet.bounds.min_separation
    assert min(gaps) >= sep and len({round(g, 6) for g in gaps}) == len(gaps)  # random
    small = {**spread, "random_offset_max": 2.0}  # within what the fleet leaves it (4.4 m)
    one = load_mission(MISSIONS / "paper_lawnmower.toml", seed=7,
                       overrides={"follower": {"start": small}})
    alone = start_poses(one, one.plan.centre_path())[1]
    lead = load_mission(MISSIONS / "paper_lawnmower.toml", seed=7, overrides={
        "follower": {"start": small},
        "fleet": {"followers": [{"id": 1}, {"id": 9, "slot": {"name": "rear",
                                                             "offset": [24.0, 0.0]}}]}})
    assert start_poses(lead, lead.plan.centre_path())[1] == alone  # the first's draw kept


def _truth(rows: dict[str, list[float]]) -> np.ndarray:
    cols = truth_columns((1, 4), (2, 3))
    n = len(rows["t"])
    out = np.zeros(n, dtype=[(c, "f8") for c in cols])
    for c, v in rows.items():
        out[c] = v
    return out


def test_closest_approach_of_every_pair_horizontal_and_3d():
    tr = _truth({"t": [0.0, 10.0, 20.0], "x1": [0.0, 0.0, 0.0], "y1": [0.0, 0.0, 0.0],
                 "x4": [5.0, 3.0, 6.0], "y4": [0.0, 0.0, 0.0], "z4": [0.0, 4.0, 0.0],
                 "x2": [20.0] * 3, "x3": [20.0] * 3, "y2": [-6.5] * 3, "y3": [6.5] * 3})
    c = closest_approach(tr, (1, 4), (2, 3), settle_time=15.0)
    assert c["closest_approach"]["1-4"] == 3.0 and c["closest_approach_min"] == 3.0
    assert c["closest_approach_settled"]["1-4"] == 6.0
    assert c["closest_approach_3d"]["1-4"] == 5.0  # (3, 4) apart at t = 10 s
    assert c["closest_approach"]["2-3"] == 13.0
    view = paper_view(tr, 4, (2, 3))
    assert list(view["x1"]) == [5.0, 3.0, 6.0] and list(view["z1"]) == [0.0, 4.0, 0.0]


def test_a_fleet_passes_only_when_every_follower_does_and_none_came_too_close(k2):
    lm, res = k2
    m = json.loads(json.dumps(res.metrics))
    m["followers"]["4"]["eps_max"] = 99.0
    m["closest_approach_min"] = 1.0
    failed = record_verdict(m, lm.mission.model_copy(update={
        "criteria": lm.mission.criteria.model_copy(update={"eps_max": 5.0})}))
    assert any(f.startswith("follower 4: eps_max = 99.000 m") for f in failed)
    assert not any(f.startswith("follower 1") for f in failed)
    assert failed[-1].startswith("closest approach 1.00 m < fleet.bounds.min_separation")
    assert not m["passed"] and m["followers"]["1"]["passed"]


def test_the_sweep_table_of_a_fleet(k2, tmp_path):
    _, res = k2
    rec = RunRecord(RunPoint((), 1), "passed", metrics=res.metrics)
    cols = metric_columns([rec])
    assert "closest_approach_min" in cols and "eps_rms_worst" in cols
    assert "followers" not in cols and "closest_approach" not in cols
    write_summary(tmp_path / "s.md", "t", [], 1, [rec])
    text = (tmp_path / "s.md").read_text()
    assert "closest_approach_min worst" in text
    assert f"{res.metrics['eps_rms_worst']:.3f}" in text
