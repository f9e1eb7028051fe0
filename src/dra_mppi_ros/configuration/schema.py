"""Declarative schemas for YAML configuration with errors that name the bad key."""

from __future__ import annotations

import copy
import difflib
import math
import os
from dataclasses import dataclass, field
from typing import Any, Dict, Mapping, Optional, Sequence, Tuple, Union

from dra_mppi_ros.configuration.errors import ConfigError
from dra_mppi_ros.configuration.yaml_io import parse_yaml_mapping

__all__ = ["ConfigError", "Field", "Schema", "load_yaml", "load_validated"]


_MISSING = object()


@dataclass(frozen=True)
class Field:
    """One scalar or list parameter.

    ``kind`` is one of ``float``, ``int``, ``bool``, ``str``, ``list`` (``item`` gives the element
    kind, ``length`` an exact length), ``dict`` (free-form mapping) or ``any``. ``minimum`` is
    inclusive unless ``exclusive_minimum`` (then the value must be above it).
    """

    kind: str
    default: Any = _MISSING
    doc: str = ""
    minimum: Optional[float] = None
    maximum: Optional[float] = None
    choices: Optional[Sequence[Any]] = None
    item: Optional[str] = None
    length: Optional[int] = None
    nullable: bool = False
    exclusive_minimum: bool = False

    @property
    def required(self) -> bool:
        return self.default is _MISSING

    def check(self, value: Any, key: str) -> Any:
        if value is None and self.nullable:
            return None
        if self.kind == "list":
            if not isinstance(value, (list, tuple)):
                raise ConfigError("%s: expected a list, got %r" % (key, value))
            if self.length is not None and len(value) != self.length:
                raise ConfigError("%s: expected %d items, got %d" % (key, self.length, len(value)))
            item = Field(self.item or "any", minimum=self.minimum, maximum=self.maximum,
                         exclusive_minimum=self.exclusive_minimum)
            return [item.check(v, "%s[%d]" % (key, i)) for i, v in enumerate(value)]
        value = _coerce(self.kind, value, key)
        if self.kind in ("float", "int"):
            if self.minimum is not None and self.exclusive_minimum and value <= self.minimum:
                raise ConfigError("%s: %r must be above %r" % (key, value, self.minimum))
            if self.minimum is not None and value < self.minimum:
                raise ConfigError("%s: %r is below the minimum %r" % (key, value, self.minimum))
            if self.maximum is not None and value > self.maximum:
                raise ConfigError("%s: %r is above the maximum %r" % (key, value, self.maximum))
        if self.choices is not None and value not in self.choices:
            raise ConfigError(
                "%s: %r is not one of %s" % (key, value, ", ".join(repr(c) for c in self.choices))
            )
        return value


def _coerce(kind: str, value: Any, key: str) -> Any:
    if kind == "any":
        return value
    if kind == "bool":
        if isinstance(value, bool):
            return value
        raise ConfigError("%s: expected true or false, got %r" % (key, value))
    if kind == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            if isinstance(value, float) and value.is_integer():
                return int(value)
            raise ConfigError("%s: expected an integer, got %r" % (key, value))
        return value
    if kind == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError("%s: expected a number, got %r" % (key, value))
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError("%s: expected a finite number, got %r" % (key, value))
        return value
    if kind == "str":
        if not isinstance(value, str):
            raise ConfigError("%s: expected a string, got %r" % (key, value))
        return value
    if kind == "dict":
        if not isinstance(value, Mapping):
            raise ConfigError("%s: expected a mapping, got %r" % (key, value))
        return dict(value)
    raise ConfigError("%s: schema error, unknown kind %r" % (key, kind))


@dataclass
class Schema:
    """A mapping of keys to :class:`Field` or nested :class:`Schema`.

    ``validate`` rejects unknown keys (with a did-you-mean hint), type errors and out-of-range
    values, and returns a new dict with every default filled in.
    """

    fields: Dict[str, Union[Field, Schema]]
    doc: str = ""
    optional: bool = False
    extra: Dict[str, Any] = field(default_factory=dict)

    def defaults(self) -> Dict[str, Any]:
        return self.validate({})

    def validate(self, data: Optional[Mapping[str, Any]], where: str = "", source: str = "") -> Dict[str, Any]:
        prefix = (source + ": ") if source else ""
        try:
            return self._validate(data, where)
        except ConfigError as exc:
            if prefix and not str(exc).startswith(prefix):
                raise ConfigError(prefix + str(exc)) from None
            raise

    def _validate(self, data: Optional[Mapping[str, Any]], where: str) -> Dict[str, Any]:
        if data is None:
            data = {}
        if not isinstance(data, Mapping):
            raise ConfigError("%s: expected a mapping, got %r" % (where or "<root>", data))
        unknown = [k for k in data if k not in self.fields]
        if unknown:
            key = unknown[0]
            hint = difflib.get_close_matches(str(key), list(self.fields), n=1)
            raise ConfigError(
                "unknown key '%s'%s (allowed: %s)"
                % (_join(where, key), " (did you mean '%s'?)" % hint[0] if hint else "", ", ".join(self.fields))
            )
        out: Dict[str, Any] = {}
        for name, spec in self.fields.items():
            key = _join(where, name)
            if isinstance(spec, Schema):
                out[name] = spec._validate(data.get(name), key)
            elif name in data:
                out[name] = spec.check(data[name], key)
            elif spec.required:
                raise ConfigError("missing required key '%s'" % key)
            else:
                out[name] = spec.default
        return out

    def describe(self, where: str = "") -> Tuple[Tuple[str, str, Any, str], ...]:
        """Rows ``(key, kind, default, doc)`` for documentation (README tables)."""
        rows = []
        for name, spec in self.fields.items():
            key = _join(where, name)
            if isinstance(spec, Schema):
                rows.extend(spec.describe(key))
            else:
                rows.append((key, spec.kind, None if spec.required else spec.default, spec.doc))
        return tuple(rows)


def _join(where: str, key: Any) -> str:
    return "%s.%s" % (where, key) if where else str(key)


def load_yaml(path: Union[str, os.PathLike]) -> Dict[str, Any]:
    """Read a YAML mapping; errors (unreadable file, invalid YAML, a duplicate key, not a mapping)
    name the file, and the key and line where there is one."""
    path = os.fspath(path)
    try:
        with open(path) as stream:
            return parse_yaml_mapping(stream, source=path)
    except OSError as exc:
        raise ConfigError("%s: cannot read config: %s" % (path, exc.strerror or exc)) from None
    except UnicodeDecodeError as exc:
        raise ConfigError("%s: not a UTF-8 text file: %s" % (path, exc)) from None


def load_validated(path: Union[str, os.PathLike], schema: Schema, where: str = "") -> Dict[str, Any]:
    """``schema.validate(load_yaml(path))`` with the file named in any error."""
    return schema.validate(load_yaml(path), where=where, source=os.fspath(path))


def section_of(cls: Any, values: Mapping[str, Any]) -> Any:
    """``cls`` (a :func:`schema_dataclass`) from validated ``values``: lists become tuples, unknown keys are an
    error (the schema rejected them already)."""
    return cls(**{key: tuple(value) if isinstance(value, list) else value for key, value in values.items()})


def schema_dataclass(schema: Schema) -> Any:
    """Class decorator: a frozen dataclass whose fields that ``schema`` knows take their defaults from it.

    The class annotates its fields; those named in ``schema`` must not write a default (the schema's is the
    one: a list becomes a tuple), the others (computed context such as a corridor) may. Every schema key must
    be a field, so a key added to the schema cannot be forgotten by its dataclass.
    """

    def wrap(cls: Any) -> Any:
        names = list(cls.__dict__.get("__annotations__", {}))
        for name in names:
            if name in schema.fields and name in cls.__dict__:
                raise TypeError("%s.%s: the default is the schema's; do not write it again" % (cls.__name__, name))
        missing = [key for key in schema.fields if key not in names]
        if missing:
            raise TypeError("%s lacks the schema's keys %s" % (cls.__name__, ", ".join(missing)))
        defaults = schema.defaults()
        for name in names:
            if name in schema.fields:
                value = defaults[name]
                if isinstance(value, dict):  # a fresh copy per instance (a mapping section such as ``spawn``)
                    setattr(cls, name, field(default_factory=lambda value=value: copy.deepcopy(value)))
                else:
                    setattr(cls, name, tuple(value) if isinstance(value, list) else value)
        return dataclass(frozen=True)(cls)

    return wrap
