"""Regenerate ``medusa.py`` from ``medusa.xml`` with pymavlink's mavgen.

Usage::

    python -m medusa_onboard.dialect.generate           # rewrite medusa.py in place
    python -m medusa_onboard.dialect.generate --check   # exit 1 if medusa.py is stale

The generator runs with language Python and **wire protocol 2.0**: with the default 1.0,
mavgen silently drops every message id above 255, i.e. both of ours (43000, 43001).

``medusa.xml`` includes ``common.xml``, which in turn includes ``standard.xml`` and
``minimal.xml``. These are taken from the installed pymavlink package and copied, with
``medusa.xml``, into a temporary directory, because mavgen resolves includes relative to the
including file. The output therefore depends on the installed pymavlink version (its
``common.xml`` and its code templates); ``--check`` tells when the committed file no longer
matches. The result is an ordinary mavgen dialect module, so it can also be copied to
``pymavlink/dialects/v20/medusa.py`` for ``mavlogdump.py --dialect medusa``.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import shutil
import sys
import tempfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
XML_PATH = HERE / "medusa.xml"
PY_PATH = HERE / "medusa.py"

_INCLUDE_RE = re.compile(r"<include>\s*([^<\s]+)\s*</include>")


def definitions_dir() -> Path:
    """Directory of the installed pymavlink that holds ``common.xml``.

    Source checkouts keep the XML in ``message_definitions/v1.0``; the wheels on PyPI ship
    them beside the generated modules in ``pymavlink/dialects/v20``. Both are tried.
    """
    import pymavlink

    root = Path(pymavlink.__file__).resolve().parent
    candidates = [
        root / "message_definitions" / "v1.0",
        root.parent / "message_definitions" / "v1.0",
        root / "dialects" / "v20",
    ]
    for d in candidates:
        if (d / "common.xml").is_file():
            return d
    raise FileNotFoundError(
        "common.xml not found in the installed pymavlink; looked in "
        + ", ".join(str(d) for d in candidates)
    )


def _copy_with_includes(name: str, src_dir: Path, dst_dir: Path) -> None:
    """Copy ``src_dir/name`` and, recursively, every file it includes into ``dst_dir``."""
    if (dst_dir / name).exists():
        return
    src = src_dir / name
    shutil.copyfile(src, dst_dir / name)
    for inc in _INCLUDE_RE.findall(src.read_text(encoding="utf-8")):
        _copy_with_includes(inc, src_dir, dst_dir)


def generate(out_path: Path, xml_path: Path = XML_PATH) -> None:
    """Run mavgen (Python, wire protocol 2.0) on ``xml_path``, writing ``out_path``.

    Raises RuntimeError if mavgen reports a failure (its console output is attached).
    """
    from pymavlink.generator import mavgen, mavparse

    defs = definitions_dir()
    with tempfile.TemporaryDirectory(prefix="medusa_mavgen_") as tmp:
        tmp_dir = Path(tmp)
        shutil.copyfile(xml_path, tmp_dir / xml_path.name)
        for inc in _INCLUDE_RE.findall(xml_path.read_text(encoding="utf-8")):
            _copy_with_includes(inc, defs, tmp_dir)
        tmp_out = tmp_dir / out_path.name
        opts = mavgen.Opts(
            output=str(tmp_out),
            wire_protocol=mavparse.PROTOCOL_2_0,
            language="Python",
            validate=True,
        )
        log = io.StringIO()
        try:
            with contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
                ok = mavgen.mavgen(opts, [str(tmp_dir / xml_path.name)])
        except SystemExit as e:  # mavgen calls exit() on some XML errors
            raise RuntimeError(f"mavgen exited ({e.code}):\n{log.getvalue()}") from None
        if not ok or not tmp_out.is_file():
            raise RuntimeError(f"mavgen failed:\n{log.getvalue()}")
        out_path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(tmp_out, out_path)


def is_up_to_date(py_path: Path = PY_PATH, xml_path: Path = XML_PATH) -> bool:
    """True if regenerating from ``xml_path`` gives exactly the bytes of ``py_path``."""
    with tempfile.TemporaryDirectory(prefix="medusa_check_") as tmp:
        fresh = Path(tmp) / py_path.name
        generate(fresh, xml_path)
        return py_path.is_file() and fresh.read_bytes() == py_path.read_bytes()


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point; returns the process exit code."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--check",
        action="store_true",
        help="regenerate into a temporary directory; exit 1 if medusa.py differs",
    )
    args = parser.parse_args(argv)
    if args.check:
        if is_up_to_date():
            print(f"{PY_PATH.name} is up to date")
            return 0
        print(
            f"{PY_PATH} differs from mavgen output; run python -m medusa_onboard.dialect.generate",
            file=sys.stderr,
        )
        return 1
    generate(PY_PATH)
    print(f"wrote {PY_PATH}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
