"""What a terrain map adds to the estimate (the module docstring of estimator.py, steps
2, 5 and 7): the level calibration's plane, the per-wheel normals from the map, the
corner band at the ramp's foot, and the terrain-aided position with its search. Without
a map none of this runs: the normals are the base's plane (base_plane_normals)."""

import math

import numpy as np

from dreamer_drake.estimator.attitude import cross, quat_to_matrix
from dreamer_drake.model.terrain import ARRIVING, LEAVING, NEITHER, corner_motion


def base_plane_normals(quat) -> np.ndarray:
    """(9,): every wheel's normal is the base's z axis (no map)."""
    return np.tile(quat_to_matrix(quat)[:, 2], 3)


class TerrainMapAid:
    """The map's part of the estimator. terrain: any object with normal(x, y) (and
    height(x, y) for the terrain-aided position and the calibration's plane;
    wheel_normal and in_corner_band, as model.terrain.Terrain has, for the wheels'
    surface at the ramp's foot); radius: the wheels' radii (3,)."""

    def __init__(self, terrain, config, radius):
        self.terrain = terrain
        self.config = config
        self.radius = np.asarray(radius, float)
        self.has_heights = hasattr(terrain, "height")

    # ---- start-up -----------------------------------------------------------------
    def IsLevel(self, x, y) -> bool:
        """Whether the map's plane at (x, y) is level enough for the calibration."""
        n = np.asarray(self.terrain.normal(x, y), float)
        tilt = math.degrees(math.acos(min(1.0, abs(n[2]) / np.linalg.norm(n))))
        return tilt <= self.config.calibration_max_tilt_deg

    @staticmethod
    def Orientation(quat, normals) -> np.ndarray:
        """The base orientation on the map's plane under the wheels (z along the mean
        of the wheels' normals) with the heading of quat."""
        n = normals.reshape(3, 3).mean(axis=0)
        n /= np.linalg.norm(n)
        x = quat_to_matrix(quat)[:, 0]
        x = x - (x @ n) * n
        x /= np.linalg.norm(x)
        return np.column_stack([x, cross(n, x), n])

    # ---- normals ------------------------------------------------------------------
    def Normals(self, centres, motion=(0.0, 0.0, 0.0)) -> np.ndarray:
        """(9,): per wheel, the map's normal at its centre (centres: (3, 3) in world;
        motion: per wheel, which way it crosses the ramp's foot, CornerMotion)."""
        band = self.config.corner_band
        out = []
        wheel_normal = getattr(self.terrain, "wheel_normal", None)
        for i, p in enumerate(centres):
            crossing = int(round(motion[i]))
            # A map that knows wheels (model.terrain.Terrain) gives the surface the
            # wheel rolls on; else the normal under its centre. The wheel sits
            # wheel_deflection lower on the board than a rigid one, so it touches the
            # ramp at the foot that much earlier (Terrain.wheel_normal).
            n = np.asarray(wheel_normal(p[0], p[1], self.radius[i],
                                        leaving=crossing == LEAVING,
                                        arriving=crossing == ARRIVING,
                                        corner_band=band, sink=self.config.wheel_deflection)
                           if wheel_normal is not None else self.terrain.normal(p[0], p[1]),
                           float)
            out.append(n / np.linalg.norm(n))
        return np.concatenate(out)

    def CornerMotion(self, p_base, centres, omega, v_base, was) -> np.ndarray:
        """Per wheel, which way it crosses the ramp's foot (terrain.corner_motion from
        its centre's x velocity, the base's twist (omega, v_base) at the centre):
        LEAVING, ARRIVING or NEITHER; was: the last answers."""
        band = self.config.corner_band
        in_band = getattr(self.terrain, "in_corner_band", None)
        out = np.zeros(3)
        for i, (c, w) in enumerate(zip(centres, was)):
            # The last answer holds only inside the band (corner_motion).
            inside = in_band is not None and in_band(
                c[0], c[1], self.radius[i], band, sink=self.config.wheel_deflection)
            held = int(round(w)) if inside else NEITHER
            travel = float(v_base[0] + cross(omega, c - p_base)[0])
            out[i] = corner_motion(held, travel)
        return out

    # ---- terrain-aided position ------------------------------------------------------
    def PlaneNormal(self, centres_xy) -> np.ndarray:
        """Unit normal of the plane through the three wheel centres (x, y) as they sit
        on the map: the ground's height plus R / n_z (a wheel of radius R on a surface
        of normal n)."""
        P = np.empty((3, 3))
        for i, (x, y) in enumerate(centres_xy):
            nz = float(self.terrain.normal(x, y)[2])
            P[i] = [x, y, float(self.terrain.height(x, y)) + self.radius[i] / nz]
        n = cross(P[1] - P[0], P[2] - P[0])
        n = n / np.linalg.norm(n)
        return n if n[2] > 0 else -n

    def PositionError(self, z, centres) -> np.ndarray:
        """Horizontal position correction (m) from the map (z: the filter's base z
        axis; centres: the wheel centres): while the wheels straddle an edge of the map
        (the foot of the ramp), the base's tilt depends on where the wheels are, so the
        filter's tilt locates the base along the map's gradient: the shift d that makes
        the plane through the map's points under the wheels match it, linearized by
        finite differences (least squares on the normal's two horizontal components;
        0 where the tilt does not depend on the position: all wheels on one plane)."""
        xy = centres[:, :2]
        n0 = self.PlaneNormal(xy)
        h = self.config.terrain_position_step
        D = np.column_stack([(self.PlaneNormal(xy + h * e) - n0)[:2] / h
                             for e in (np.array([1.0, 0.0]), np.array([0.0, 1.0]))])
        if np.linalg.norm(D) < self.config.terrain_position_min_slope:
            return self.Search(xy, z, n0)
        r = (z - n0)[:2]
        return self.LimitedShift(np.linalg.lstsq(D, r, rcond=1e-3)[0])

    def LimitedShift(self, d) -> np.ndarray:
        """d scaled down to terrain_position_max if longer (a tilt error far from the
        edge must not move the base far at once)."""
        limit = self.config.terrain_position_max
        norm = float(np.linalg.norm(d))
        return d * (limit / norm) if norm > limit else d

    def Search(self, xy, z, n0) -> np.ndarray:
        """Horizontal position correction (m) where the map is one plane under the
        wheels xy (its normal n0) and the filter's z axis is not on it
        (EstimatorConfig.terrain_position_search): the shift along the map's x or y
        axis, within the search distance, whose plane under the wheels fits z best,
        if it fits within half the gate; else 0 (the tilt is then not the map's: the
        base rocking, a wheel off the ground)."""
        c = self.config
        gate = c.terrain_position_search_gate
        if c.terrain_position_search <= 0 or np.linalg.norm((z - n0)[:2]) <= gate:
            return np.zeros(2)
        step = 2.0 * c.terrain_position_step
        k = max(1, int(math.ceil(c.terrain_position_search / step)))
        best, best_fit = np.zeros(2), math.inf
        for axis in (np.array([1.0, 0.0]), np.array([0.0, 1.0])):
            for j in range(-k, k + 1):
                if j == 0:
                    continue
                d = (j * step) * axis
                fit = float(np.linalg.norm((z - self.PlaneNormal(xy + d))[:2]))
                # The nearer of two equal fits (a tilt seen at both ends of a ramp).
                if fit < best_fit - 1e-9 or (abs(fit - best_fit) <= 1e-9
                                             and abs(j) * step < np.linalg.norm(best)):
                    best, best_fit = d, fit
        return np.zeros(2) if best_fit > 0.5 * gate else self.LimitedShift(best)
