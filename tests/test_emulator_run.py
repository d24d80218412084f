"""``medusa-sitl run`` through emulated EvoLogics modems: the paper mission (shortened for
CI) with the daemons' EvoLogics drivers on the emulators, against the same mission on the
simulated modem. Real processes, real sockets (UDP to the world, TCP to the modems)."""

from __future__ import annotations

import json
from pathlib import Path

from conftest import MISSIONS, VEHICLES, free_port_base

SHORT = "duration = 150.0\nsettle_time = 60.0\n[criteria]\nrequire_converged = false\n"


def _run(medusa_sitl, tmp: Path, mission: str, name: str) -> dict:
    m = tmp / f"{name}.toml"
    m.write_text(f'extends = "{MISSIONS / mission}"\n' + SHORT)
    out = tmp / name
    p = medusa_sitl("run", m, "--out", out, "--port-base", str(free_port_base()),
                    "--vehicles", VEHICLES, "--no-figures", "--quiet", timeout=85)
    assert p.returncode in (0, 1), p.stderr  # the criteria may fail on a short run
    return {"metrics": json.loads((out / "metrics.json").read_text()),
            "faults": json.loads((out / "faults.json").read_text()), "out": out}


def test_paper_mission_through_the_emulator_matches_the_simulated_modem(medusa_sitl,
                                                                         tmp_path) -> None:
    sim = _run(medusa_sitl, tmp_path, "paper_lawnmower.toml", "sim")
    evo = _run(medusa_sitl, tmp_path, "paper_lawnmower_evologics.toml", "evo")
    ms, me = sim["metrics"], evo["metrics"]
    # every ping answered and ranged on the modems' clocks, as with the simulated modem
    # (a ping is asked for ping_lead before its slot: the last one may be asked for, and
    # not answered, as the run ends)
    assert ms["ranges_ok"] - 1 <= me["ranges_ok"] <= me["ranges_requested"]
    assert me["ranges_ok"] >= me["ranges_requested"] - 1 and me["late_transmissions"] == 0
    assert me["range_error_rms"] < 0.3  # the channel's 0.2 m noise and a few clock ppm
    # the formation as good: the pings leave at their slots' starts as on the simulated
    # modem, the ranges differ by the modem clocks' microseconds and drift (the full
    # mission: benchmarks/README.md, "Modem emulator")
    assert abs(me["eps_rms"] - ms["eps_rms"]) < 0.05, (me["eps_rms"], ms["eps_rms"])
    assert abs(me["delta_p95"] - ms["delta_p95"]) < 0.1, (me["delta_p95"], ms["delta_p95"])
    codes = evo["faults"]["exit_codes"]
    assert {k: v for k, v in codes.items() if k.endswith("modem")} == {
        "follower modem": 0, "leader2 modem": 0, "leader3 modem": 0}
    logs = evo["out"] / "logs"
    for name in ("follower", "leader2", "leader3"):
        report = json.loads((logs / f"{name}.modem.log").read_text().splitlines()[-1])
        assert report["modem"]["errors"] == 0 and report["modem"]["busy"] == 0
        assert report["host"]["connections"] == 1 and report["host"]["bad_lines"] == 0
        assert "transmission dropped" not in (logs / f"{name}.log").read_text()
