"""The support geometry without a map (estimator/support.py) against the simulated
plant's true terrain normals (SimulatedRobot's true_terrain_normals), over recorded
1 kHz sensor logs (tests/data/support_logs.npz, support_truth.npz, written by
tests/data/record_support_logs.py): flat floor with a turn, the 16 and 7 deg ramps
crossed up and back down, the tilting platform, the front wheel lifted.

Per log, the angle between each wheel's estimated and true normal, every 10 ms after
the start-up window: its maximum, its mean, and the time any wheel is more than 2 deg
off (printed), beside the base's plane under every wheel (support_geometry False).
Stated behaviour, checked here:
  * one plane (flat, the tilting platform): the base plane's error (flat: under 1
    deg; on the moving platform the attitude filter's own lag);
  * a ramp's foot crossed up and down: more than 2 deg off for at most
    MAX_WRONG_S in all (the detection's delay, the fitted edge's error) and under
    half the base plane's mean error; once all wheels are on one plane again, the
    base plane's error;
  * a wheel lifted without travel (the front wheel pulled up, the base tipping back
    26 deg): no plane is invented (a tilt without travel is the plane's), the base
    plane's error.
The compiled backend gives the same normals (the support step runs after its tick)."""

from pathlib import Path

import numpy as np
import pytest

from dreamer_drake.estimator import EstimatorConfig
from dreamer_drake.estimator.harness import load_sensor_logs, run_core
from dreamer_drake.model import ControlModel

DATA = Path(__file__).parent / "data"
RAMP_X0 = 0.62  # record_support_logs.py
POSES = {"ramp16": (RAMP_X0, 0.0, 0.0, 0.0), "ramp7": (RAMP_X0, 0.0, 0.0, 0.0)}
START = 30  # truth samples (10 ms) skipped: the start-up window and the set-down
# Per log, the most time (s) any wheel may be more than 2 deg off over its four
# transitions (the front wheel up, the rear wheels up, down, the front wheel down):
# measured 1.14 s on 16 deg, 0.35 s on 7 deg (the base plane: 3.43 and 3.02 s).
MAX_WRONG_S = {"ramp16": 1.3, "ramp7": 0.5}


@pytest.fixture(scope="module")
def model():
    return ControlModel()


@pytest.fixture(scope="module")
def logs():
    bundles = load_sensor_logs(DATA / "support_logs.npz")
    with np.load(DATA / "support_truth.npz") as f:
        truth = {k: f[k].astype(float) for k in f.files}
    return bundles, truth


def errors_deg(normals, truth):
    """(3, m): per wheel, the angle (deg) between estimated (m, 9) and true normals."""
    out = []
    for i in range(3):
        a, b = normals[:, 3 * i:3 * i + 3], truth[:, 3 * i:3 * i + 3]
        c = np.einsum("ij,ij->i", a, b) / np.linalg.norm(a, axis=1) / np.linalg.norm(b, axis=1)
        out.append(np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    return np.array(out)


_CACHE = {}


def run(model, logs, name, backend="reference", **config):
    config.setdefault("support_geometry", True)
    key = (name, backend, tuple(sorted(config.items())))
    if key not in _CACHE:
        bundles, truth = logs
        core, states, _ = run_core(model, bundles[name], EstimatorConfig(**config),
                                   backend=backend,
                                   initial_pose=POSES.get(name, (0.0, 0.0, 0.0, 0.0)))
        L = core.layout
        ticks = np.arange(len(truth[name])) * 10  # the tick at each truth sample
        ticks = ticks[ticks < len(states)]
        normals = states[ticks][:, L.normals]
        _CACHE[key] = (errors_deg(normals, truth[name][:len(ticks)]), states, core)
    return _CACHE[key]


def figures(err):
    e = err[:, START:]
    return float(e.max()), float(e.mean()), float((e > 2.0).any(axis=0).sum() * 0.01)


@pytest.mark.parametrize("name", ["flat", "tilt"])
def test_one_plane(model, logs, name):
    err, _, _ = run(model, logs, name)
    plane, _, _ = run(model, logs, name, support_geometry=False)
    mx, mean, wrong = figures(err)
    pmx, pmean, _ = figures(plane)
    print(f"\n{name}: support max {mx:.3f} deg, mean {mean:.3f}; base plane max "
          f"{pmx:.3f}, mean {pmean:.3f}")
    if name == "flat":
        assert mx < 1.0
    # The platform's normal is the base's plane: the same (the error there is the
    # attitude filter's, the base tilting with the platform).
    assert mx <= pmx + 0.05 and mean <= pmean + 0.02


@pytest.mark.parametrize("name,slope", [("ramp16", 16.0), ("ramp7", 7.0)])
def test_ramp_foot_both_ways(model, logs, name, slope):
    err, _, _ = run(model, logs, name)
    plane, _, _ = run(model, logs, name, support_geometry=False)
    truth = logs[1][name][:err.shape[1]]
    mx, mean, wrong = figures(err)
    pmx, pmean, pwrong = figures(plane)
    print(f"\n{name}: support max {mx:.2f} deg, mean {mean:.3f}, > 2 deg for "
          f"{wrong:.2f} s; base plane max {pmx:.2f}, mean {pmean:.3f}, > 2 deg for "
          f"{pwrong:.2f} s")
    on_ramp = np.abs(truth[:, 0::3]) > 0.05  # (m, 3) per wheel
    straddle = on_ramp.any(axis=1) & ~on_ramp.all(axis=1)
    one_plane = ~straddle
    # One plane again, 0.3 s away from any straddling: all within 1 deg.
    t = np.arange(len(truth))
    near = np.array([np.abs(t[straddle] - k).min() <= 30 if straddle.any() else False
                     for k in t])
    settled = one_plane & ~near & (t >= START)
    print(f"  on one plane (settled) max {err[:, settled].max():.3f} deg; straddling "
          f"{straddle.sum() * 0.01:.2f} s, max {err[:, straddle].max():.2f} deg")
    # On one plane the normals are the base plane's (the error there is the attitude
    # filter's: 2.1 deg stopping on the 16 deg ramp).
    assert err[:, settled].max() <= plane[:, settled].max() + 0.05
    assert wrong <= MAX_WRONG_S[name]
    assert mean < 0.5 * pmean
    assert pmx > 0.5 * slope  # the crossing was there to see


def test_a_wheel_lifted(model, logs):
    err, _, _ = run(model, logs, "lift")
    plane, _, _ = run(model, logs, "lift", support_geometry=False)
    mx, mean, _ = figures(err)
    pmx, _, _ = figures(plane)
    print(f"\nlift: support max {mx:.2f} deg, mean {mean:.3f}; base plane max {pmx:.2f}")
    assert pmx > 0.5  # the wheel did lift
    assert mx <= pmx + 0.05 and mean <= figures(plane)[1] + 0.02


@pytest.mark.parametrize("name", ["flat", "ramp16", "tilt"])
def test_compiled_backend_gives_the_same_normals(model, logs, name):
    _, ref, core = run(model, logs, name)
    _, comp, ccore = run(model, logs, name, backend="compiled")
    assert ccore.backend == "compiled" and core.backend == "reference"
    assert np.abs(np.nan_to_num(ref) - np.nan_to_num(comp)).max() <= 1e-9
