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
