"""Compiled bytecode for a run's child processes when the interpreter writes none.

With ``PYTHONDONTWRITEBYTECODE`` set (or ``python -B``), a source tree installed in
editable mode has no ``__pycache__``, and every process of a run (the world, three
daemons, the emulated modems) compiles every module it imports from source. The MAVLink
dialect alone (``medusa_onboard/dialect/medusa.py``, 1.8 MB of mavgen output) takes about
1.2 s and 65-70 MB of peak resident memory (the compiler's syntax tree) to compile, in
each process. :func:`bytecode_cache` compiles ``medusa_onboard`` and ``sitl`` once, into a
temporary folder that exists for the run only (``python -m compileall`` with
``-X pycache_prefix``), and :func:`python_argv` starts each child with
``-X pycache_prefix=`` that folder: the children *read* that bytecode (the flag still
forbids writing any), the source tree stays untouched, and a source file changed since is
recompiled as usual (its bytecode records the source's mtime and size).

Where the interpreter writes bytecode (the default) or has a ``pycache_prefix`` of its
own, nothing is done: the children find their bytecode where Python keeps it.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import tempfile
from collections.abc import Iterator
from pathlib import Path

import medusa_onboard
import sitl

PACKAGES = (Path(medusa_onboard.__file__).parent, Path(sitl.__file__).parent)
"""The source folders compiled for the children (the project's own modules)."""


def needed() -> bool:
    """Whether this interpreter's children would compile the project's sources."""
    return bool(sys.flags.dont_write_bytecode or sys.dont_write_bytecode) and (
        sys.pycache_prefix is None)


@contextlib.contextmanager
def bytecode_cache() -> Iterator[Path | None]:
    """A temporary folder holding the bytecode of :data:`PACKAGES` (None when not
    :func:`needed`), removed on exit. A module that did not compile has no bytecode
    there: a child compiles it as before."""
    if not needed():
        yield None
        return
    with tempfile.TemporaryDirectory(prefix="medusa-pyc-") as d:
        argv = [sys.executable, "-X", f"pycache_prefix={d}", "-m", "compileall", "-q",
                "-j", "0", *map(str, PACKAGES)]
        subprocess.run(argv, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, check=False)
        yield Path(d)


def python_argv(module: str, cache: Path | None) -> list[str]:
    """``python [-X pycache_prefix=CACHE] -m MODULE``: the start of a child's command."""
    flags = [] if cache is None else ["-X", f"pycache_prefix={cache}"]
    return [sys.executable, *flags, "-m", module]
