"""Generates diagrams/README.md's field reference from the config dataclasses' own
comments and defaults (one source of truth: the dataclass). `python -m
dreamer_drake.scenario.field_docs > diagrams/FIELDS.md`; a test checks it is current."""

import dataclasses
import inspect
from pathlib import Path
import re
import types
import typing

from dreamer_drake.scenario.scenario import Scenario


def _comments(cls) -> dict:
    """field name -> the comment lines right above it in the class body; a field right
    below a commented one, with no comment of its own, shares its comment (a comment
    heads the group of fields it is written above, up to a blank line)."""
    out, pending, group = {}, [], ""
    for line in inspect.getsource(cls).splitlines():
        s = line.strip()
        if s.startswith("#"):
            pending.append(s.lstrip("#").strip())
            continue
        if not s:
            pending, group = [], ""
            continue
        m = re.match(r"(\w+)\s*:", s)
        if m:
            if pending:
                group = " ".join(pending)
            if group:
                out[m.group(1)] = group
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
        rows.append(f"| `{name}` | {type_name} | {_default(f)} | {comments.get(f.name) or '(undocumented)'} |")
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


FIELDS_MD = Path(__file__).resolve().parents[2] / "diagrams" / "FIELDS.md"


def _plain(name: str) -> str:
    # 'skills[0].levels[0][1].kp' and 'skills[].levels[].kp' -> 'skills.levels.kp'
    return re.sub(r"\[\d*\]", "", name)


def field_line(name: str) -> tuple[str, int] | None:
    """(the field's documentation, its line in diagrams/FIELDS.md) for a scenario field
    as an error names it ('terrain.kind', 'scenario.skills[0].levels[0][0].kp'); an
    unknown field gives its section's heading; None if nothing matches."""
    text = render().splitlines()
    rows, sections = {}, {}
    for k, line in enumerate(text, start=1):
        m = re.match(r"\| `([^`]+)` \|", line)
        if m:
            rows.setdefault(_plain(m.group(1)), k)
        m = re.match(r"## \w+ \(`([^`]*)`\)", line)
        if m:
            sections.setdefault(_plain(m.group(1)).rstrip(".").replace("top level", ""), k)
    parts = _plain(name.removeprefix("scenario.")).split(".")
    for n in range(len(parts), 0, -1):
        key = ".".join(parts[:n])
        if key in rows and n == len(parts):
            return key, rows[key]
        if key in sections:
            return key, sections[key]
        if key in rows:  # a field of a section documented elsewhere (plant: Drake's)
            return key, rows[key]
    return ("", sections[""]) if "" in sections else None


def field_of_error(message: str) -> str | None:
    """The scenario field an error message is about: the dotted name before its first
    ': ' once a file path and '--set' are stripped (skill names in quotes dropped)."""
    head = message.removeprefix("--set: ")
    if head.startswith("--set "):  # "--set key=value: ...": the key
        name = head.removeprefix("--set ").split("=", 1)[0]
    else:
        m = re.match(r"(?:\S+\.yaml: )?(.*?): ", head)
        if not m:
            return None
        name = re.sub(r" '[^']*'", "", m.group(1)).strip()
    return name if re.fullmatch(r"[\w\[\]\.]+", name) else None


if __name__ == "__main__":
    print(render())
