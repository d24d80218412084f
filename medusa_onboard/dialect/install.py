"""Install the ``medusa`` dialect where pymavlink's tools look for dialects.

Usage::

    python -m medusa_onboard.dialect.install            # copy into the installed pymavlink
    python -m medusa_onboard.dialect.install --check    # exit 1 if missing or different
    medusa-monitor install-dialect [--check]            # the same

``mavutil.set_dialect(name)`` (used by ``mavlogdump.py --dialect NAME``, MAVProxy, ...)
imports ``pymavlink.dialects.v20.NAME`` with MAVLINK20 set (which mavlogdump does by
default) and ``pymavlink.dialects.v10.NAME`` without it (MAVProxy's default). This copies
the committed ``medusa.py`` (mavgen output, wire protocol 2.0, which also decodes MAVLink 1
frames) and its source ``medusa.xml`` into both package directories of the pymavlink this
interpreter imports, so that afterwards::

    mavlogdump.py --dialect medusa logs/follower.tlog

decodes MEDUSA_RANGE_PING, MEDUSA_RANGE_REPLY and MEDUSA_COORDINATION (and every
``common.xml`` message). Run it again after regenerating the dialect or upgrading
pymavlink (an upgrade replaces the package directory).
"""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from medusa_onboard.dialect.generate import PY_PATH, XML_PATH


def target_dir() -> Path:
    """``pymavlink/dialects/v20`` of the pymavlink this interpreter imports."""
    import pymavlink.dialects.v20 as v20

    return Path(v20.__file__).resolve().parent


def target_dirs() -> list[Path]:
    """``pymavlink/dialects/v10`` and ``v20``: where MAVLink 1 and MAVLink 2 readers look."""
    import pymavlink.dialects.v10 as v10

    return [Path(v10.__file__).resolve().parent, target_dir()]


def installed_path(directory: Path | None = None) -> Path:
    return (directory or target_dir()) / PY_PATH.name


def is_installed(directory: Path | None = None) -> bool:
    """True if the installed ``medusa.py`` is byte for byte the committed one."""
    dst = installed_path(directory)
    return dst.is_file() and dst.read_bytes() == PY_PATH.read_bytes()


def install(directory: Path | None = None) -> Path:
    """Copy ``medusa.py`` and ``medusa.xml`` into ``directory`` (default :func:`target_dir`);
    returns the installed module path. Raises OSError (e.g. no write permission)."""
    d = directory or target_dir()
    dst = installed_path(d)
    tmp = dst.with_name(dst.name + ".tmp")
    shutil.copyfile(PY_PATH, tmp)
    tmp.replace(dst)  # atomic: a concurrent import never sees half a file
    shutil.copyfile(XML_PATH, d / XML_PATH.name)
    stale = d / "__pycache__"
    for pyc in stale.glob(f"{PY_PATH.stem}.*.pyc") if stale.is_dir() else ():
        pyc.unlink(missing_ok=True)
    return dst


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if the installed dialect is missing or differs")
    args = parser.parse_args(argv)
    dirs = target_dirs()
    if args.check:
        stale = [installed_path(d) for d in dirs if not is_installed(d)]
        for d in dirs:
            if is_installed(d):
                print(f"{installed_path(d)} is up to date")
        for p in stale:
            print(f"{p} is missing or stale; run python -m medusa_onboard.dialect.install",
                  file=sys.stderr)
        return 1 if stale else 0
    for d in dirs:
        try:
            dst = install(d)
        except OSError as e:
            print(f"cannot install the medusa dialect into {d}: {e}", file=sys.stderr)
            return 1
        print(f"installed {dst}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
