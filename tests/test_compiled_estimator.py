"""The estimator's compiled tick (backend "compiled") against the reference (backend
"reference") over recorded 1 kHz sensor logs (tests/data/estimator_logs.npz, written by
tests/data/record_estimator_logs.py): flat, the 16 deg ramp with the foot crossing,
the tilting platform, and from the flat log a slipping wheel, a frozen IMU and
non-finite samples. The same estimate to 1e-9 and the same fault flags, slip flags,
validity, fault counts and messages, tick by tick.

The tick's discrete outcomes (the IMU and encoder checks, the accelerometer gate, the
fusion's slip gate, the corner band, the map's plane switch at the ramp's foot, the
search's best fit) are threshold tests on quantities both sides compute to within a
few ulps; the flags and the state are compared at every tick, so a threshold decided
differently by rounding would show as a failure here, not be hidden by a tolerance."""

from pathlib import Path

import numpy as np
import pytest

from dreamer_drake import _core
from dreamer_drake.estimator import EstimatorConfig, EstimatorCore
from dreamer_drake.estimator.attitude import quat_to_matrix
from dreamer_drake.estimator.compiled import wheel_geometry
from dreamer_drake.estimator.harness import load_sensor_logs, run_core
from dreamer_drake.model import ControlModel
from dreamer_drake.model.robot_indices import ENCODER_JOINTS
from dreamer_drake.model.terrain import Terrain, TerrainConfig
from dreamer_drake.robot.sensor_bundle import SENSOR_BUNDLE as B

TOL = 1e-9
LOGS = Path(__file__).parent / "data" / "estimator_logs.npz"
RAMP_X0 = 0.62  # the ramp log's start (record_estimator_logs.py)
FAULT = 900  # a tick after the start-up window, while driving
RAMP = Terrain(TerrainConfig(kind="slope", slope_deg=16.0))
FLAT = Terrain(TerrainConfig(kind="flat"))
# The slope scenarios' estimator options, and the search on.
SLOPE = EstimatorConfig(corner_band=0.005, rolling_creep=0.8e-4, terrain_position_search=0.1)


@pytest.fixture(scope="module")
def model():
    return ControlModel()


@pytest.fixture(scope="module")
def logs():
    return load_sensor_logs(LOGS)


def slipping(b):
    """wheel_0 spinning at 8 rad/s for 0.15 s without the base following."""
    b = b.copy()
    w = ENCODER_JOINTS.index("wheel_0")
    turn = 8.0 * 1e-3 * np.arange(1, 151)
    b[FAULT:FAULT + 150, B.encoder_positions.start + w] += turn
    b[FAULT + 150:, B.encoder_positions.start + w] += turn[-1]
    b[FAULT:FAULT + 150, B.encoder_velocities.start + w] += 8.0
    return b


def frozen_imu(b):
    """The IMU repeating one sample for 40 ticks."""
    b = b.copy()
    imu = np.r_[B.gyro.start:B.gyro.stop, B.accelerometer.start:B.accelerometer.stop]
    b[FAULT:FAULT + 40, imu] = b[FAULT, imu]
    return b


def nonfinite(b):
    """A NaN gyro sample, a NaN wheel encoder, an infinite wheel torque, a whole NaN
    bundle, a NaN before the start, an encoder glitch and an out-of-range
    accelerometer."""
    b = b.copy()
    b[5, B.gyro.start] = np.nan
    b[FAULT, B.gyro.start + 1] = np.nan
    b[FAULT + 3, B.encoder_positions.start + ENCODER_JOINTS.index("wheel_1")] = np.nan
    b[FAULT + 6, B.measured_torques.start] = np.inf
    b[FAULT + 9] = np.nan
    b[FAULT + 12, B.encoder_positions.start + ENCODER_JOINTS.index("right_j2")] += 0.5
    b[FAULT + 15, B.accelerometer] *= 40.0
    return b


CASES = {
    "flat_map": ("flat", FLAT, None, lambda b: b),
    "flat_base_plane": ("flat", None, None, lambda b: b),
    "flat_constraints_level_start": ("flat", None, EstimatorConfig(
        angular_velocity_source="constraints", init_from_accelerometer=False), lambda b: b),
    "ramp_map_slope_options": ("ramp", RAMP, SLOPE, lambda b: b),
    "ramp_map_defaults": ("ramp", RAMP, None, lambda b: b),
    "ramp_support_geometry": ("ramp", None, EstimatorConfig(support_geometry=True),
                              lambda b: b),
    "ramp_base_plane": ("ramp", None, EstimatorConfig(support_geometry=False),
                        lambda b: b),
    "flat_level_start": ("flat", None, EstimatorConfig(level_start=True), lambda b: b),
    "tilt": ("tilt", None, None, lambda b: b),
    "slipping_wheel": ("flat", FLAT, None, slipping),
    "frozen_imu": ("flat", FLAT, None, frozen_imu),
    "nonfinite": ("flat", FLAT, EstimatorConfig(rolling_creep=1e-4), nonfinite),
}


def _compare(model, bundles, config, terrain, pose):
    ref = run_core(model, bundles, config, terrain, backend="reference", initial_pose=pose)
    comp = run_core(model, bundles, config, terrain, backend="compiled", initial_pose=pose)
    assert comp[0].backend == "compiled" and ref[0].backend == "reference"
    L = ref[0].layout
    # NaN where the reference holds one (the IMU's last sample): the same on both.
    assert np.array_equal(np.isnan(ref[1]), np.isnan(comp[1]))
    d = np.abs(np.nan_to_num(ref[1]) - np.nan_to_num(comp[1]))
    for a, b in zip(ref[2], comp[2]):
        assert (a.active, a.valid, a.initialized, a.slipping, a.faults, a.last_fault) == \
            (b.active, b.valid, b.initialized, b.slipping, b.faults, b.last_fault), a.t
    return ref, comp, float(d[:, L.x].max()), float(d.max())


@pytest.mark.parametrize("case", sorted(CASES))
def test_compiled_tick_equals_the_reference(case, model, logs):
    name, terrain, config, modify = CASES[case]
    pose = (RAMP_X0, 0.0, 0.0, 0.0) if name == "ramp" else (0.0, 0.0, 0.0, 0.0)
    ref, comp, dx, ds = _compare(model, modify(logs[name]), config, terrain, pose)
    print(f"{case}: {len(ref[2])} ticks, max |estimate difference| {dx:.2g}, "
          f"state {ds:.2g}")
    assert dx <= TOL and ds <= TOL
    statuses, core, states = ref[2], ref[0], ref[1]
    L = core.layout
    assert statuses[-1].initialized
    # The logs exercise what they are named after.
    if case == "ramp_map_slope_options":
        assert states[-1, core._pos[0]] > RAMP.ramp_foot_x + 0.12  # all wheels past the foot
        assert {-1.0, 1.0} <= set(np.unique(states[:, L.corner_motion]))
        assert any(s.slipping for s in statuses)
    if case == "tilt":
        tilt = np.degrees(np.arccos([quat_to_matrix(q)[2, 2] for q in states[:, core._quat]]))
        assert tilt.max() > 4.0
    if case == "slipping_wheel":
        assert any(s.slipping for s in statuses[FAULT:]) and not statuses[-1].active
    if case == "frozen_imu":
        assert statuses[-1].count("imu_frozen") == 40 - 1 - core.config.imu_frozen_ticks
    if case == "nonfinite":
        counts = statuses[-1].faults
        for kind in ("imu_nonfinite", "encoder_nonfinite", "encoder_jump", "imu_range"):
            assert counts.get(kind, 0) >= 1, kind
        assert np.all(np.isfinite(states[:, L.x]))


def test_compiled_wheel_kinematics_are_the_plants(model):
    """The tick's wheel rows and centres (the base's pose and the wheels' fixed
    geometry) equal the plant's (odometry.WheelKinematics) at random poses and
    normals."""
    core = EstimatorCore(model, backend="reference")
    p_BC, a_B, radius = wheel_geometry(core)
    rng = np.random.default_rng(0)
    wheel_v = model.indices.v_indices(["wheel_0", "wheel_1", "wheel_2"])
    for _ in range(50):
        q = model.plant.GetDefaultPositions().copy()
        quat = rng.normal(size=4)
        q[core._quat] = quat / np.linalg.norm(quat)
        q[core._pos] = rng.uniform(-1, 1, 3)
        q[7:] = rng.uniform(-1, 1, model.nq - 7)
        n = np.tile([0.0, 0.0, 1.0], 3) + 0.3 * rng.normal(size=9)
        J = core.WheelRows(q, n)
        base, wheel, centres = _core.EstimatorTick.wheel_rows(
            p_BC, a_B, radius, q[core._quat], q[core._pos], n)
        assert np.allclose(base, J[:, core._base_v], rtol=0, atol=1e-13)
        others = np.delete(J, list(core._base_v), axis=1)
        expected = np.zeros_like(others)
        for i in range(6):
            expected[i, list(np.delete(np.arange(model.nv), core._base_v)).index(
                wheel_v[i % 3])] = wheel[i]
        assert np.allclose(others, expected, rtol=0, atol=1e-13)
        assert np.allclose(centres, core.kinematics.Centres(q), rtol=0, atol=1e-14)


def test_a_map_of_another_kind_runs_the_reference(model):
    class Plane:
        def normal(self, x, y):
            return np.array([0.0, 0.0, 1.0])

    assert EstimatorCore(model, terrain=Plane()).backend == "reference"
    assert EstimatorCore(model, terrain=RAMP).backend == "compiled"
    with pytest.raises(ValueError, match="backend"):
        EstimatorCore(model, backend="fast")
