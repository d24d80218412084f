"""Typed, validated configuration: TOML files parsed into pydantic models.

A bad value stops the program before it starts with :class:`ConfigError`, which names the
file, the key (dotted path) and the reason. pydantic is used instead of hand-written
checks because it gives typed models, range constraints and error locations for free.

Non-finite numbers: every float of every :class:`Model` refuses ``nan``, ``inf`` and
``-inf`` ("Input should be a finite number"), in mission files, vehicle configs and
``--set`` values alike, since each of them is validated through a :class:`Model`. The
exceptions are explicit: a float field whose *default* is ``inf`` (``abort_after_lost``,
``stale_after``, ``rate_horizon``: "inf = never" in their descriptions, the paper
variant's values) accepts ``inf`` (:meth:`Model.__pydantic_init_subclass__`), and so does
one that says ``Field(..., allow_inf_nan=True)`` with a bound that refuses ``nan``
(``refresh_period``: "inf = pure event triggering"; ``long_step_max``: "inf = the plain
update"); :func:`inf_fields` lists them.
"""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ConfigDict, Field, ValidationError
from pydantic.fields import FieldInfo


class ConfigError(Exception):
    """A configuration file is missing, malformed or holds an invalid value."""

    def __init__(self, file: str | Path, key: str, reason: str) -> None:
        self.file = str(file)
        self.key = key
        self.reason = reason
        super().__init__(f"{self.file}: {key or '<file>'}: {reason}")


class Model(BaseModel):
    """Base for every config section: immutable, unknown keys rejected (catches typos),
    non-finite floats refused except in a field whose default is ``inf`` (see the module
    docstring)."""

    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @classmethod
    def __pydantic_init_subclass__(cls, **kwargs: Any) -> None:
        """A ``float`` field whose default is ``inf`` accepts ``inf`` (its documented
        "never"); ``nan`` stays refused by its bound (each such field has ``gt=0``)."""
        super().__pydantic_init_subclass__(**kwargs)
        never = [n for n, f in cls.model_fields.items() if _default_is_inf(f)]
        for name in never:
            cls.model_fields[name] = FieldInfo.merge_field_infos(
                cls.model_fields[name], Field(allow_inf_nan=True))
        if never:
            cls.model_rebuild(force=True)


def _default_is_inf(f: FieldInfo) -> bool:
    return f.annotation is float and isinstance(f.default, float) and math.isinf(f.default)


def _says_inf(f: FieldInfo) -> bool:
    return any(getattr(m, "allow_inf_nan", False) for m in f.metadata)


def inf_fields(model: type[BaseModel]) -> list[str]:
    """The dotted keys of ``model`` (and of its nested models) that accept ``inf``."""
    out = []
    for name, f in model.model_fields.items():
        if _default_is_inf(f) or _says_inf(f):
            out.append(name)
        elif isinstance(f.annotation, type) and issubclass(f.annotation, BaseModel):
            out += [f"{name}.{k}" for k in inf_fields(f.annotation)]
    return out


M = TypeVar("M", bound=BaseModel)


def read_toml(path: str | Path) -> dict:
    """Read a TOML file, turning I/O and syntax errors into :class:`ConfigError`."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(path, "", "file not found") from None
    except OSError as e:
        raise ConfigError(path, "", f"cannot read: {e.strerror}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(path, "", f"TOML syntax error: {e}") from None


def validate(model: type[M], data: dict, file: str | Path, prefix: str = "") -> M:
    """Validate ``data`` against ``model``; the first error becomes a :class:`ConfigError`.

    ``prefix`` is the dotted key of ``data`` inside the file, for the error message.
    """
    try:
        return model.model_validate(data)
    except ValidationError as e:
        err = e.errors()[0]
        key = ".".join([prefix] * bool(prefix) + [str(p) for p in err["loc"]])
        raise ConfigError(file, key, err["msg"]) from None
    except ValueError as e:  # raised by model validators outside pydantic's wrapping
        raise ConfigError(file, prefix, str(e)) from None


def with_value(cfg: M, key: str, value: object, source: str = "set") -> M:
    """A copy of the frozen model ``cfg`` with the dotted ``key`` (``"formation.khp"``) set
    to ``value``, validated as a whole (field bounds and the model's own validators);
    raises :class:`ConfigError` (file ``source``, the key, the reason) and KeyError for a
    key the model does not have."""
    data = cfg.model_dump()
    node = data
    *parents, name = key.split(".")
    for p in parents:
        node = node[p]
    if name not in node:
        raise KeyError(key)
    node[name] = value
    return validate(type(cfg), data, source)


def load(model: type[M], path: str | Path) -> M:
    """Read and validate one TOML file."""
    return validate(model, read_toml(path), path)
