"""The notebooks run clean: every notebook under notebooks/ is
executed, its code cells in order in one namespace (as a kernel would; no Jupyter
needed), from the notebooks/ folder, with DREAMER_NOTEBOOK_QUICK=1 (the notebooks
shorten their runs) and DREAMER_NOTEBOOK_OUT set to a temporary folder (the files they
write go there; by default notebooks/out/, which git ignores). A notebook with a figure
shows it inline: a cell's value is an image (a PNG). A cell that raises, an IPython magic (it would not run without
IPython), or a warning raised while the cells run fails the test. The files each
notebook says it writes must be there and non-empty.
"""

import json
import os
from pathlib import Path
import traceback
import warnings

import pytest

ROOT = Path(__file__).resolve().parents[1]
NOTEBOOK_DIR = ROOT / "notebooks"
NOTEBOOKS = sorted(NOTEBOOK_DIR.glob("*.ipynb"))
# Deliverable 8: the model and its constraints; the controller and its priorities; a
# slope scenario with plots; the hardware-run workflow.
REQUIRED = ("01_model_and_constraints", "02_controller_and_priorities", "03_slope_scenario",
            "04_hardware_workflow", "quickstart")
WRITES = {"03_slope_scenario": ["slope_7deg.png"],
          "quickstart": ["hand_rectangle.html", "hand_rectangle.png"]}


# The notebooks whose figure a kernel shows inline (a cell's value with _repr_png_).
SHOWS_FIGURE = ("03_slope_scenario", "quickstart")


def run_cell(source: str, name: str, namespace: dict):
    """Runs a cell as a kernel does; returns the value of its last line if that is an
    expression (what the kernel displays), else None."""
    import ast
    tree = ast.parse(source, name)
    last = tree.body.pop() if tree.body and isinstance(tree.body[-1], ast.Expr) else None
    exec(compile(tree, name, "exec"), namespace)
    if last is None:
        return None
    return eval(compile(ast.Expression(last.value), name, "eval"), namespace)


def test_the_notebooks_are_there():
    names = {p.stem for p in NOTEBOOKS}
    missing = [n for n in REQUIRED if n not in names]
    assert not missing, f"notebooks/ lacks {missing}; has {sorted(names)}"


def code_cells(path):
    nb = json.loads(path.read_text())
    assert nb.get("nbformat") == 4, f"{path.name}: not an nbformat 4 notebook"
    cells = ["".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code"]
    assert cells, f"{path.name} has no code cells"
    return cells


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem)
def test_notebook_runs_clean(path, tmp_path, monkeypatch):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    monkeypatch.setenv("DREAMER_NOTEBOOK_QUICK", "1")
    monkeypatch.setenv("DREAMER_NOTEBOOK_OUT", str(tmp_path))
    monkeypatch.chdir(NOTEBOOK_DIR)
    cells = code_cells(path)
    for k, source in enumerate(cells):
        magics = [l for l in source.splitlines() if l.lstrip().startswith(("%", "!"))]
        assert not magics, f"{path.name} cell {k + 1}: IPython magics {magics}"
    namespace = {"__name__": "__main__"}
    images = []  # the PNGs a kernel would show inline: the cells' values
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            for k, source in enumerate(cells):
                try:
                    value = run_cell(source, f"<{path.name} code cell {k + 1}>", namespace)
                    if hasattr(value, "_repr_png_"):
                        images.append(value._repr_png_())
                except Exception:
                    pytest.fail(f"{path.name}: code cell {k + 1} raised:\n"
                                f"{traceback.format_exc()}\n--- the cell:\n{source}",
                                pytrace=False)
    finally:
        plt.close("all")
    # Warnings that pytest or Python's import machinery raise on their own are not the
    # notebook's.
    ours = [w for w in caught if not w.filename.startswith(("<frozen", os.path.dirname(pytest.__file__)))]
    assert not ours, f"{path.name} warned:\n" + "\n".join(
        f"  {w.filename}:{w.lineno}: {w.category.__name__}: {w.message}" for w in ours)
    assert namespace.get("QUICK") is True, "the notebook does not read DREAMER_NOTEBOOK_QUICK"
    if path.stem in SHOWS_FIGURE:
        assert images and all(png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
                              for png in images), f"{path.name} shows no figure inline"
    for name in WRITES.get(path.stem, []):
        out = tmp_path / name
        assert out.is_file() and out.stat().st_size > 1000, f"{path.name} did not write {name}"
    assert not list(NOTEBOOK_DIR.glob("*.png")) and not list(NOTEBOOK_DIR.glob("*.html")), \
        "a notebook wrote into notebooks/ instead of DREAMER_NOTEBOOK_OUT"
