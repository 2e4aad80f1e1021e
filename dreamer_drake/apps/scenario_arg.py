"""The scenario a command names (`simulate`, `controller`, `robot-sim`), loaded with its
--set overrides and checked before anything runs; every problem is one UsageError
line, a field's pointing to its row in diagrams/FIELDS.md."""

from pathlib import Path

from dreamer_drake.errors import UsageError, with_suggestion
from dreamer_drake.scenario.field_docs import FIELDS_MD, field_line, field_of_error
from dreamer_drake.scenario.run import make_skills
from dreamer_drake.scenario.scenario import DIAGRAMS, apply_overrides, load_scenario


def field_error(message: str) -> UsageError:
    """A scenario field's error, pointing to the field's line in diagrams/FIELDS.md."""
    name = field_of_error(message)
    found = field_line(name) if name else None
    if found is None:
        return UsageError(message, see=f"{_shown(FIELDS_MD)}")
    return UsageError(message, see=f"{_shown(FIELDS_MD)} line {found[1]}")


def _shown(path) -> str:
    try:
        return str(Path(path).relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def scenario_path(name: str) -> Path:
    """The scenario file: `name` itself, else diagrams/<name>.yaml if that exists."""
    path = Path(name)
    if not path.exists() and "/" not in name:
        candidate = DIAGRAMS / (name if name.endswith(".yaml") else f"{name}.yaml")
        if candidate.is_file():
            return candidate
    return path


def load_scenario_arg(name: str, overrides=()):
    """(scenario, path) of the file or diagrams/ name `name` with the overrides
    ("key=value") applied, its skills built once to check them."""
    path = scenario_path(name)
    try:
        scenario = load_scenario(path)
    except FileNotFoundError as e:
        raise UsageError(str(e), see="dreamer-drake scenarios") from None
    except ValueError as e:
        raise field_error(str(e)) from None
    try:
        if overrides:
            scenario = apply_overrides(scenario, list(overrides))
    except ValueError as e:
        raise field_error(str(e)) from None
    try:
        # The skills (initial_skill, start_skill events, skills: section) are checked
        # when the diagram is built; check them here, before anything runs.
        make_skills(scenario)
    except (ValueError, KeyError) as e:
        raise field_error(f"{path}: {with_suggestion(str(e).strip(chr(34)))}") from None
    return scenario, path
