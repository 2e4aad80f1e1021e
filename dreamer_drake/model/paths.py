"""Where the model files live (a source checkout or an installed share/ folder)."""

from pathlib import Path
import sys


def models_dir() -> Path:
    """The folder holding dreamer.urdf: the repository's models/ in a source or
    editable install, else <prefix>/share/dreamer_drake/models of a wheel install."""
    here = Path(__file__).resolve().parents[2] / "models"
    if (here / "dreamer.urdf").is_file():
        return here
    installed = Path(sys.prefix) / "share" / "dreamer_drake" / "models"
    if (installed / "dreamer.urdf").is_file():
        return installed
    raise FileNotFoundError(
        f"dreamer.urdf not found in {here} nor in {installed}; reinstall dreamer-drake")


def dreamer_urdf_path() -> Path:
    return models_dir() / "dreamer.urdf"
