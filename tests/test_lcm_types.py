"""The committed LCM message classes are what lcm-gen makes of lcmtypes/*.lcm.

Regenerates the Python classes with the installed lcm-gen (from the `lcm` package)
into a temporary directory and compares them file by file with
dreamer_drake/hardware/lcmtypes/dreamer_lcm/ (the generator's version line in the
package __init__ is not compared: a newer lcm-gen writes the same code under another
version number). Also: the classes decode what they encode, and the mode constants
are the ones the code relies on (MODE_OFF = 0: an all-zero command is the safe one).
"""

import math
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from dreamer_drake.hardware.lcmtypes import (
    GENERATED_DIR, GENERATED_PACKAGE, MODE_DAMP, MODE_OFF, MODE_RUN, dreamer_command_t,
    dreamer_status_t)

REPO = Path(__file__).resolve().parents[1]
LCM_DIR = REPO / "lcmtypes"


def _lcm_gen():
    exe = Path(sys.executable).with_name("lcm-gen")
    if exe.exists():
        return str(exe)
    found = shutil.which("lcm-gen")
    if found is None:
        pytest.fail("lcm-gen not found (it ships with the `lcm` package, a dependency)")
    return found


def _strip_version(text: str) -> str:
    return "\n".join(line for line in text.splitlines() if not line.startswith("lcm-gen "))


def test_lcm_definitions_exist():
    names = sorted(p.name for p in LCM_DIR.glob("*.lcm"))
    assert names == ["dreamer_command_t.lcm", "dreamer_status_t.lcm"]


def test_generated_code_matches_definitions(tmp_path):
    subprocess.run([_lcm_gen(), "--python", "--ppath", str(tmp_path),
                    *sorted(str(p) for p in LCM_DIR.glob("*.lcm"))], check=True)
    fresh = tmp_path / GENERATED_PACKAGE
    fresh_files = sorted(p.name for p in fresh.iterdir() if p.suffix == ".py")
    committed_files = sorted(p.name for p in GENERATED_DIR.iterdir() if p.suffix == ".py")
    assert fresh_files == committed_files, "regenerate: lcm-gen --python --ppath " \
        "dreamer_drake/hardware/lcmtypes lcmtypes/*.lcm"
    for name in fresh_files:
        a = _strip_version((fresh / name).read_text())
        b = _strip_version((GENERATED_DIR / name).read_text())
        assert a == b, (f"{GENERATED_DIR / name} differs from what lcm-gen makes of "
                        "lcmtypes/*.lcm; regenerate: lcm-gen --python --ppath "
                        "dreamer_drake/hardware/lcmtypes lcmtypes/*.lcm")


def test_mode_constants():
    assert (MODE_OFF, MODE_DAMP, MODE_RUN) == (0, 1, 2)
    assert dreamer_command_t().mode == MODE_OFF


def test_round_trip():
    s = dreamer_status_t()
    s.utime, s.sequence = 123456, 42
    s.num_joints = 2
    s.joint_names = ["a", "b"]
    s.position = [1.5, -math.pi]
    s.velocity = [0.0, 2.0]
    s.num_actuators = 1
    s.actuator_names = ["a"]
    s.measured_torque = [3.25]
    s.imu_angular_velocity = [0.1, 0.2, 0.3]
    s.imu_linear_acceleration = [0.0, 0.0, 9.81]
    s.upper_body_enabled, s.base_enabled = True, False
    s.mode, s.last_command_sequence = MODE_DAMP, -1
    s.second_source, s.session, s.mac = True, 2 ** 62 + 3, bytes(range(32))
    d = dreamer_status_t.decode(s.encode())

    def same(a, b):
        return list(a) == list(b) if isinstance(a, (list, tuple)) else a == b
    for name in dreamer_status_t.__slots__:
        assert same(getattr(d, name), getattr(s, name)), name
    c = dreamer_command_t()
    c.utime, c.sequence, c.status_sequence, c.mode = 7, 8, 41, MODE_RUN
    c.num_actuators, c.actuator_names, c.torque = 2, ["x", "y"], [1.0, -2.0]
    c.session, c.mac = -5, bytes(range(100, 132))
    e = dreamer_command_t.decode(c.encode())
    for name in dreamer_command_t.__slots__:
        assert same(getattr(e, name), getattr(c, name)), name
    with pytest.raises(ValueError):
        dreamer_command_t.decode(s.encode())  # wrong fingerprint


def test_copies_are_independent():
    import copy
    s = dreamer_status_t()
    s.joint_names = ["a"]
    s.position = [1.0]
    t = copy.deepcopy(s)
    t.position[0] = 2.0
    assert s.position == [1.0] and t.joint_names == ["a"]
