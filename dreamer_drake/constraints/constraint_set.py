"""The stack J_c of the active constraints (paper section 3: 1 wire + 3 rolling +
3 normal rows = 7 x 19 when all are on). Any constraint can be switched off and on at
run time, e.g. when a wheel loses contact; J_c then has fewer rows."""

from dataclasses import dataclass

import numpy as np

from pydrake.multibody.tree import JacobianWrtVariable

from dreamer_drake import _core
from dreamer_drake.constraints.constraint import Constraint, ConstraintRows
from dreamer_drake.constraints.wheel_contact import WheelContactKinematics, WheelContactPoint
from dreamer_drake.constraints.wheel_normal import WheelNormalConstraint
from dreamer_drake.constraints.wheel_rolling import WheelRollingConstraint
from dreamer_drake.constraints.wire import WireConstraint
from dreamer_drake.model.robot_indices import WHEEL_JOINTS


class ContactKinematics:
    """The wheels' contact kinematics at one state, each wheel evaluated once, on demand."""

    def __init__(self, wheels, context, terrain_normals, v):
        self._wheels = wheels
        self._context = context
        self._normals = np.asarray(terrain_normals, float).reshape(len(wheels), 3)
        self._v = v
        self._cache = {}

    @property
    def normals(self) -> np.ndarray:
        """(3, 3): the terrain normal under each wheel (rows)."""
        return self._normals

    def wheel(self, i):
        if i not in self._cache:
            self._cache[i] = self._wheels[i].Evaluate(self._context, self._normals[i], self._v)
        return self._cache[i]


class PackedContactKinematics:
    """ContactKinematics of the compiled core's contact_rows: every wheel evaluated in
    one call, each wheel's WheelContactKinematics made from its rows on demand."""

    def __init__(self, normals, geometry, J_centres, J_contacts, bias_centres, rolling_jv,
                 normal_jv):
        self._normals = normals
        self._packed = (geometry, J_centres, J_contacts, bias_centres, rolling_jv, normal_jv)
        self._cache = {}

    @property
    def normals(self) -> np.ndarray:
        """(3, 3): the terrain normal under each wheel (rows)."""
        return self._normals

    def wheel(self, i):
        if i not in self._cache:
            g, Jc, Jm, b, rjv, njv = self._packed
            row = g[i]
            self._cache[i] = WheelContactKinematics(
                row[0:3], row[3:6], row[6:9], row[9:12], row[12:15], Jc[3 * i:3 * i + 3],
                Jm[3 * i:3 * i + 3], b[i], float(rjv[i]), float(njv[i]))
        return self._cache[i]


@dataclass
class StackedConstraints:
    J: np.ndarray  # (m, nv)
    Jdot_v: np.ndarray  # (m,)
    names: list  # the row names, in order
    kinematics: ContactKinematics


class ConstraintSet:
    def __init__(self, model, constraints: list[Constraint], backend: str = "compiled"):
        names = [c.name for c in constraints]
        if len(set(names)) != len(names):
            raise ValueError(f"constraint names must be unique, got {names}")
        self._model = model
        self._constraints = list(constraints)
        self._active = {n: True for n in names}
        self._wheels = [WheelContactPoint(model, i, backend) for i in range(len(WHEEL_JOINTS))]
        # The paper's seven rows in their order run on the compiled core in one call.
        kinds = [WireConstraint] + [WheelRollingConstraint] * 3 + [WheelNormalConstraint] * 3
        self._packed = backend == "compiled" and \
            [type(c) for c in self._constraints] == kinds and \
            [getattr(c, "wheel", None) for c in self._constraints[1:]] == [0, 1, 2] * 2
        if self._packed:
            self._wire_row = self._constraints[0].Calc(None).J[0]
            self._radii = np.array([w.radius for w in self._wheels])
            self._zero = np.zeros(3)

    @property
    def names(self) -> list:
        return [c.name for c in self._constraints]

    def active_names(self) -> list:
        return [c.name for c in self._constraints if self._active[c.name]]

    def SetActive(self, name: str, active: bool) -> None:
        if name not in self._active:
            raise KeyError(f"unknown constraint '{name}'; constraints are {self.names}")
        self._active[name] = bool(active)

    def IsActive(self, name: str) -> bool:
        return self._active[name]

    def Calc(self, context, terrain_normals) -> StackedConstraints:
        """Rows of the active constraints at the control plant's state in `context`."""
        if self._packed:
            return self._CalcPacked(context, terrain_normals)
        v = self._model.plant.GetVelocities(context)
        kin = ContactKinematics(self._wheels, context, terrain_normals, v)
        rows = [(c.name, c.Calc(kin)) for c in self._constraints if self._active[c.name]]
        nv = self._model.nv
        if not rows:
            return StackedConstraints(np.zeros((0, nv)), np.zeros(0), [], kin)
        return StackedConstraints(np.vstack([r.J for _, r in rows]),
                                  np.concatenate([r.Jdot_v for _, r in rows]),
                                  [n for n, _ in rows], kin)


    def _CalcPacked(self, context, terrain_normals) -> StackedConstraints:
        plant, W, z = self._model.plant, self._model.world_frame, self._zero
        kV = JacobianWrtVariable.kV
        poses, jacobians, biases, omegas = [], [], [], []
        for w in self._wheels:
            poses.append(plant.EvalBodyPoseInWorld(context, w.body).GetAsMatrix34())
            jacobians.append(plant.CalcJacobianSpatialVelocity(context, kV, w.frame, z, W, W))
            biases.append(plant.CalcBiasSpatialAcceleration(context, kV, w.frame, z, W,
                                                            W).get_coeffs())
            omegas.append(plant.EvalBodySpatialVelocityInWorld(context, w.body).rotational())
        normals = np.asarray(terrain_normals, float).reshape(3, 3)
        active = [self._active[c.name] for c in self._constraints]
        J, Jdot_v, *packed = _core.contact_rows(
            *poses, *jacobians, *biases, *omegas, normals,
            plant.GetVelocities(context), self._radii, self._wire_row, active)
        names = [c.name for c, a in zip(self._constraints, active) if a]
        return StackedConstraints(J, Jdot_v, names, PackedContactKinematics(normals, *packed))


def MakeDreamerConstraints(model, backend: str = "compiled") -> ConstraintSet:
    """The paper's 7 rows: wire, three rolling, three normal (the wheels' kinematics on
    the compiled core or the numpy reference)."""
    wheels = range(len(WHEEL_JOINTS))
    return ConstraintSet(model, [WireConstraint(model)]
                         + [WheelRollingConstraint(i) for i in wheels]
                         + [WheelNormalConstraint(i) for i in wheels], backend)
