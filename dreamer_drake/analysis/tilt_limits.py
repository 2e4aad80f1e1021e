"""Static tipping limits of the control model on a tilted support plane.

The robot stands on a plane tilted by alpha; d (unit, in the base's xy plane) is the
downhill direction seen from the base. The CoM's projection along gravity onto the
plane lies at p = c_xy - c_z tan(alpha) d (base frame, c the CoM relative to the
base origin on the plane). The robot can hold its CoM over the support triangle as long
as p is inside the triangle of the wheel contacts. For a posture q the largest such
tilt is
    alpha*(q, d) = atan( (r(q, d)) / c_z(q) ),   r = distance from c_xy to the triangle's
                                                  boundary along d,
and the model's limit for direction d is the maximum of alpha* over the upper-body
joints within their limits (a bounded nonlinear program, multi-start L-BFGS-B). The
worst direction points at the middle of a triangle edge (r smallest), the best at a
wheel (vertex).
"""

from dataclasses import dataclass
import math

import numpy as np
import scipy.optimize

from dreamer_drake.model.robot_indices import UPPER_BODY_JOINTS


@dataclass
class TiltLimit:
    direction_deg: float  # downhill direction in the base frame, from base x
    alpha_max_deg: float  # the largest tilt the posture can balance
    alpha_nominal_deg: float  # the same for the nominal posture (no leaning)
    posture: np.ndarray


class _PostureSpace:
    """The upper-body postures of the control model with the base level at the origin:
    the joints' bounds and a context set to a posture (the thorax follows the hip, the
    wire)."""

    def __init__(self, model):
        idx = model.indices
        self.model = model
        self._qi = idx.q_indices(UPPER_BODY_JOINTS)
        self._hip, self._thorax = idx.joints["hip_pitch"].q, idx.joints["thorax_pitch"].q
        self.lo = np.array([idx.joints[j].lower for j in UPPER_BODY_JOINTS])
        self.hi = np.array([idx.joints[j].upper for j in UPPER_BODY_JOINTS])
        self.bounds = list(zip(self.lo, self.hi))
        self.context = model.plant.CreateDefaultContext()
        self._q0 = model.DefaultPositions()
        model.plant.SetPositions(self.context, self._q0)
        self.triangle = _triangle(model, self.context)

    def Set(self, x):
        """Sets the posture x (UPPER_BODY_JOINTS order); returns the context."""
        q = self._q0.copy()
        q[self._qi] = x
        q[self._thorax] = q[self._hip]
        self.model.plant.SetPositions(self.context, q)
        return self.context

    def Com(self, x) -> np.ndarray:
        return self.model.plant.CalcCenterOfMassPositionInWorld(
            self.Set(x), [self.model.model_instance])

    def Inner(self, margin: float, who: str):
        """(lo, hi): the joint bounds `margin` (rad) inside the limits."""
        lo, hi = self.lo + margin, self.hi - margin
        if np.any(lo > hi):
            raise ValueError(f"{who}: margin {margin} rad leaves no range to a joint")
        return lo, hi

    def RandomStarts(self, nominal, restarts, seed):
        rng = np.random.default_rng(seed)
        return [nominal] + [rng.uniform(self.lo, self.hi) for _ in range(restarts)]


def _triangle(model, context):
    pts = []
    for body, R in zip(model.wheel_bodies, model.wheel_radius):
        X = model.plant.EvalBodyPoseInWorld(context, body)
        pts.append(X.translation()[:2])  # level base at the origin: contact under centre
    return np.array(pts)


def _ray_to_boundary(p, d, tri) -> float:
    """Distance from p along d to the triangle's boundary (negative if p is outside)."""
    best = math.inf
    inside = True
    for i in range(3):
        a, b = tri[i], tri[(i + 1) % 3]
        e = b - a
        n = np.array([e[1], -e[0]])
        c = tri[(i + 2) % 3]
        if n @ (c - a) > 0:
            n = -n  # outward normal
        n /= np.linalg.norm(n)
        dist = n @ (a - p)  # > 0 when p is inside this edge
        inside &= dist > 0
        nd = n @ d
        if nd > 1e-12:
            best = min(best, dist / nd)
    return best if inside else -abs(best)


def tilt_limit(model, direction_deg: float, nominal: np.ndarray, restarts=8, seed=0,
               hand_base_goal=None) -> TiltLimit:
    """The largest tilt alpha*(q, d) over the postures within the joint limits; with
    `hand_base_goal` (base frame) only over those that hold the hand there (the
    kinesthetic skill's hand-base level, where the person holds the hand): SLSQP with
    the hand as an equality, instead of L-BFGS-B over the bounds alone."""
    space = _PostureSpace(model)
    d = np.array([math.cos(math.radians(direction_deg)), math.sin(math.radians(direction_deg))])

    def alpha(x):
        c = space.Com(x)
        return math.atan2(_ray_to_boundary(c[:2], d, space.triangle), c[2])

    def hand(x):
        return _hand_error(model, space, x, hand_base_goal)

    best_x, best = nominal.copy(), alpha(nominal)
    if hand_base_goal is not None and np.linalg.norm(hand(nominal)) >= 1e-4:
        best_x, best = nominal.copy(), -math.inf  # the nominal posture does not qualify
    for x0 in space.RandomStarts(nominal, restarts, seed):
        if hand_base_goal is None:
            res = scipy.optimize.minimize(lambda x: -alpha(x), x0, method="L-BFGS-B",
                                          bounds=space.bounds)
            x = res.x
        else:
            res = scipy.optimize.minimize(lambda x: -alpha(x), x0, method="SLSQP",
                                          bounds=space.bounds,
                                          constraints=[{"type": "eq", "fun": hand}],
                                          options={"maxiter": 300, "ftol": 1e-12})
            x = np.clip(res.x, space.lo, space.hi)
            if np.linalg.norm(hand(x)) >= 1e-4:
                continue
        if alpha(x) > best:
            best, best_x = alpha(x), x
    return TiltLimit(direction_deg, math.degrees(best), math.degrees(alpha(nominal)), best_x)


def _hand_error(model, space, x, hand_base_goal) -> np.ndarray:
    """Hand position of posture x minus its goal (base frame: the base sits at the
    origin, level)."""
    p = model.plant.CalcPointsPositions(space.Set(x), model.hand_frame, np.zeros(3),
                                        model.world_frame).reshape(3)
    return p - np.asarray(hand_base_goal, float)


def wheel_loads(model, posture, alpha_deg: float, direction_deg: float) -> np.ndarray:
    """The three wheels' normal forces (N) standing still on a plane tilted alpha with
    downhill direction d (base frame), the posture's weight alone: the normal force and
    the two tipping moments about gravity's line through the CoM balanced (3 equations,
    3 unknowns). Negative: that wheel would have to pull, the robot tips."""
    space = _PostureSpace(model)
    ctx = space.Set(posture)
    m = model.plant.CalcTotalMass(ctx, [model.model_instance])
    c = model.plant.CalcCenterOfMassPositionInWorld(ctx, [model.model_instance])
    d = np.array([math.cos(math.radians(direction_deg)), math.sin(math.radians(direction_deg))])
    return _normal_forces(m * 9.81, c, space.triangle, math.radians(alpha_deg), d)[0]


def _normal_forces(weight, c, pts, alpha, d):
    """(N, p): the wheels' normal forces for CoM c (base frame, level base at the origin)
    on the plane tilted alpha, and where gravity's line meets the plane (the CoM shifted
    downhill by c_z tan(alpha))."""
    p = c[:2] + c[2] * math.tan(alpha) * d
    A = np.vstack([np.ones(3), pts[:, 0], pts[:, 1]])
    return np.linalg.solve(A, weight * math.cos(alpha) * np.array([1.0, p[0], p[1]])), p


def friction_limit(model, direction_deg: float, posture: np.ndarray, mu: float) -> float:
    """Largest plane tilt (deg) at which the three omni wheels can hold the robot still
    with Coulomb friction mu, for downhill direction d in the base frame and a posture.
    Each wheel's tangential force acts only along its rolling direction u_i (its
    rollers are free along the axle), so the three forces F_i u_i must balance the
    in-plane gravity m g sin(alpha) d and its yaw moment: 3 equations, 3 unknowns.
    The normal forces N_i follow from the balance of the normal force and the two
    tipping moments about the CoM's projection. The limit is the largest alpha with
    |F_i| <= mu N_i for every wheel (bisection); above the tipping limit N_i < 0."""
    ctx = _PostureSpace(model).Set(posture)
    m = model.plant.CalcTotalMass(ctx, [model.model_instance])
    g = 9.81
    c = model.plant.CalcCenterOfMassPositionInWorld(ctx, [model.model_instance])
    pts, dirs = [], []
    for body in model.wheel_bodies:
        X = model.plant.EvalBodyPoseInWorld(ctx, body)
        pts.append(X.translation()[:2])
        a = X.rotation().matrix()[:, 2]
        u = np.array([a[1], -a[0]])  # a x z, in the plane
        dirs.append(u / np.linalg.norm(u))
    pts, dirs = np.array(pts), np.array(dirs)
    d = np.array([math.cos(math.radians(direction_deg)), math.sin(math.radians(direction_deg))])

    def ok(alpha):
        W_t = m * g * math.sin(alpha)
        N, p = _normal_forces(m * g, c, pts, alpha, d)
        if np.any(N < 0):
            return False
        # Forces: sum F_i u_i = -W_t d (hold against gravity); yaw moment about p.
        B = np.vstack([dirs[:, 0], dirs[:, 1],
                       [(pts[i, 0] - p[0]) * dirs[i, 1] - (pts[i, 1] - p[1]) * dirs[i, 0]
                        for i in range(3)]])
        F = np.linalg.solve(B, np.array([-W_t * d[0], -W_t * d[1], 0.0]))
        return bool(np.all(np.abs(F) <= mu * N))

    lo, hi = 0.0, math.radians(60.0)
    if not ok(lo):
        return 0.0
    for _ in range(50):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return math.degrees(lo)


def best_friction_limit(model, direction_deg, nominal, mu, restarts=4, seed=0):
    """(alpha_max_deg, posture): friction_limit maximized over the upper-body posture
    within the joint limits (Powell's method from the nominal and random starts)."""
    space = _PostureSpace(model)
    lo, hi = space.lo, space.hi
    best_x, best = nominal.copy(), friction_limit(model, direction_deg, nominal, mu)
    for x0 in space.RandomStarts(nominal, restarts, seed):
        res = scipy.optimize.minimize(
            lambda x: -friction_limit(model, direction_deg, np.clip(x, lo, hi), mu), x0,
            method="Powell", bounds=space.bounds, options={"maxfev": 1500, "xtol": 1e-3})
        if -res.fun > best:
            best, best_x = -res.fun, np.clip(res.x, lo, hi)
    return best, best_x


def min_centroid_offset(model, alpha_deg: float, direction_deg: float, nominal,
                        hand_base_goal=None, restarts=8, seed=0, margin=0.0):
    """(offset_m, posture): the smallest horizontal distance between the CoM and the
    support centroid (the centre of the wheel contacts; the CoM task's error) that an
    upper-body posture within the joint limits reaches on a plane tilted alpha with
    downhill direction d, optionally with the hand held at `hand_base_goal` (base
    frame; the kinesthetic skill's hand-base level): SLSQP from the nominal posture and
    random starts. In the plane's frame the CoM's gravity line meets the plane at p =
    c_xy + c_z tan(alpha) d; the distance along d shrinks by cos(alpha) seen from above.
    margin: the joints kept that far (rad) inside their limits."""
    space = _PostureSpace(model)
    lo, hi = space.Inner(margin, "min_centroid_offset")
    centroid = space.triangle.mean(axis=0)
    a = math.radians(alpha_deg)
    d = np.array([math.cos(math.radians(direction_deg)), math.sin(math.radians(direction_deg))])

    def offset(x):
        c = space.Com(x)
        r = c[:2] + c[2] * math.tan(a) * d - centroid
        along = r @ d
        return r - along * d + along * math.cos(a) * d

    def hand(x):
        return _hand_error(model, space, x, hand_base_goal)

    cons = [] if hand_base_goal is None else [{"type": "eq", "fun": hand}]
    best, best_x = math.inf, nominal.copy()
    for x0 in space.RandomStarts(nominal, restarts, seed):
        res = scipy.optimize.minimize(lambda x: float(offset(x) @ offset(x)),
                                      np.clip(x0, lo, hi), method="SLSQP",
                                      bounds=list(zip(lo, hi)), constraints=cons,
                                      options={"maxiter": 300, "ftol": 1e-12})
        x = np.clip(res.x, lo, hi)
        feasible = hand_base_goal is None or np.linalg.norm(hand(x)) < 1e-4
        if feasible and np.linalg.norm(offset(x)) < best:
            best, best_x = float(np.linalg.norm(offset(x))), x
    return best, best_x


def balance_posture(model, direction_deg: float, nominal, margin=0.0, restarts=8, seed=0):
    """(alpha_deg, posture): the largest tilt, downhill direction d, at which some
    upper-body posture holds the CoM exactly over the support centroid (the CoM task's
    goal, not only inside the triangle), the joints kept `margin` inside their limits
    (the joint-limit guard's zone), and that posture. Over the centroid the gravity
    line meets the plane at the centroid: (c_xy - centroid) . d = -c_z tan(alpha) and
    (c_xy - centroid) . d_perp = 0, so alpha is the largest atan(-(c_xy - centroid) .
    d / c_z) under the lateral equality (SLSQP, nominal and random starts). The tilt
    balance skill holds this posture as its posture goal (diagrams/balance_tilt.yaml):
    the CoM level alone, from the nominal posture, does not find it (the arm raised
    and stretched; docs/experiments.md, "Balance on a tilting platform")."""
    space = _PostureSpace(model)
    centroid = space.triangle.mean(axis=0)
    d = np.array([math.cos(math.radians(direction_deg)), math.sin(math.radians(direction_deg))])
    d_perp = np.array([-d[1], d[0]])
    lo, hi = space.Inner(margin, "balance_posture")

    def tan_alpha(x):
        c = space.Com(x)
        return float(-(c[:2] - centroid) @ d / c[2])

    def lateral(x):
        return float((space.Com(x)[:2] - centroid) @ d_perp)

    best, best_x = -math.inf, None
    for x0 in space.RandomStarts(nominal, restarts, seed):
        res = scipy.optimize.minimize(lambda x: -tan_alpha(x), np.clip(x0, lo, hi),
                                      method="SLSQP", bounds=list(zip(lo, hi)),
                                      constraints=[{"type": "eq", "fun": lateral}],
                                      options={"maxiter": 300, "ftol": 1e-12})
        x = np.clip(res.x, lo, hi)
        if abs(lateral(x)) < 1e-5 and tan_alpha(x) > best:
            best, best_x = tan_alpha(x), x
    if best_x is None:
        raise RuntimeError(f"balance_posture: no start met the lateral balance "
                           f"(direction {direction_deg} deg, margin {margin} rad)")
    return math.degrees(math.atan(best)), best_x


def tilt_limits(model, nominal, directions_deg=range(0, 360, 15), **kw) -> list:
    return [tilt_limit(model, float(a), nominal, **kw) for a in directions_deg]


if __name__ == "__main__":
    from dreamer_drake.controller.paper_skills import nominal_posture
    from dreamer_drake.model import ControlModel
    m = ControlModel()
    for lim in tilt_limits(m, nominal_posture(), directions_deg=range(0, 360, 30)):
        fr = friction_limit(m, lim.direction_deg, nominal_posture(), 0.8)
        fr_best, _ = best_friction_limit(m, lim.direction_deg, nominal_posture(), 0.8)
        print(f"downhill {lim.direction_deg:5.0f} deg: tipping: nominal posture "
              f"{lim.alpha_nominal_deg:5.1f} deg, best posture {lim.alpha_max_deg:5.1f} deg; "
              f"holding with friction 0.8 (and tipping): nominal {fr:5.1f} deg, "
              f"best posture {fr_best:5.1f} deg")
    from dreamer_drake.controller.paper_skills import NOMINAL_HAND_BASE
    print("facing uphill (downhill 180 deg), smallest CoM - support centroid distance "
          "(the CoM task's error) any posture within the joint limits reaches:")
    for a in (0.0, 7.0, 10.0, 13.0, 16.0):
        free, _ = min_centroid_offset(m, a, 180.0, nominal_posture())
        held, posture = min_centroid_offset(m, a, 180.0, nominal_posture(),
                                            hand_base_goal=NOMINAL_HAND_BASE)
        N = wheel_loads(m, posture, a, 180.0)
        print(f"  {a:4.0f} deg: hand free {free * 100:5.2f} cm; hand held at its rest point "
              f"(kinesthetic skill) {held * 100:5.2f} cm, the front wheel then carrying "
              f"{N[0]:4.0f} N ({100 * N[0] / N.sum():4.1f} % of the weight)")
    for direction, name in ((0.0, "forward (towards the front wheel)"),
                            (180.0, "backward (towards the rear edge)")):
        for margin in (0.0, 0.1):
            a, x = balance_posture(m, direction, nominal_posture(), margin=margin)
            print(f"CoM exactly over the centroid, {name}, joints {margin} rad inside "
                  f"their limits: up to {a:5.2f} deg, posture {np.round(x, 3).tolist()}")
    lim = tilt_limit(m, 180.0, nominal_posture(), hand_base_goal=NOMINAL_HAND_BASE)
    print(f"facing uphill with the hand held at its rest point: tipping {lim.alpha_max_deg:5.1f}"
          f" deg, holding with friction 0.8 in that posture "
          f"{friction_limit(m, 180.0, lim.posture, 0.8):5.1f} deg")
