"""A killed ``medusa-sitl run``: how long its world and daemons outlive it, and what the run
folder keeps.

    python benchmarks/orphan_stop.py [--runs N] [--after S]

Starts ``medusa-sitl run configs/missions/paper_lawnmower.toml`` in lockstep on a free port
block, waits until every daemon has written its first mode row plus ``--after`` s (default
3), SIGKILLs the orchestrator and polls ``/proc`` every 20 ms until no process naming the
run folder on its command line is left. One table row per run: seconds from the SIGKILL to
the last child gone (target: 5 s; on main before this change the daemons stayed 51 s, until
their link timeout), whether ``modes.csv`` is there, its rows and vehicles, how far its last
row is behind the daemons' own ``NAME.modes.csv`` (rows missing) and the daemons' exit codes
from their ``stop`` events.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from sitl.multiprocess.run import merged_modes  # noqa: E402
from sitl.multiprocess.tables import read_modes  # noqa: E402

NAMES = ("follower", "leader2", "leader3")


def free_base() -> int:
    """A base port B whose block B .. B + 39 binds now (first fit from 30000, step 100)."""
    for base in range(30000, 60000, 100):
        socks = []
        try:
            for port in range(base, base + 40):
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(s)
                s.bind(("127.0.0.1", port))
            return base
        except OSError:
            continue
        finally:
            for s in socks:
                s.close()
    raise RuntimeError("no free port block")


def alive(out: Path) -> list[int]:
    pids = []
    for pid in filter(str.isdigit, os.listdir("/proc")):
        with contextlib.suppress(OSError):
            if str(out).encode() in Path(f"/proc/{pid}/cmdline").read_bytes():
                state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
                if state != "Z":
                    pids.append(int(pid))
    return pids


def one_run(out: Path, after: float) -> dict:
    base = free_base()
    mission = ROOT / "configs" / "missions" / "paper_lawnmower.toml"
    argv = [sys.executable, "-m", "sitl.cli", "run", str(mission), "--out", str(out),
            "--port-base", str(base), "--gcs-port", str(base + 4),
            "--no-figures", "--quiet"]
    p = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 60
    while not all(read_modes(out / "logs" / f"{n}.modes.csv") for n in NAMES):
        if time.monotonic() > deadline:
            p.kill()
            raise RuntimeError("the daemons did not start")
        time.sleep(0.1)
    time.sleep(after)
    p.send_signal(signal.SIGKILL)
    t0 = time.monotonic()
    p.wait()
    while alive(out) and time.monotonic() - t0 < 120:
        time.sleep(0.02)
    gone = time.monotonic() - t0
    rows = read_modes(out / "modes.csv")
    own = merged_modes(out / "logs", list(NAMES))
    codes = []
    for n in NAMES:
        with contextlib.suppress(OSError, ValueError, IndexError):
            codes.append(json.loads((out / "logs" / f"{n}.log").read_text()
                                    .splitlines()[-1]).get("exit_code"))
    return {"gone": gone, "modes": (out / "modes.csv").exists(), "rows": len(rows),
            "vehicles": len({r[1] for r in rows}), "behind": len(own) - len(rows),
            "codes": codes}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--after", type=float, default=3.0)
    args = ap.parse_args()
    print("| run | children gone after SIGKILL [s] | modes.csv | rows | vehicles | rows behind "
          "the daemons' files | daemons' exit codes |")
    print("|---|---|---|---|---|---|---|")
    worst = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            r = one_run(Path(tmp) / f"run{k}", args.after + 0.5 * k)
            worst = max(worst, r["gone"])
            print(f"| {k + 1} | {r['gone']:.2f} | {'yes' if r['modes'] else 'NO'} | {r['rows']} | "
                  f"{r['vehicles']} | {r['behind']} | {r['codes']} |")
    print(f"\nworst: {worst:.2f} s (target 5 s); {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
