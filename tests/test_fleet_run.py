"""A fleet in ``medusa-sitl run`` (issue 19): one daemon per vehicle as real processes on
loopback, each follower scored on its slot as ``simulate`` scores it; the leaders' pause
vote for any follower of the fleet (``simulate`` and ``run``); the depth and
vertical-thruster faults on their target follower; the figures with other leader ids."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from conftest import MISSIONS, VEHICLES, free_port_base, free_udp_port, medusa_sitl_argv

from medusa_onboard.guidance.paths import path_from_config
from sitl.mission import load_mission
from sitl.multiprocess.tables import read_modes, read_table
from sitl.multiprocess.vehicles import truth_columns
from sitl.results.fleet import track_gap
from sitl.simulate import simulate_mission
from sitl.world import World, start_poses

K2 = MISSIONS / "fleet_tdma_k2.toml"
SHORT = 400.0  # [s] of fleet_tdma_k2 (1150 s, ends at about 1140 s): settled, then 340 s
K2_BLOCK = 50  # ports of its run: B .. B + 10 (largest id 4 + 1) - 1


def _mission(tmp: Path, name: str, text: str = "") -> Path:
    p = tmp / f"{name}.toml"
    p.write_text(f'extends = "{K2.as_posix()}"\nname = "{name}"\nduration = {SHORT}\n{text}')
    return p


def _run(mission: Path, out: Path, seed: int = 1,
         timeout: float = 600) -> subprocess.CompletedProcess:
    p = subprocess.run([*medusa_sitl_argv(), "run", str(mission), "--out", str(out), "--seed",
                        str(seed), "--port-base", str(free_port_base(K2_BLOCK)), "--gcs-port",
                        str(free_udp_port()), "--vehicles", str(VEHICLES), "--no-figures",
                        "--quiet"], capture_output=True, text=True, timeout=timeout)
    assert p.returncode in (0, 1), p.stdout + p.stderr
    return p


@pytest.fixture(scope="module")
def k2_run(tmp_path_factory: pytest.TempPathFactory):
    tmp = tmp_path_factory.mktemp("k2_run")
    mission = _mission(tmp, "k2_short")
    out = tmp / "run"
    p = _run(mission, out)
    return p, out, mission


# run - simulate of fleet_tdma_k2 cut at 400 s, measured here (2026-12-24,
# benchmarks/fleet_run_vs_simulate.py --mission <this cut> --seeds 2), follower 1 / 4:
#   seed 1: eps_rms +0.0011 / -0.0033, delta_p95 +0.0060 / -0.0011, track gap 0.136 / 0.193 m
#   seed 2: eps_rms +0.0061 / -0.0019, delta_p95 -0.0086 / -0.0135, track gap 0.102 / 0.116 m
#   ranges_ok 0 on both; closest approach -0.020 / +0.001 m; sim_seconds the same.
# (The whole mission: benchmarks/README.md "A fleet in the multi-process SITL".) The
# tolerances are about twice the worst: the shells differ only by the HIL link's float32
# values, a perturbation whose effect depends on the trajectory (another seed's size).
AGREEMENT = {"eps_rms": 0.015, "delta_p95": 0.03}
POSITION_GAP = 0.4  # [m]
CLOSEST_GAP = 0.05  # [m]


def test_a_fleets_run_has_four_daemons_and_scores_each_follower_on_its_slot(k2_run):
    p, out, mission = k2_run
    logs = out / "logs"
    for name in ("follower1", "follower4", "leader2", "leader3"):
        assert (logs / f"{name}.log").stat().st_size > 0, name
        assert (logs / f"{name}.tlog").stat().st_size > 0, name
    assert sorted(f.name for f in (out / "vehicles").iterdir()) == [
        "follower1.toml", "follower4.toml"]  # generated; the leaders' are the shipped ones
    world = json.loads((out / "world.json").read_text())
    assert sorted(world["hil"]) == ["1", "2", "3", "4"]
    m = json.loads((out / "metrics.json").read_text())
    assert sorted(m["followers"]) == ["1", "4"]
    assert {i: f["slot"] for i, f in m["followers"].items()} == {"1": "port", "4": "starboard"}
    for i, f in m["followers"].items():
        assert f["passed"] and f["eps_rms"] < 1.0 and f["delta_p95"] < 1.0, (i, f)
        assert f["ranges_requested"] == world["pings_sent_by_follower"][i]
        assert 0 < f["ranges_ok"] <= f["ranges_requested"]
    assert m["eps_rms_worst"] == max(f["eps_rms"] for f in m["followers"].values())
    sep = load_mission(mission).mission.fleet.bounds.min_separation
    assert m["closest_approach_min"] >= sep and set(m["closest_approach"]) == {
        "1-4", "1-2", "1-3", "4-2", "4-3", "2-3"}
    assert m["passed"] and "fleet of 2: worst eps_rms" in p.stdout
    est = read_table(out / "estimates.csv", ["follower", "t", "eps_hat"])
    assert set(np.unique(est["follower"])) == {1.0, 4.0}  # simulate's layout
    head = (out / "ranges.csv").read_text().split("\n", 1)[0]
    assert head.startswith("follower,t,t_mid,leader")


def test_a_fleets_run_agrees_with_simulate(k2_run):
    _, out, mission = k2_run
    sim = simulate_mission(str(mission), seed=1)
    run = json.loads((out / "metrics.json").read_text())
    lm = load_mission(mission, seed=1)
    truth = read_table(out / "truth.csv", truth_columns(lm))
    for i in ("1", "4"):
        for key, tol in AGREEMENT.items():
            assert abs(run["followers"][i][key] - sim.metrics["followers"][i][key]) < tol, (
                i, key)
        assert abs(run["followers"][i]["ranges_ok"] - sim.metrics["followers"][i]["ranges_ok"]) <= 1
        assert track_gap(truth, sim.truth, int(i)) < POSITION_GAP
    assert abs(run["closest_approach_min"] - sim.metrics["closest_approach_min"]) < CLOSEST_GAP


def _pauses(modes: list, t0: float) -> dict[int, tuple[float, str]]:
    """Each leader's first pause at or after ``t0``: (t, reason)."""
    out: dict[int, tuple[float, str]] = {}
    for t, sysid, mode, reason in modes:
        if t >= t0 and sysid in (2, 3) and mode == "paused" and sysid not in out:
            out[sysid] = (t, reason)
    return out


def _resumes(modes: list, t0: float) -> set[int]:
    return {s for t, s, mode, _ in modes if t >= t0 and s in (2, 3) and mode == "following"}


SILENT = """
[[faults]]
kind = "modem_silent"
target = 4
start = 200.0
end = 320.0
"""


def test_one_silent_follower_of_two_pauses_both_leaders_until_it_is_heard(tmp_path):
    """Follower 4's modem silent 200-320 s: both leaders pause within the silence bound
    (``follower_silent_after`` 30 s after its last ping) naming it, and go on once it is
    heard again; nobody comes closer than min_separation."""
    r = simulate_mission(str(_mission(tmp_path, "k2_silent", SILENT)), seed=1)
    paused = _pauses(r.modes, 200.0)
    assert sorted(paused) == [2, 3], r.modes
    for t, reason in paused.values():
        assert t <= 200.0 + 45.0 and "follower 4" in reason, (t, reason)
    assert not [m for m in r.modes if m[2] == "paused" and m[0] < 200.0]  # the fault's
    assert _resumes(r.modes, 320.0) == {2, 3}
    back = [t for t, s, mode, _ in r.modes if s in (2, 3) and mode == "following" and t >= 320]
    assert max(back) <= 320.0 + 10.0
    assert r.metrics["closest_approach_min"] >= 4.0  # fleet.bounds.min_separation


KILL = """
[[faults]]
kind = "kill"
target = 4
start = 150.0
end = 240.0
"""


def test_a_killed_follower_of_two_in_run_pauses_both_leaders_who_go_on_at_its_restart(
        tmp_path):
    """Follower 4's daemon SIGKILLed at 150 s, restarted at 240 s: both leaders pause
    naming it, and go on once the restarted daemon pings again."""
    out = tmp_path / "run"
    _run(_mission(tmp_path, "k2_kill", KILL), out)
    modes = read_modes(out / "modes.csv")
    paused = _pauses(modes, 150.0)
    assert sorted(paused) == [2, 3], modes
    for t, reason in paused.values():
        assert t <= 150.0 + 45.0 and "follower 4" in reason, (t, reason)
    assert _resumes(modes, 240.0) == {2, 3}, modes
    faults = json.loads((out / "faults.json").read_text())
    assert "follower4" in json.dumps(faults)
    m = json.loads((out / "metrics.json").read_text())
    assert m["closest_approach_min"] >= 4.0


def _world(text: dict) -> World:
    lm = load_mission(K2, seed=1, overrides=text)
    centre = path_from_config(lm.mission.path)
    return World(lm.mission, start_poses(lm, centre), centre)


@pytest.mark.parametrize(("target", "hit"), [(4, 4), (None, 1)])
def test_depth_and_thruster_faults_hit_their_target_follower_the_first_by_default(target, hit):
    fault = {"kind": "depth_lost", "start": 0.0}
    thruster = {"kind": "vertical_thruster", "start": 0.0, "value": 0.0}
    if target is not None:
        fault["target"] = thruster["target"] = target
    starts = {"fleet": {"followers": [
        {"id": 1, "slot": {"name": "port", "offset": [10.0, -4.5]}, "start_depth": 10.0},
        {"id": 4, "slot": {"name": "starboard", "offset": [10.0, 4.5]}, "start_depth": 10.0}]}}
    w = _world({**starts, "faults": [fault, thruster]})
    other = 1 if hit == 4 else 4
    for i in (1, 4):  # both holding depth with the same vertical command, 30 s
        w.cmds[i] = (0.0, 0.0, 23.57)
    w.step(round(30.0 / w.mission.dt))
    assert w.sense(hit).depth is None and w.sense(other).depth is not None
    assert w.heaves[hit].z < w.heaves[other].z - 1.0  # the dead thruster lets it rise
