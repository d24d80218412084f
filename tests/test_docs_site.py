"""The documentation site builds with ``mkdocs build --strict`` (mkdocs.yml): every link and
anchor resolves, every page of docs/ is in the nav, and the generated pages (the
configuration reference, the benchmarks) are there. Needs the ``docs`` extra."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytest.importorskip("mkdocs", reason="mkdocs is the docs extra: pip install -e '.[docs]'")
pytest.importorskip("material", reason="mkdocs-material is the docs extra: "
                    "pip install -e '.[docs]'")


def build(root: Path, site: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    return subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--site-dir", str(site)],
        cwd=root, env=env, capture_output=True, text=True, timeout=170)


def test_the_site_builds_with_strict_links(tmp_path: Path) -> None:
    done = build(ROOT, tmp_path / "site")
    assert done.returncode == 0, done.stderr
    reference = (tmp_path / "site" / "configuration" / "index.html").read_text()
    for text in ("follower.core.modes", "lost_after", "profile.hardware.vehicle",
                 "fleet.followers"):
        assert text in reference, text
    assert (tmp_path / "site" / "benchmarks" / "index.html").exists()
    assert (tmp_path / "site" / "hardware" / "index.html").exists()


def copy_project(dest: Path) -> Path:
    for name in ("docs", "docs_hooks", "benchmarks"):
        shutil.copytree(ROOT / name, dest / name,
                        ignore=shutil.ignore_patterns("*.py[co]", "__pycache__", "*.py")
                        if name == "benchmarks" else shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "mkdocs.yml", dest / "mkdocs.yml")
    return dest


def test_a_broken_link_or_a_page_left_out_of_the_nav_fails_the_build(tmp_path: Path) -> None:
    proj = copy_project(tmp_path / "broken-link")
    with (proj / "docs" / "status.md").open("a") as f:
        f.write("\nSee [the missing page](missing.md).\n")
    done = build(proj, tmp_path / "site1")
    assert done.returncode != 0
    assert "missing.md" in done.stderr

    proj = copy_project(tmp_path / "orphan")
    (proj / "docs" / "orphan.md").write_text("# A page nobody links\n")
    done = build(proj, tmp_path / "site2")
    assert done.returncode != 0
    assert "orphan.md" in done.stderr
