"""The grid of a sweep: swept mission keys, their product with the seeds, stable run ids.

``--set KEY=V1,V2,...`` names a dotted mission key (``channel.loss_prob``,
``follower.core.formation.khp``) and its values, each read as a TOML scalar (``13``,
``13.0``, ``0.2``, ``true``, ``inf``, ``"text"``; a bare word such as ``ranges`` is a string).
The runs of a sweep are the cartesian product of every ``--set`` list, in the order the flags
were given, times the seeds ``1 .. N`` of ``--seeds N`` (innermost). The mission file's own
``seed`` is not used: seed ``s`` of a sweep is the same run whatever the file says, and
``--seeds 20`` after ``--seeds 10`` adds seeds 11..20 to the same folder.

A sweep of two or more mission files has one more swept key, :data:`MISSION_KEY`
(``mission``), first in the grid (outermost), whose values are the files' stems in the order
given (``harsh`` for ``configs/missions/harsh.toml``; two files with the same stem are
refused); a point's mission file is looked up from its value (:func:`mission_files`), and
the key is no mission table (:attr:`RunPoint.overrides` leaves it out; ``--set mission`` is
refused). A sweep of one file has no such key: its grid, ids and tables are those of a
single-mission sweep.

A run's id, its folder name under ``DIR/runs/``, is readable and depends only on its values:
``KEY=VALUE`` for each swept key in sorted key order, then ``seed=S``, joined by ``__``
(``channel.loss_prob=0.2__formation.d=13.0__seed=3``; with several missions
``channel.loss_prob=0.2__mission=harsh__seed=3``). Where a value holds characters unfit
for a folder name, or the id would pass :data:`MAX_ID_LENGTH`, the offending characters
become ``-`` and ``~`` plus a hash of the exact id is appended, so ids stay distinct.

Standard library only: ``medusa-sitl`` checks these flags before importing the simulator.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import re
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

Scalar = bool | int | float | str
SEED_KEY = "seed"
MISSION_KEY = "mission"
"""The swept key of a sweep of several mission files: its values are the files' stems."""
MAX_ID_LENGTH = 120
"""Longest run id (a folder name) before it is shortened with a hash [characters]."""

_KEY_PART = re.compile(r"[A-Za-z0-9_-]+")  # a TOML bare key
_UNSAFE = re.compile(r"[^A-Za-z0-9._=+-]")  # never '~': only a hashed id holds one


class GridError(ValueError):
    """Swept keys or values that cannot make a sweep; the message starts with the flag."""


@dataclass(frozen=True)
class Param:
    """One swept mission key (dotted) and its values, in the order given."""

    key: str
    values: tuple[Scalar, ...]


@dataclass(frozen=True)
class RunPoint:
    """One run of a sweep: a value for each swept key (in flag order) and a seed."""

    params: tuple[tuple[str, Scalar], ...]
    seed: int

    @property
    def run_id(self) -> str:
        """The run's id and folder name (see the module docstring)."""
        return run_id(self.params, self.seed)

    @property
    def overrides(self) -> dict:
        """The swept values as nested mission tables, for ``load_mission(overrides=...)``
        (without :data:`MISSION_KEY`, which picks the file, not a value in it)."""
        return overrides({k: v for k, v in self.params if k != MISSION_KEY})

    @property
    def mission(self) -> str | None:
        """The stem of the point's mission file in a sweep of several, else None."""
        value = dict(self.params).get(MISSION_KEY)
        return None if value is None else str(value)


def parse_scalar(text: str) -> Scalar:
    """One value of ``--set``, read as a TOML scalar; a bare word is a string."""
    t = text.strip()
    if not t:
        raise ValueError("empty value")
    try:
        table = tomllib.loads(f"v = {t}")
    except tomllib.TOMLDecodeError:
        if any(c in t for c in "\n\"'[]{}"):
            raise ValueError(f"{t!r} is not a TOML scalar") from None
        return t
    v = table.get("v")
    if len(table) != 1 or not isinstance(v, bool | int | float | str):
        raise ValueError(f"{t!r} is not a TOML scalar (a number, boolean or string)")
    return v


def format_value(v: Scalar) -> str:
    """A value as written in run ids, ``runs.csv`` and ``summary.md``; reading it back with
    :func:`parse_scalar` gives the same value (a string that would read as another type,
    such as ``"13"``, is written quoted)."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        return ("inf" if v > 0 else "-inf") if math.isinf(v) else repr(v)
    if isinstance(v, int):
        return str(v)
    try:
        back = parse_scalar(v)
    except ValueError:
        back = None
    return v if isinstance(back, str) and back == v else json.dumps(v, ensure_ascii=False)


def check_key(key: str) -> None:
    """A dotted mission key: bare TOML keys joined by dots."""
    if not key or not all(_KEY_PART.fullmatch(p) for p in key.split(".")):
        raise ValueError(f"{key!r} is not a dotted mission key (such as formation.d)")


def parse_set(text: str) -> Param:
    """``KEY=V1,V2,...`` as a :class:`Param` (``ValueError`` says what is wrong)."""
    key, eq, values = text.partition("=")
    key = key.strip()
    if not eq:
        raise ValueError(f"{text!r}: expected KEY=V1,V2,... (such as formation.d=12.0,13.0)")
    check_key(key)
    vals = tuple(parse_scalar(v) for v in values.split(","))
    seen: list[tuple[type, Scalar]] = []
    for v in vals:
        if (type(v), v) in seen:
            raise ValueError(f"{key}: value {format_value(v)} is given twice")
        seen.append((type(v), v))
    return Param(key, vals)


def check_params(params: Sequence[Param]) -> None:
    """Keys that cannot be swept together: the seed, a key given twice, or a key and one of
    its own sub-keys (a value and a table at once)."""
    keys = [p.key for p in params]
    for i, k in enumerate(keys):
        if k == SEED_KEY:
            raise GridError(f"--set {k}: the seeds are 1..N of --seeds, not a swept key")
        if k in keys[:i]:
            raise GridError(f"--set {k}: given twice (give all its values in one --set)")
        for other in keys[:i]:
            a, b = sorted((k, other), key=len)
            if b.startswith(a + "."):
                raise GridError(f"--set {b}: conflicts with --set {a} ({a} would be a value "
                                "and a table at once)")


def check_sets(params: Sequence[Param]) -> None:
    """The ``--set`` flags of a sweep: :func:`check_params`, and never :data:`MISSION_KEY`
    (the mission files are the positional arguments)."""
    for p in params:
        if p.key == MISSION_KEY:
            raise GridError(f"--set {p.key}: the missions are the mission files given, "
                            "not a swept key")
    check_params(params)


def mission_files(paths: Sequence[str | Path]) -> dict[str, Path]:
    """The mission files of a sweep by their stems (the values of :data:`MISSION_KEY`),
    in the order given; two files with the same stem are refused."""
    if not paths:
        raise GridError("MISSION: give at least one mission file")
    out: dict[str, Path] = {}
    for path in map(Path, paths):
        if path.stem in out:
            raise GridError(f"MISSION {out[path.stem]} and {path}: both are named "
                            f"{path.stem!r} in run ids (a sweep of several missions names "
                            "each by its file name without .toml); rename one")
        out[path.stem] = path
    return out


def mission_param(paths: Sequence[str | Path]) -> Param | None:
    """The swept :data:`MISSION_KEY` of a sweep of ``paths``: their stems, or None for one
    file (see the module docstring)."""
    files = mission_files(paths)
    return Param(MISSION_KEY, tuple(files)) if len(files) > 1 else None


def overrides(assignment: Mapping[str, Scalar]) -> dict:
    """Dotted keys and their values as nested tables: ``{"channel.loss_prob": 0.2}`` gives
    ``{"channel": {"loss_prob": 0.2}}``. Keys must not be prefixes of each other."""
    out: dict = {}
    for key, v in assignment.items():
        *tables, last = key.split(".")
        here = out
        for t in tables:
            here = here.setdefault(t, {})
        here[last] = v
    return out


def run_id(params: Iterable[tuple[str, Scalar]], seed: int) -> str:
    """The id of the run with these swept values and seed (see the module docstring)."""
    exact = "__".join([f"{k}={format_value(v)}" for k, v in sorted(params)]
                      + [f"{SEED_KEY}={seed}"])
    safe = _UNSAFE.sub("-", exact)
    if safe == exact and len(safe) <= MAX_ID_LENGTH:
        return safe
    digest = hashlib.sha256(exact.encode("utf-8")).hexdigest()[:12]
    return f"{safe[:MAX_ID_LENGTH - len(digest) - 1]}~{digest}"


def seeds(n: int) -> range:
    """The seeds of ``--seeds n``: 1 .. n."""
    return range(1, n + 1)


def seeds_text(n: int) -> str:
    """The seeds of ``--seeds n`` as text: ``1..n``."""
    s = seeds(n)
    return f"{s.start}..{s.stop - 1}"


def numeric_params(params: Sequence[Param]) -> list[Param]:
    """The swept keys a metric can be plotted against: two or more values, all numbers."""
    return [p for p in params if len(p.values) >= 2 and all(
        isinstance(v, int | float) and not isinstance(v, bool) for v in p.values)]


def expand(params: Sequence[Param], n_seeds: int) -> list[RunPoint]:
    """Every run of the sweep: the product of the values of ``params`` (flag order, the
    last key varying fastest) times :func:`seeds` (innermost)."""
    check_params(params)
    keys = [p.key for p in params]
    points = [RunPoint(tuple(zip(keys, combo, strict=True)), s)
              for combo in itertools.product(*(p.values for p in params))
              for s in seeds(n_seeds)]
    ids = [p.run_id for p in points]
    if len(set(ids)) != len(ids):
        dup = next(i for i in ids if ids.count(i) > 1)
        raise GridError(f"--set: two runs would share the id {dup} (values that only differ "
                        "by their type?)")
    return points
