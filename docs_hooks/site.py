"""mkdocs hooks (``hooks:`` in mkdocs.yml): the pages the site builds from the code.

- ``configuration.md``: the configuration reference, generated from the pydantic models at
  every build (:mod:`docs_hooks.config_reference`), so it cannot drift from the code;
- ``benchmarks.md``: ``benchmarks/README.md``, which lives beside its scripts (outside
  ``docs/``), taken in as it is on disk, its links into the repository made absolute
  repository paths the site does not check (they are files, not pages).

Both are added in ``on_files``, before the navigation is built, so ``mkdocs build --strict``
checks links to them like any page's.
"""

from __future__ import annotations

import re
import sys
from pathlib import Path

from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parent.parent
if str(ROOT) not in sys.path:  # the hook runs from mkdocs, the project may not be installed
    sys.path.insert(0, str(ROOT))

from docs_hooks.config_reference import project_reference  # noqa: E402

BENCHMARKS = ROOT / "benchmarks" / "README.md"
_LINK = re.compile(r"(!?\[[^\]]*\])\((?!https?://|#)([^)]+)\)")


def benchmarks_page(text: str) -> str:
    """``benchmarks/README.md`` as a site page: a link into ``docs/`` (a figure) points at
    the site's copy; any other relative link (a script) becomes its repository path, in
    code, since the site holds no such file."""

    def one(m: re.Match[str]) -> str:
        label, target = m.group(1), m.group(2)
        if target.startswith("../docs/"):
            return f"{label}({target.removeprefix('../docs/')})"
        return f"{label.lstrip('!').strip('[]')} (`benchmarks/{target}`)"

    return _LINK.sub(one, text)


def on_files(files: Files, config) -> Files:
    """Add the generated pages to the site's files."""
    files.append(File.generated(config, "configuration.md", content=project_reference()))
    files.append(File.generated(config, "benchmarks.md",
                                content=benchmarks_page(BENCHMARKS.read_text())))
    return files
