"""The support geometry from the robot's own senses (the module docstring of
estimator.py, step 7; docs/design.md, "Support geometry without a map"): each wheel's
terrain normal from the base's attitude (the attitude filter), the wheels' fixed
kinematics in the base frame and the base's travel (the odometry), with no map.

All wheels on one plane: every normal is the base's z axis. A wheel (or the pair of
the other two) that meets another plane tilts the base about the line through the
wheels that stay; its rise over the plane the others stay on, against the base's
travel along its heading, is a line whose slope is the new plane's tilt relative to
the old one and whose zero is the edge between them (a least-squares fit over the
last support_travel metres of travel). The wheels behind reach that edge after the
distance between them and the leading ones along the heading, and take the new plane
there; once past it, all are on one plane again."""

import math

import numpy as np

from dreamer_drake.estimator.attitude import cross

# Slices of the support block of the estimator's state (core._Layout "support").
MODE, LONE, LEAD, SIGN, N_REF, TRAVEL, SUMS, SETTLE = (0, 1, 2, 3, slice(4, 7), 7,
                                                     slice(8, 23), 23)
SIZE = 24
COMMON, SPLIT = 0.0, 1.0


def _unit(x):
    return x / math.sqrt(float(x @ x))


class SupportGeometry:
    """The per-wheel normals without a map. p_BC: (3, 3), the wheel centres in the base
    frame (rows); config: EstimatorConfig (the support_* fields)."""

    def __init__(self, p_BC, config):
        self.config = config
        p = np.asarray(p_BC, float)
        self.others = [[j for j in range(3) if j != k] for k in range(3)]
        # Per partition k (wheel k alone, the other two together): k's centre from the
        # others' midpoint, and the unit line through the others (base frame).
        self.d = np.array([p[k] - 0.5 * (p[i] + p[j]) for k, (i, j) in
                           enumerate(self.others)])
        self.e = np.array([_unit(p[j] - p[i]) for i, j in self.others])

    @staticmethod
    def Initial() -> np.ndarray:
        out = np.zeros(SIZE)
        out[N_REF] = [0.0, 0.0, 1.0]
        return out

    def Step(self, b, R, v_lin, dt) -> np.ndarray:
        """One tick: b, the support block (updated in place); R, the base's orientation
        (world from base); v_lin, its linear velocity (world). Returns the normals (9,)."""
        c = self.config
        m = R[:, 2]
        n_ref = b[N_REF].copy()
        heading = R[:, 0] - (R[:, 0] @ n_ref) * n_ref
        heading = _unit(heading)
        ds = float(v_lin @ heading) * dt
        b[TRAVEL] += ds
        s = b[TRAVEL]
        # Rise of each wheel over the plane n_ref through the other two (0 when the
        # base lies on it: the wheel centres sit level in the base frame).
        rise = (R @ self.d.T).T @ n_ref - self.d[:, 2]
        tilt = math.acos(min(1.0, float(m @ n_ref)))
        if b[MODE] == SPLIT:
            k = int(b[LONE])
            normals = self._Split(b, k, rise[k], s, ds, n_ref, heading, tilt, m)
            if normals is not None:
                return normals
        if b[SETTLE] > 0.0:
            # Just onto one plane: the base still settles onto it (the trailing wheels
            # rolling round the edge) for support_travel of travel; the reference is
            # the base's plane meanwhile.
            b[SETTLE] = max(0.0, b[SETTLE] - abs(ds))
            self._Reset(b, m, b[SETTLE])
            return np.tile(m, 3)
        # One plane under all three wheels: the reference follows the base's plane
        # slowly (support_reference_tau: the wheels' compression, a gentle change of
        # slope), a wheel meeting another plane tilts the base faster.
        self._Accumulate(b, range(3), rise, s, ds)
        if tilt > math.radians(c.support_split_deg):
            axis = _unit(cross(n_ref, m))
            align = np.abs((R @ self.e.T).T @ axis)
            k = int(np.argmax(align))
            fit = self._Fit(b, k)
            sign = math.copysign(1.0, float(v_lin @ heading))
            if (align[k] > math.cos(math.radians(20.0)) and fit is not None
                    and math.tan(math.radians(c.support_min_slope_deg)) <= abs(fit[0])
                    <= math.tan(math.radians(c.support_max_slope_deg))):
                b[MODE], b[LONE], b[SIGN] = SPLIT, k, sign
                # The lone wheel leads if it is ahead of the others along the travel.
                b[LEAD] = 1.0 if sign * self.d[k, 0] > 0 else -1.0
                normals = self._Split(b, k, rise[k], s, 0.0, n_ref, heading, tilt, m)
                if normals is not None:
                    return normals
            elif fit is not None or tilt > 2.0 * math.radians(c.support_split_deg):
                # A tilt the travel does not explain (a rise the fit puts off the
                # slopes a wheel can roll onto, or twice support_split_deg before 5 mm
                # of rising travel): the plane under all the wheels tilted (or a wheel
                # lifted): the base's plane is the new reference.
                self._Reset(b, m)
                return np.tile(m, 3)
            else:
                return np.tile(m, 3)  # the rise's travel still too short to fit
        b[N_REF] = _unit(n_ref + (dt / c.support_reference_tau) * (m - n_ref))
        return np.tile(m, 3)

    def _Split(self, b, k, h, s, ds, n_ref, heading, tilt, R_m):
        """The normals while wheel k and the other two are on different planes, or
        None where that has ended (the block is then reset to one plane)."""
        c = self.config
        fit = self._Fit(b, k)
        if fit is None or tilt < math.radians(c.support_quiet_deg):
            self._Reset(b, b[N_REF].copy(), c.support_travel)  # back on the reference
            return None
        slope, s_edge = fit
        sign, lead = b[SIGN], b[LEAD]
        past = sign * (s - s_edge)  # the leading wheels' travel past the edge
        reach = abs(self.d[k, 0])  # where the trailing wheels reach it
        if past < -c.support_band:
            self._Reset(b, b[N_REF].copy(), c.support_travel)  # back off the new plane
            return None
        if past > reach + c.support_travel:
            self._Reset(b, R_m, c.support_travel)  # all past the edge, on the new plane
            return None
        if past < reach:
            self._Accumulate(b, [k], {k: h}, s, ds)
        new = _unit(n_ref - lead * slope * heading)
        trailing_on = past >= reach - c.support_band
        out = np.empty((3, 3))
        for w in range(3):
            leading = (w == k) == (lead > 0)
            out[w] = new if (leading or trailing_on) else n_ref
        return out.reshape(9)

    def _Reset(self, b, m, settle=0.0):
        b[MODE] = COMMON
        b[SETTLE] = settle
        b[N_REF] = m
        b[TRAVEL] = 0.0
        b[SUMS] = 0.0

    def _Accumulate(self, b, wheels, rise, s, ds):
        """Adds (s, rise) to each wheel's fit, weighted by the travel |ds| and forgotten
        over support_travel metres; rises under support_min_rise are not the new plane."""
        w = abs(ds)
        if w == 0.0:
            return
        sums = b[SUMS].reshape(3, 5)
        forget = math.exp(-w / self.config.support_travel)
        for k in wheels:
            h = rise[k]
            sums[k] *= forget
            if abs(h) > self.config.support_min_rise:
                sums[k] += w * np.array([1.0, s, h, s * s, s * h])
        b[SUMS] = sums.reshape(15)

    def _Fit(self, b, k):
        """(slope, edge): the line rise = slope (s - edge) fitted to wheel k's samples,
        or None with under 5 mm of travel or no spread."""
        W, S, H, SS, SH = b[SUMS].reshape(3, 5)[k]
        if W < 0.005:
            return None
        var = SS / W - (S / W) ** 2
        if var < 1e-8:
            return None
        slope = (SH / W - (S / W) * (H / W)) / var
        if slope == 0.0:
            return None
        return slope, S / W - (H / W) / slope
