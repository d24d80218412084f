"""The configuration reference generator (docs_hooks/config_reference.py): each field of a
model is a row with its name, type, default, bounds and description, so a field added to a
model is on the page at the next build; every field of the project's configuration models
is there."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Literal

from pydantic import Field

from medusa_onboard.common.config import Model

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from docs_hooks.config_reference import (  # noqa: E402
    Root,
    _walk,
    project_reference,
    project_roots,
    render,
)


class Inner(Model):
    """An inner table.

    Its second paragraph is not shown."""

    gain: float = Field(0.5, ge=0, lt=2, description="a gain [1/s]")


class Item(Model):
    name: str = Field(min_length=1)  # what the item is called


class Knobs(Model):
    """The knobs of a test."""

    side: float = Field(13.0, gt=0, description="side of the triangle [m]")
    mode: Literal["a", "b"] = "a"
    """which way it goes"""
    inner: Inner = Inner()
    items: list[Item] = Field(default_factory=list)
    limit: float = Field(float("inf"), gt=0, description="inf = never [s]")


def row(page: str, name: str) -> str:
    rows = [line for line in page.splitlines() if line.startswith(f"| `{name}` |")]
    assert len(rows) == 1, (name, rows)
    return rows[0]


def cells(page: str, name: str) -> list[str]:
    return [c.strip() for c in row(page, name).strip("|").split(" | ")]


def test_a_field_added_to_a_model_appears_with_its_type_default_bounds_and_description():
    class MoreKnobs(Knobs):
        new_knob: int | None = Field(3, ge=1, le=255, description="a new knob [count]")

    before = render([Root("Knobs", "knobs", Knobs)])
    after = render([Root("Knobs", "knobs", MoreKnobs)])
    assert "`new_knob`" not in before
    assert cells(after, "new_knob") == [
        "`new_knob`", "int or none", "3", ">= 1, <= 255", "a new knob [count]"]
    assert cells(after, "side") == cells(before, "side")


def test_types_defaults_and_descriptions_from_fields_docstrings_and_comments():
    page = render([Root("Knobs", "knobs", Knobs)])
    assert cells(page, "side") == ["`side`", "float", "13.0", "> 0", "side of the triangle [m]"]
    assert cells(page, "mode") == ["`mode`", '`"a"` or `"b"`', '"a"', "", "which way it goes"]
    assert cells(page, "limit")[2] == "inf"
    assert cells(page, "gain") == ["`gain`", "float", "0.5", ">= 0, < 2", "a gain [1/s]"]
    assert cells(page, "name") == ["`name`", "str", "required", "at least 1 long",
                                   "what the item is called"]
    # a table: a link to its section, described by its docstring's first paragraph
    assert cells(page, "inner") == ["`inner`", "[Inner](#inner)", "(its table)", "",
                                    "An inner table."]
    assert cells(page, "items")[1:3] == ["list of [Item](#item)", "[]"]
    assert "### Inner {#inner}\n\nAt `[knobs.inner]`. An inner table." in page
    assert "At `[[knobs.items]]`." in page
    assert "second paragraph" not in page


def test_every_field_of_the_project_models_is_on_the_page():
    page = project_reference()
    sections = _walk(project_roots())
    assert len(sections) > 40
    for sec in sections:
        assert f"{{#{sec.anchor}}}" in page, sec.model
        for name in sec.model.model_fields:
            assert f"| `{name}` |" in page, (sec.model.__name__, name)
    assert "At `[follower.core.modes]`." in page
    assert "At `[[fleet.followers]]`." in page
    lost = [r for r in page.splitlines() if r.startswith("| `lost_after` |")]
    assert any("| 12.0 | > 0 |" in r for r in lost), lost
