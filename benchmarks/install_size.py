"""What the second quick-start command installs: ``pip install -e '.[EXTRAS]'`` of each
checkout given, into a fresh virtual environment each, and the packages, the size of the
environment and the wall time it took, as a table.

    python benchmarks/install_size.py CHECKOUT [CHECKOUT ...] [--extras dev] [--rounds 1]

The checkouts are installed in turn, round by round (interleaved), so a change of the host's
speed or of pip's cache touches each alike; the size and the packages do not depend on it.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path


def tree_size(path: Path) -> int:
    """Bytes of the files under ``path`` (links not followed)."""
    return sum(p.lstat().st_size for p in path.rglob("*") if p.is_file() and not p.is_symlink())


def install(checkout: Path, extras: str, where: Path) -> tuple[float, int, int, list[str]]:
    """(wall seconds, packages, bytes, package names) of one fresh install."""
    venv = where / "venv"
    subprocess.run([sys.executable, "-m", "venv", str(venv)], check=True)
    pip = [str(venv / "bin" / "python"), "-m", "pip"]
    t0 = time.monotonic()
    subprocess.run([*pip, "install", "--quiet", "-e", f"{checkout}[{extras}]"], check=True,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    wall = time.monotonic() - t0
    names = subprocess.run([*pip, "list", "--format=freeze"], check=True, capture_output=True,
                           text=True).stdout.split()
    names = sorted(n.split("==")[0] for n in names if "==" in n)
    return wall, len(names), tree_size(venv), names


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("checkouts", nargs="+", type=Path)
    ap.add_argument("--extras", default="dev")
    ap.add_argument("--rounds", type=int, default=1)
    args = ap.parse_args()
    rows: dict[Path, list[tuple[float, int, int, list[str]]]] = {c: [] for c in args.checkouts}
    for _ in range(args.rounds):
        for c in args.checkouts:
            with tempfile.TemporaryDirectory() as tmp:
                rows[c].append(install(c.resolve(), args.extras, Path(tmp)))
    print(f"| checkout | `.[{args.extras}]` packages | environment [MB] | install wall [s] |")
    print("|---|---|---|---|")
    for c, runs in rows.items():
        walls = ", ".join(f"{r[0]:.0f}" for r in runs)
        print(f"| {c} | {runs[0][1]} | {runs[0][2] / 1e6:.0f} | {walls} |")
    if len(args.checkouts) == 2:
        a, b = (set(rows[c][0][3]) for c in args.checkouts)
        print(f"\nonly in {args.checkouts[0]}: {', '.join(sorted(a - b)) or '-'}")
        print(f"only in {args.checkouts[1]}: {', '.join(sorted(b - a)) or '-'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
