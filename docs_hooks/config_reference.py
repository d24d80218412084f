"""The configuration reference, generated from the pydantic models at each docs build.

Every table of a mission file and of a vehicle config is a :class:`pydantic.BaseModel`
(:class:`medusa_onboard.common.config.Model`); this module walks those models from their
roots and writes one Markdown table per model: each field's name, type, default, bounds and
description. The text comes from the code alone, so the page cannot drift from it: a field
added to a model is on the next build's page.

A field's description is its ``Field(description=...)``; where it has none, the string
literal under it (an attribute docstring) or the ``#`` comment on its line; else it is left
empty. Pure: models in, Markdown out (``render``); :func:`project_reference` names the
project's roots.
"""

from __future__ import annotations

import ast
import inspect
import io
import math
import re
import textwrap
import tokenize
import types
import typing
from dataclasses import dataclass, field
from typing import Any, Literal, Union, get_args, get_origin

import annotated_types as at
from pydantic import BaseModel
from pydantic.fields import FieldInfo
from pydantic_core import PydanticUndefined


@dataclass(frozen=True)
class Root:
    """A file (or a table given as a dict in another model) documented from ``model``."""

    title: str
    table: str  # the TOML table it is read from ('' = the top of the file)
    model: type[BaseModel]
    intro: str = ""


@dataclass
class _Section:
    model: type[BaseModel]
    anchor: str
    tables: list[str] = field(default_factory=list)


# ------------------------------------------------------------------ one field's cells


def _is_model(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, BaseModel)


def nested_models(tp: Any) -> list[type[BaseModel]]:
    """The models a field's annotation holds (itself, in a union, a list, a tuple, a dict)."""
    if _is_model(tp):
        return [tp]
    out: list[type[BaseModel]] = []
    for arg in get_args(tp):
        for m in nested_models(arg):
            if m not in out:
                out.append(m)
    return out


def _is_array(tp: Any) -> bool:
    """A list or tuple of models (a TOML array of tables), maybe optional."""
    origin = get_origin(tp)
    if origin in (Union, types.UnionType):
        return any(_is_array(a) for a in get_args(tp))
    return origin in (list, tuple) and bool(nested_models(tp))


def type_text(tp: Any, link: typing.Callable[[type[BaseModel]], str]) -> str:
    """A field's annotation in words, each model as ``link(model)``."""
    origin = get_origin(tp)
    args = get_args(tp)
    if tp is type(None):
        return "none"
    if _is_model(tp):
        return link(tp)
    if origin is Literal:
        return " or ".join(f'`{a!r}`'.replace("'", '"') for a in args)
    if origin in (Union, types.UnionType):
        return " or ".join(type_text(a, link) for a in args)
    if origin is typing.Annotated:
        return type_text(args[0], link)
    if origin in (list, tuple, set, frozenset):
        if origin is tuple and not (len(args) == 2 and args[1] is Ellipsis):
            return "[" + ", ".join(type_text(a, link) for a in args) + "]"
        return f"list of {type_text(args[0], link)}" if args else "list"
    if origin is dict:
        if not args:
            return "table"
        return f"table of {type_text(args[0], link)} -> {type_text(args[1], link)}"
    if tp is Any:
        return "any"
    return getattr(tp, "__name__", str(tp))


def _value_text(v: Any) -> str:
    if v is None:
        return "none"
    if isinstance(v, bool):
        return str(v).lower()
    if isinstance(v, float) and math.isinf(v):
        return "inf" if v > 0 else "-inf"
    if isinstance(v, BaseModel):
        return "(its table)"
    if isinstance(v, str):
        return f'"{v}"'
    if isinstance(v, (tuple, list)):
        return "[" + ", ".join(_value_text(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_value_text(x)}" for k, x in v.items()) + "}"
    return repr(v)


def default_text(f: FieldInfo) -> str:
    """``required``, or the default as TOML would write it."""
    if f.default_factory is not None:
        return _value_text(f.default_factory())  # type: ignore[call-arg]
    if f.default is PydanticUndefined:
        return "required"
    return _value_text(f.default)


_BOUNDS = ((at.Gt, "gt", "> {}"), (at.Ge, "ge", ">= {}"), (at.Lt, "lt", "< {}"),
           (at.Le, "le", "<= {}"), (at.MinLen, "min_length", "at least {} long"),
           (at.MaxLen, "max_length", "at most {} long"))


def bounds_text(f: FieldInfo) -> str:
    """The field's constraints (``> 0``, ``<= 255``, a pattern), or ''."""
    out = []
    for m in f.metadata:
        for cls, attr, fmt in _BOUNDS:
            if isinstance(m, cls):
                out.append(fmt.format(_value_text(getattr(m, attr))))
        pattern = getattr(m, "pattern", None)
        if pattern:
            out.append(f"matches `{pattern}`")
    return ", ".join(out)


def _source_notes(model: type[BaseModel]) -> dict[str, str]:
    """Field name -> its attribute docstring or ``#`` comment, from the class's source."""
    try:
        src = textwrap.dedent(inspect.getsource(model))
    except (OSError, TypeError):
        return {}
    try:
        body = ast.parse(src).body[0].body  # type: ignore[attr-defined]
    except (SyntaxError, IndexError, AttributeError):
        return {}
    comments: dict[int, str] = {}
    for tok in tokenize.generate_tokens(io.StringIO(src).readline):
        if tok.type == tokenize.COMMENT:
            comments[tok.start[0]] = tok.string.lstrip("#").strip()
    notes: dict[str, str] = {}
    for i, node in enumerate(body):
        if not (isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name)):
            continue
        nxt = body[i + 1] if i + 1 < len(body) else None
        if (isinstance(nxt, ast.Expr) and isinstance(nxt.value, ast.Constant)
                and isinstance(nxt.value.value, str)):
            notes[node.target.id] = " ".join(nxt.value.value.split())
            continue
        end = node.end_lineno or node.lineno
        said = [comments[n] for n in range(node.lineno, end + 1) if n in comments]
        if said:
            notes[node.target.id] = " ".join(said)
    return notes


def description_text(model: type[BaseModel], name: str) -> str:
    """The field's description, else its note in the source of the class defining it,
    else (a table) the first paragraph of its model's docstring."""
    f = model.model_fields[name]
    if f.description:
        return " ".join(f.description.split()).replace("``", "`")
    for cls in model.__mro__:
        if _is_model(cls) and name in cls.__dict__.get("__annotations__", {}):
            note = _source_notes(cls).get(name, "")
            if note:
                return note
            break
    subs = nested_models(f.annotation)
    return model_doc(subs[0]) if len(subs) == 1 else ""


def _cell(text: str) -> str:
    return text.replace("|", "\\|").replace("\n", " ")


# ------------------------------------------------------------------ the page


def _anchor(model: type[BaseModel], taken: set[str]) -> str:
    base = re.sub(r"[^a-z0-9]+", "-", model.__name__.lower()).strip("-")
    anchor, n = base, 2
    while anchor in taken:
        anchor, n = f"{base}-{n}", n + 1
    taken.add(anchor)
    return anchor


def _walk(roots: list[Root]) -> list[_Section]:
    """Every model under the roots, once each, in the order met, with the tables it is at."""
    sections: dict[type[BaseModel], _Section] = {}
    taken: set[str] = set()
    queue: list[tuple[type[BaseModel], str]] = [(r.model, r.table) for r in roots]
    while queue:
        model, table = queue.pop(0)
        if model not in sections:
            sections[model] = _Section(model, _anchor(model, taken))
        sec = sections[model]
        if table in sec.tables:
            continue
        sec.tables.append(table)
        base = table.removesuffix("[]")
        for name, f in model.model_fields.items():
            many = "[]" if _is_array(f.annotation) else ""
            for sub in nested_models(f.annotation):
                queue.append((sub, (f"{base}.{name}" if base else name) + many))
    return list(sections.values())


def _table_text(table: str) -> str:
    if not table:
        return "the top of the file"
    if table.endswith("[]"):
        return f"`[[{table[:-2]}]]`"
    return f"`[{table}]`"


def model_doc(model: type[BaseModel]) -> str:
    """The first paragraph of the model's docstring (none: ''), in Markdown's backticks."""
    doc = model.__doc__
    if not doc or doc is BaseModel.__doc__:
        return ""
    text = " ".join(inspect.cleandoc(doc).split("\n\n")[0].split())
    return re.sub(r":\w+:`~?([^`]+)`", r"`\1`", text).replace("``", "`")


def render(roots: list[Root], header: str = "") -> str:
    """The reference page: per root its intro, then a table per model met under it."""
    sections = _walk(roots)
    by_model = {s.model: s for s in sections}

    def link(m: type[BaseModel]) -> str:
        return f"[{m.__name__}](#{by_model[m].anchor})"

    lines = [header] if header else []
    done: set[type[BaseModel]] = set()
    for root in roots:
        lines += [f"## {root.title}", ""]
        if root.intro:
            lines += [root.intro, ""]
        for sec in _walk([root]):
            if sec.model in done:
                continue
            done.add(sec.model)
            full = by_model[sec.model]
            where = ", ".join(_table_text(t) for t in full.tables)
            lines += [f"### {sec.model.__name__} {{#{full.anchor}}}", ""]
            lines += [f"At {where}. " + model_doc(sec.model), ""]
            lines += ["| key | type | default | bounds | description |",
                      "|---|---|---|---|---|"]
            for name, f in sec.model.model_fields.items():
                cells = [f"`{name}`", type_text(f.annotation, link), default_text(f),
                         bounds_text(f), description_text(sec.model, name)]
                lines.append("| " + " | ".join(_cell(c) for c in cells) + " |")
            lines.append("")
    return "\n".join(lines)


HEADER = """# Configuration reference

Generated from the configuration models (pydantic) each time the site is built
(`docs_hooks/config_reference.py`), so it says what the code reads. Every table refuses
unknown keys, and every float refuses `nan` and `inf` except where the default is `inf`
("never"). A bad value stops the command before any work with the file, the dotted key and
the reason. Types: "list of X" is a TOML array, "table" a TOML table; a model's name links
to its table below.
"""


def project_roots() -> list[Root]:
    """The project's configuration files and the tables given as dicts inside them."""
    from medusa_onboard.daemon.vehicle_config import VehicleFile
    from medusa_onboard.links.modem import (
        CanModemConfig,
        EvologicsModemConfig,
        SerialModemConfig,
        SimulatedModemConfig,
    )
    from medusa_onboard.roles.follower_config import FollowerConfig
    from medusa_onboard.roles.leader import LeaderCoreConfig
    from sitl.mission import Mission

    return [
        Root("Mission file", "", Mission,
             "`configs/missions/*.toml`, read by `medusa-sitl` and, for its plan (path, "
             "formation, ranging, fleet, cores), by every daemon. `extends = \"other.toml\"` "
             "takes another mission and changes only what is written."),
        Root("The follower's core", "follower.core", FollowerConfig,
             "`[follower.core]` of a mission (and `core` of a `[[fleet.followers]]` entry, "
             "merged over it): the onboard tuning of the follower. The plan sets `sysid`, "
             "`followers`, `d`, `slot` and `speed_prior` from the mission."),
        Root("The leaders' core", "leaders.core", LeaderCoreConfig,
             "`[leaders.core]` of a mission: the onboard tuning of both leaders."),
        Root("Vehicle config", "", VehicleFile,
             "`configs/vehicles/*.toml`, read by `medusa-onboard --vehicles`: who the "
             "vehicle is and, per profile, which links it opens."),
        Root("Modems", "profile.hardware.modem", SerialModemConfig,
             "The `modem` table of a profile, chosen by its `kind`: `serial` here, "
             "`can`, `evologics` and (sim profile) `simulated` below."),
        Root("CAN modem", "profile.hardware.modem", CanModemConfig),
        Root("EvoLogics S2C modem", "profile.hardware.modem", EvologicsModemConfig,
             "Also `[profile.sim] evologics` for a mission with `[sitl] modem = "
             "\"evologics\"` (there `host`, `port`, `local_address` and `sound_speed` are "
             "derived)."),
        Root("Simulated modem", "profile.sim.modem", SimulatedModemConfig),
    ]


def project_reference() -> str:
    """The whole configuration reference page of this project."""
    return render(project_roots(), HEADER)
