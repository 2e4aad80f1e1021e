"""Generates diagrams/README.md's field reference from the config dataclasses' own
comments and defaults (one source of truth: the dataclass). `python -m
dreamer_drake.scenario.field_docs > diagrams/FIELDS.md`; a test checks it is current."""

import dataclasses
import inspect
import re
import types
import typing

from dreamer_drake.scenario.scenario import Scenario


def _comments(cls) -> dict:
    """field name -> the comment lines right above it in the class body."""
    out, pending = {}, []
    for line in inspect.getsource(cls).splitlines():
        s = line.strip()
        if s.startswith("#"):
            pending.append(s.lstrip("#").strip())
            continue
        m = re.match(r"(\w+)\s*:", s)
        if m and pending is not None:
            out[m.group(1)] = " ".join(pending)
        pending = [] if not s.startswith("#") else pending
        if not s:
            pending = []
    return out


def _default(f):
    if f.default is not dataclasses.MISSING:
        return repr(f.default)
    if f.default_factory is not dataclasses.MISSING:
        value = f.default_factory()
        return "(section)" if dataclasses.is_dataclass(value) else repr(value)
    return "(required)"


def _rows(cls, prefix, seen):
    hints = typing.get_type_hints(cls)
    comments = _comments(cls)
    rows, sections = [], []
    for f in dataclasses.fields(cls):
        t = hints.get(f.name)
        name = f"{prefix}{f.name}"
        inner = typing.get_args(t)
        nested = t if dataclasses.is_dataclass(t) else next(
            (a for a in inner if dataclasses.is_dataclass(a)), None)
        if nested is None and inner:
            nested = next((a for x in inner for a in typing.get_args(x)
                           if dataclasses.is_dataclass(a)), None)
        type_name = getattr(t, "__name__", str(t)).replace("typing.", "")
        if typing.get_origin(t) in (typing.Union, types.UnionType):  # Optional[T]
            type_name = " or ".join("None" if a is type(None) else a.__name__ for a in inner)
        if dataclasses.is_dataclass(t):
            type_name = t.__name__
        rows.append(f"| `{name}` | {type_name} | {_default(f)} | {comments.get(f.name) or '(as above)'} |")
        if nested is not None and nested not in seen:
            seen.add(nested)
            sub = f"{name}[]." if not dataclasses.is_dataclass(t) else f"{name}."
            sections.append((nested, sub))
    return rows, sections


def render() -> str:
    lines = ["# Scenario fields", "",
             "Generated from the config dataclasses by `python -m dreamer_drake.scenario.field_docs`",
             "(their comments are the documentation; units are in the comments). Unknown keys",
             "in a scenario file are errors.", ""]
    queue, seen = [(Scenario, "")], {Scenario}
    while queue:
        cls, prefix = queue.pop(0)
        lines += [f"## {cls.__name__} (`{prefix or 'top level'}`)", "",
                  "| field | type | default | meaning |", "|---|---|---|---|"]
        rows, sections = _rows(cls, prefix, seen)
        lines += rows + [""]
        queue += sections
    return "\n".join(lines)


if __name__ == "__main__":
    print(render())
