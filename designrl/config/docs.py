"""The schema's own documentation: each field's type, default and one-line doc, read from
the dataclasses (their ``Attributes:`` docstring sections). ``designrl <command> --help``
and the docs site's configuration reference are both made from this."""

from __future__ import annotations

import dataclasses
import enum
import re
import types
import typing
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from designrl.config import schema
from designrl.config.schema import BOUNDS, Bounds

_ENTRY = re.compile(r"^(\s*)([a-z_][a-z0-9_]*(?:\s*,\s*[a-z_][a-z0-9_]*)*):\s*(.*)$")


@dataclass(frozen=True)
class FieldDoc:
    """One config key: dotted name, type as people read it, default, one-line doc, and the
    values its bounds allow (empty when only the type limits it)."""

    key: str
    type: str
    default: Any
    doc: str
    allowed: str = ""


def field_docs(cls: type) -> dict[str, str]:
    """``name -> doc`` from the ``Attributes:`` section of a dataclass's docstring.

    An entry may name several fields (``height, density: ...``) and continue on lines
    indented deeper than its first.
    """
    text = cls.__doc__ or ""
    if "Attributes:" not in text:
        return {}
    docs: dict[str, str] = {}
    names: list[str] = []
    indent = -1
    for line in text.split("Attributes:", 1)[1].splitlines():
        match = _ENTRY.match(line)
        if match and (indent < 0 or len(match.group(1)) <= indent):
            indent = len(match.group(1))
            names = [n.strip() for n in match.group(2).split(",")]
            for name in names:
                docs[name] = match.group(3).strip()
        elif line.strip() and names:
            for name in names:
                docs[name] = f"{docs[name]} {line.strip()}".strip()
    return docs


def type_name(annotation: Any) -> str:
    """``int``, ``list[float]``, ``table|json`` (an option), ``str | None``."""
    if isinstance(annotation, type) and issubclass(annotation, enum.Enum):
        return "|".join(member.name for member in annotation)
    origin = typing.get_origin(annotation)
    if origin in (typing.Union, types.UnionType):
        return " | ".join(type_name(a) for a in typing.get_args(annotation))
    if origin is not None:
        args = ", ".join(type_name(a) for a in typing.get_args(annotation))
        return f"{getattr(origin, '__name__', str(origin))}[{args}]"
    if annotation is type(None):
        return "None"
    return getattr(annotation, "__name__", str(annotation))


def walk(cls: type, prefix: str = "", values: Any = None) -> Iterator[FieldDoc]:
    """Every leaf key of a config dataclass, nested sections flattened to dotted keys.

    ``values`` (an instance of ``cls``) gives the defaults; else the dataclass's own.
    """
    hints = typing.get_type_hints(cls)
    docs = field_docs(cls)
    instance = values if values is not None else cls()
    for field in dataclasses.fields(cls):
        annotation = hints[field.name]
        value = getattr(instance, field.name)
        key = f"{prefix}{field.name}"
        if dataclasses.is_dataclass(annotation) and isinstance(annotation, type):
            yield from walk(annotation, f"{key}.", value)
            continue
        bounds: Bounds | None = field.metadata.get(BOUNDS)
        allowed = _allowed(bounds) if bounds is not None else ""
        doc = docs.get(field.name, "")
        yield FieldDoc(key, type_name(annotation), _plain(value), doc, allowed)


def _allowed(bounds: Bounds) -> str:
    parts = [f"{bounds.length} values" if bounds.length is not None else ""]
    parts.append(bounds.describe() if bounds.describe() != "a finite number" else "")
    if bounds.ordered:
        parts.append("increasing" if not bounds.strict else "strictly increasing")
    return ", ".join(p for p in parts if p)


def _plain(value: Any) -> Any:
    if isinstance(value, enum.Enum):
        return value.name
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return dataclasses.asdict(value)
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def section_class(name: str) -> type:
    """The dataclass of a top-level section of ``AppConfig`` (``terrain`` -> TerrainConfig)."""
    hints = typing.get_type_hints(schema.AppConfig)
    annotation = hints[name]
    if not (isinstance(annotation, type) and dataclasses.is_dataclass(annotation)):
        raise KeyError(name)
    return annotation


def top_level_keys() -> dict[str, FieldDoc]:
    """The keys of ``AppConfig`` that are values, not sections."""
    return {doc.key: doc for doc in walk(schema.AppConfig) if "." not in doc.key}
