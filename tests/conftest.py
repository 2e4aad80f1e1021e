"""Test-wide settings.

One BLAS thread: the matrices here are small (<= 26 x 26), and on a shared 2-core
machine OpenBLAS's thread pool makes the closed loops several times slower. Set before
numpy is first imported by a test module.

Two tiers. `python -m pytest -q tests` runs every test but those marked `slow` (the
closed loops of several simulated seconds and the multi-process hardware runs); they
run with `-m slow` (`.ci/run` runs both tiers). Naming a test file or a test (a
path other than a directory) runs its slow tests too, and any `-m` expression
replaces this rule.
"""

import os
from pathlib import Path

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")


def _only_directories(config) -> bool:
    args = config.args or ["."]
    return all(Path(str(a).split("::")[0]).is_dir() for a in args)


def pytest_collection_modifyitems(config, items):
    if config.option.markexpr or not _only_directories(config):
        return
    slow = [item for item in items if item.get_closest_marker("slow")]
    if slow:
        items[:] = [item for item in items if not item.get_closest_marker("slow")]
        config.hook.pytest_deselected(items=slow)
        config._dreamer_slow_deselected = len(slow)


def pytest_terminal_summary(terminalreporter, config):
    n = getattr(config, "_dreamer_slow_deselected", 0)
    if n:
        terminalreporter.write_line(
            f"{n} slow tests not run: `python -m pytest -q tests -m slow` runs them")
