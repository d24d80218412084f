"""The world under water in the multi-process shell: ``medusa-sitl run`` steps the
follower's depth like ``simulate`` (truth z1), sends its pressure depth over HIL, takes the
depth faults, and scores slant and horizontal true ranges."""

from __future__ import annotations

import subprocess

import numpy as np
from conftest import VEHICLES, free_port_base, free_udp_port, medusa_sitl_argv, short_mission

from sitl.multiprocess.tables import read_table
from sitl.results.scoring import RANGE_COLUMNS
from sitl.simulate import simulate_mission
from sitl.world import TRUTH_COLUMNS

DEPTH = """
[follower]
start_depth = 6.0
[transducers]
leaders = 1.0
follower = 0.5
[[faults]]
kind = "vertical_thruster"
target = 1
start = 10.0
value = 0.3
[[faults]]
kind = "depth_lost"
target = 1
start = 20.0
end = 30.0
[[faults]]
kind = "depth_offset"
target = 1
start = 40.0
value = 0.5
"""


def test_run_steps_depth_like_simulate_and_scores_slant_ranges(mission_file, tmp_path):
    mission = mission_file(short_mission("depth_run") + DEPTH,
                           extends="paper_lawnmower_improved.toml", name="depth.toml")
    out = tmp_path / "run"
    p = subprocess.run([*medusa_sitl_argv(), "run", str(mission), "--out", str(out),
                        "--seed", "3", "--port-base", str(free_port_base()), "--gcs-port",
                        str(free_udp_port()), "--vehicles", str(VEHICLES), "--no-figures",
                        "--quiet"], capture_output=True, text=True, timeout=300)
    assert p.returncode in (0, 1), p.stdout + p.stderr
    truth = read_table(out / "truth.csv", TRUTH_COLUMNS)
    sim = simulate_mission(str(mission), seed=3)
    n = min(len(truth), len(sim.truth))
    assert n > 1000
    # thrusters off (the core does not dive yet): it rises from 6 m at about 0.065 m/s,
    # the same in both shells (the heave does not depend on the daemons)
    assert truth["z1"][0] == 6.0 and 0.0 <= truth["z1"][n - 1] < 6.0 - 0.06 * 60
    assert np.allclose(truth["z1"][:n], sim.truth["z1"][:n], atol=1e-9)
    ranges = read_table(out / "ranges.csv", RANGE_COLUMNS)
    assert len(ranges) > 10
    h, s = ranges["true_horizontal"], ranges["true_range"]
    z = np.interp(ranges["t_mid"], truth["t"], truth["z1"])
    assert np.allclose(s, np.hypot(h, z + 0.5 - 1.0))
