"""Renders each scenario's diagram (Drake's Graphviz export) into diagrams/:
<name>.dot always, <name>.svg when Graphviz's `dot` is installed.
`python -m dreamer_drake.scenario.render_diagrams [diagrams/*.yaml]`."""

from pathlib import Path
import shutil
import subprocess
import sys

from dreamer_drake.scenario.run import build
from dreamer_drake.scenario.scenario import load_scenario


def render(path: Path, max_depth: int = 2) -> list:
    scenario = load_scenario(path)
    diagram, _ = build(scenario)
    dot = diagram.GetGraphvizString(max_depth=max_depth)
    out = [path.with_suffix(".dot")]
    out[0].write_text(dot)
    if shutil.which("dot"):
        svg = path.with_suffix(".svg")
        subprocess.run(["dot", "-Tsvg", str(out[0]), "-o", str(svg)], check=True)
        out.append(svg)
    return out


def main(argv=None):
    paths = [Path(p) for p in (argv or sys.argv[1:])] or sorted(
        (Path(__file__).resolve().parents[2] / "diagrams").glob("*.yaml"))
    for p in paths:
        print(" ".join(str(x) for x in render(p)))


if __name__ == "__main__":
    main()
