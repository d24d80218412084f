"""The layers contract (``lint-imports``, pyproject.toml) holds, and catches an upward import."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
LINT = Path(sys.executable).with_name("lint-imports")


def _lint(cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run([str(LINT), "--no-cache"], cwd=cwd, capture_output=True, text=True,
                          timeout=120, env={"PYTHONPATH": str(cwd), "PATH": "/usr/bin:/bin"})


def _lint_with(tmp_path: Path, module: str, line: str) -> subprocess.CompletedProcess[str]:
    """lint-imports on a copy of the repository with ``line`` added to ``module``."""
    for pkg in ("medusa_onboard", "sitl"):
        shutil.copytree(ROOT / pkg, tmp_path / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    bad = tmp_path / module
    bad.write_text(bad.read_text() + f"\n{line}\n")
    return _lint(tmp_path)


def test_the_repository_keeps_its_layers():
    p = _lint(ROOT)
    assert p.returncode == 0, p.stdout + p.stderr
    assert "BROKEN" not in p.stdout


def test_an_import_that_runs_back_up_is_named(tmp_path):
    """A pure estimator importing the daemon breaks the contract; both modules are named."""
    p = _lint_with(tmp_path, "medusa_onboard/estimation/outlier.py",
                   "from medusa_onboard.daemon import app  # noqa")
    assert p.returncode != 0
    assert "medusa_onboard.estimation.outlier -> medusa_onboard.daemon.app" in p.stdout, p.stdout


def test_the_daemons_import_circle_stays_gone(tmp_path):
    """The control loop importing the command line (for its exit codes, as it once did)
    breaks the daemon's floors contract, naming both modules."""
    p = _lint_with(tmp_path, "medusa_onboard/daemon/loop.py",
                   "from medusa_onboard.daemon.cli import EXIT_OK  # noqa")
    assert p.returncode != 0
    assert "medusa_onboard.daemon.loop -> medusa_onboard.daemon.cli" in p.stdout, p.stdout
