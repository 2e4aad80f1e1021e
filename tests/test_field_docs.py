"""diagrams/FIELDS.md is current: it equals what `python -m
dreamer_drake.scenario.field_docs` generates from the config dataclasses (their
comments and defaults). Regenerate it with
    python -m dreamer_drake.scenario.field_docs > diagrams/FIELDS.md
"""

import dataclasses
import difflib
from pathlib import Path

from dreamer_drake.scenario import field_docs
from dreamer_drake.scenario.scenario import Scenario

FIELDS_MD = Path(__file__).resolve().parents[1] / "diagrams" / "FIELDS.md"


def test_fields_md_is_current():
    expected = field_docs.render()
    actual = FIELDS_MD.read_text()
    # The module prints render() (print adds the final newline).
    if actual.rstrip("\n") != expected.rstrip("\n"):
        diff = "".join(difflib.unified_diff(
            actual.splitlines(True), (expected + "\n").splitlines(True),
            "diagrams/FIELDS.md", "field_docs.render()", n=1))
        raise AssertionError("diagrams/FIELDS.md is out of date; regenerate it with "
                             "`python -m dreamer_drake.scenario.field_docs > "
                             f"diagrams/FIELDS.md`:\n{diff[:4000]}")


def test_every_scenario_field_is_documented():
    text = field_docs.render()
    for f in dataclasses.fields(Scenario):
        assert f"| `{f.name}` |" in text, f.name
    # Nested sections appear with their dotted prefix, e.g. terrain.slope_deg.
    assert "| `terrain.slope_deg` |" in text
    assert "| `disturbances.person.stiffness` |" in text
    assert "| `skills[].levels` |" in text


def test_every_field_has_a_meaning():
    """No row without its meaning: a field without a comment of its own shares the
    comment of the group it is in (the fields under one comment, up to a blank line)."""
    rows = [line for line in field_docs.render().splitlines() if line.startswith("| `")]
    missing = [row.split("|")[1].strip() for row in rows if "(undocumented)" in row]
    assert not missing, f"fields without a comment: {missing}"
    assert "| `upper_body_enabled` | bool | False | The skill requested at start, and " \
        "the motor switches at start. |" in rows


def test_field_line_finds_rows_and_sections():
    lines = field_docs.render().splitlines()
    name, k = field_docs.field_line("scenario.skills[2].levels[0][1].kd")
    assert lines[k - 1].startswith("| `skills[].levels[].kd` |"), lines[k - 1]
    name, k = field_docs.field_line("terrain.nosuchfield")
    assert lines[k - 1].startswith("## TerrainConfig"), lines[k - 1]
    assert field_docs.field_of_error(
        "/x/a.yaml: skills[0] 'mine'.levels[1][0].type: unknown") == "skills[0].levels[1][0].type"
    assert field_docs.field_of_error("--set terain.kind=flat: no field") == "terain.kind"
