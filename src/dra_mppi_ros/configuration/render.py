"""A schema rendered as the YAML file of its defaults, every key documented by its field's doc.

:func:`render_yaml` writes every key of a :class:`~dra_mppi_ros.configuration.schema.Schema` in schema order
(nested schemas as nested mappings) with its default in YAML flow style, and the field's doc, its choices
and its range as a comment: at the end of the line where it fits in :data:`WIDTH` characters, else wrapped
into comment lines above the key. ``yaml.safe_load`` of the text is exactly ``schema.defaults()`` (same keys,
order, types and values; checked before the text is returned), so the file and the schema cannot disagree.
"""

from __future__ import annotations

import math
import textwrap
from typing import Any, List, Tuple, Union

import yaml

from dra_mppi_ros.configuration.schema import Field, Schema

__all__ = ["WIDTH", "render_yaml"]

#: Longest line written (a key whose value alone is longer is the exception).
WIDTH = 120
#: Comments start in one column per file, after the longest ``key: value`` up to this many characters.
_ALIGN_LIMIT = 40
_INDENT = "  "
#: Stands for a space that a wrapped comment must not break at (inside "range >= 0").
_KEEP = "\x00"


def render_yaml(schema: Schema, header: str) -> str:
    """The YAML text of ``schema``'s defaults, ``header`` (plain text, one or more lines) as the comment block
    at its top. ValueError when a key has no default (required) or a default that YAML cannot give back."""
    entries: List[Tuple[str, str, str, bool]] = []  # (indent, "key: value" / "key:" lines, comment, section)
    _collect(schema, "", entries)
    column = _comment_column(entries)
    lines = _header_lines(header) if header.strip() else []
    after_section = True  # the last top-level entry was a section: a blank line before the next one
    for indent, body, comment, section in entries:
        if section or (after_section and not indent):
            lines.append("")
        if not indent:
            after_section = section
        first, *rest = body.split("\n")
        lines.extend(_with_comment(indent, first, comment, column))
        lines.extend(rest)
    text = "\n".join(lines).lstrip("\n") + "\n"
    back = yaml.safe_load(text)
    back = {} if back is None else back  # an empty schema: an empty file
    defaults = schema.defaults()
    if repr(back) != repr(defaults):  # repr: the key order and the types count too
        raise ValueError("the rendered YAML reads back as %r, not the defaults %r" % (back, defaults))
    return text


def _collect(schema: Schema, indent: str, entries: List[Tuple[str, str, str, bool]], where: str = "") -> None:
    for name, spec in schema.fields.items():
        key = "%s.%s" % (where, name) if where else name
        if isinstance(spec, Schema):
            if spec.fields:
                entries.append((indent, indent + _key(name) + ":", spec.doc.strip(), True))
                _collect(spec, indent + _INDENT, entries, key)
            else:
                entries.append((indent, indent + _key(name) + ": {}", spec.doc.strip(), True))
            continue
        if spec.required:
            raise ValueError("%s: a required key has no default to render" % key)
        entries.append((indent, _entry(indent, name, spec.default), _doc(spec), False))


def _entry(indent: str, name: str, value: Any) -> str:
    """``key: value`` in flow style; a list too long for one line as a block sequence of flow items."""
    line = "%s%s: %s" % (indent, _key(name), _flow(value))
    if len(line) <= WIDTH or not isinstance(value, (list, tuple)) or not value:
        return line
    return "\n".join(["%s%s:" % (indent, _key(name))] + ["%s- %s" % (indent + _INDENT, _flow(v)) for v in value])


def _flow(value: Any) -> str:
    text = yaml.safe_dump(value, default_flow_style=True, width=math.inf, allow_unicode=True, sort_keys=False)
    if text.endswith("\n...\n"):  # a plain scalar document ends with the document-end marker
        text = text[: -len("\n...\n")]
    return text.strip()


def _key(name: str) -> str:
    text = _flow(name)
    if yaml.safe_load(text + ": 0") != {name: 0}:
        raise ValueError("key %r cannot be written as a YAML key" % name)
    return text


def _doc(spec: Field) -> str:
    """The field's doc followed by its range and choices (spaces a wrap must keep: :data:`_KEEP`)."""
    parts = [spec.doc.strip()] if spec.doc.strip() else []
    bound = _range(spec)
    if bound:
        parts.append((("each item " if spec.kind == "list" else "range ") + bound).replace(" ", _KEEP))
    if spec.choices is not None:
        parts.append("one%sof:%s" % (_KEEP, _KEEP) + ", ".join(_flow(choice) for choice in spec.choices))
    return "; ".join(parts)


def _range(spec: Field) -> str:
    low, high = spec.minimum, spec.maximum
    if low is not None and high is not None:
        return "%s%s, %s]" % ("(" if spec.exclusive_minimum else "[", _number(low), _number(high))
    if low is not None:
        return "%s %s" % (">" if spec.exclusive_minimum else ">=", _number(low))
    if high is not None:
        return "<= %s" % _number(high)
    return ""


def _number(value: Union[int, float]) -> str:
    if isinstance(value, float) and value.is_integer() and abs(value) < 1e15:
        return "%d" % value
    return repr(value)


def _comment_column(entries: List[Tuple[str, str, str, bool]]) -> int:
    widths = [len(body.split("\n")[0]) for _, body, comment, _ in entries if comment]
    fitting = [w for w in widths if w <= _ALIGN_LIMIT]
    return (max(fitting) if fitting else 0) + 2


def _with_comment(indent: str, line: str, comment: str, column: int) -> List[str]:
    if not comment:
        return [line]
    padded = line.ljust(column) if len(line) < column else line + "  "
    if len(padded) + 2 + len(comment) <= WIDTH:
        return [padded + "# " + comment.replace(_KEEP, " ")]
    return _comment_lines(indent, comment) + [line]


def _comment_lines(indent: str, text: str) -> List[str]:
    wrapped = textwrap.wrap(text, WIDTH - len(indent) - 2, break_long_words=False, break_on_hyphens=False)
    return [(indent + "# " + part.replace(_KEEP, " ")).rstrip() for part in wrapped] or [indent + "#"]


def _header_lines(header: str) -> List[str]:
    """The header as comment lines: each line kept as written (its leading spaces too) where it fits, else
    wrapped."""
    out = []
    for text in header.strip("\n").splitlines():
        text = text.rstrip()
        if len(text) + 2 <= WIDTH:
            out.append(("# " + text).rstrip())
            continue
        lead = text[: len(text) - len(text.lstrip())]
        out.extend("# " + part for part in textwrap.wrap(text.lstrip(), WIDTH - 2, initial_indent=lead,
                                                          subsequent_indent=lead, break_long_words=False,
                                                          break_on_hyphens=False))
    return out
