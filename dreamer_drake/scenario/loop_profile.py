"""Where a closed loop's wall time goes, by system.

`LoopProfile` times every callback that a Python LeafSystem declares (output-port
calculations, discrete, unrestricted and publish events, initialization events) and
the Simulator's monitor (the fall monitor), while it is active: it wraps the
LeafSystem declaration methods, so it must be active while the diagram is BUILT (and
while it runs). Each callback's time is its own (exclusive): a callback that evaluates
another system's output port (the sensor sampler reading the state map, the probe
reading the controller's status) is charged only for its own work; the C++ systems it
pulls in (Drake's IMU sensors, the plant's kinematics outputs) are charged to it.
Python's copy.deepcopy, which Drake calls to copy Python objects held in abstract
state, is timed as its own category, `deepcopy`, and its calls counted.

What is not a Python callback -- the plant's step (SAP), Drake's event dispatch and
context copies, the C++ loggers -- is wall time minus the callbacks' sum:
`plant_and_framework`. `shares()` splits it into `plant` and `other` with the wall time
of the same plant stepped alone (`plant_alone_wall`, measured by the caller), so that
`plant` is an estimate: the plant alone makes the same number of steps with the same
contacts only approximately. The plant's own Python systems (the tilting platform's
drive) are timed as `plant`.

Categories (CATEGORIES): the class of the system that declared the callback names it
(CATEGORY_OF_CLASS); a Python system not listed there goes to `other`.
"""

import copy
import functools
import time

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import LeafSystem

CATEGORIES = ("plant", "sensors", "estimator", "fsm", "controller", "probes",
              "disturbances", "other")

CATEGORY_OF_CLASS = {
    "TiltTrajectory": "plant",  # the tilting platform's motion, part of the plant
    "SensorSampler": "sensors",
    "PlantToControlState": "sensors",  # the true state for the probes and loggers
    "TrueTerrainNormals": "probes",
    "Estimator": "estimator",
    "SkillFSM": "fsm",
    "OperatorEventSource": "fsm",
    "WholeBodyController": "controller",
    "MetricsProbe": "probes",
    "Disturbances": "disturbances",
}

_DECLARATIONS = (
    "DeclareVectorOutputPort", "DeclareAbstractOutputPort",
    "DeclarePeriodicDiscreteUpdateEvent", "DeclarePeriodicUnrestrictedUpdateEvent",
    "DeclarePeriodicPublishEvent", "DeclareInitializationDiscreteUpdateEvent",
    "DeclareInitializationUnrestrictedUpdateEvent", "DeclareInitializationPublishEvent",
    "DeclareForcedPublishEvent", "DeclarePerStepPublishEvent",
    "DeclarePerStepDiscreteUpdateEvent", "DeclarePerStepUnrestrictedUpdateEvent")


class LoopProfile:
    """Exclusive wall time (s) and call counts per category; a context manager."""

    def __init__(self):
        self.seconds = {c: 0.0 for c in CATEGORIES}  # "plant": its Python systems
        self.seconds["deepcopy"] = 0.0
        self.calls = {c: 0 for c in self.seconds}
        self._stack = []  # per active callback: [category, time in nested callbacks]
        self._saved = {}

    # ---- timing --------------------------------------------------------------------
    def _timed(self, category, fn):
        seconds, calls, stack = self.seconds, self.calls, self._stack
        clock = time.perf_counter

        @functools.wraps(fn)
        def wrapper(*args, **kwargs):
            # A deepcopy inside a deepcopy (its recursion) is the same call.
            outer = stack[-1][0] if stack else None
            stack.append([category, 0.0])
            t0 = clock()
            try:
                return fn(*args, **kwargs)
            finally:
                elapsed = clock() - t0
                nested = stack.pop()[1]
                seconds[category] += elapsed - nested
                if not (category == "deepcopy" and outer == "deepcopy"):
                    calls[category] += 1
                if stack:
                    stack[-1][1] += elapsed
        return wrapper

    def _wrap_declaration(self, name, original):
        profile = self

        def declare(system, *args, **kwargs):
            category = CATEGORY_OF_CLASS.get(type(system).__name__, "other")
            args = [profile._timed(category, a) if callable(a) and not isinstance(a, type)
                    else a for a in args]
            kwargs = {k: profile._timed(category, v) if k in ("calc", "update", "publish")
                      and callable(v) else v for k, v in kwargs.items()}
            return original(system, *args, **kwargs)
        declare.__name__ = name
        return declare

    def __enter__(self):
        for name in _DECLARATIONS:
            original = getattr(LeafSystem, name, None)
            if original is not None:
                self._saved[(LeafSystem, name)] = original
                setattr(LeafSystem, name, self._wrap_declaration(name, original))
        set_monitor = Simulator.set_monitor
        self._saved[(Simulator, "set_monitor")] = set_monitor
        profile = self
        Simulator.set_monitor = lambda sim, monitor: set_monitor(
            sim, profile._timed("probes", monitor))
        self._saved[(copy, "deepcopy")] = copy.deepcopy
        copy.deepcopy = self._timed("deepcopy", copy.deepcopy)
        return self

    def __exit__(self, *exc):
        for (owner, name), original in self._saved.items():
            setattr(owner, name, original)
        self._saved.clear()
        return False

    # ---- results -------------------------------------------------------------------
    def shares(self, wall: float, plant_alone_wall: float | None = None) -> dict:
        """Share of `wall` (s) per category; they sum to 1. `deepcopy` (Python deep
        copies, most of them Drake's copies of abstract state) is its own category;
        with plant_alone_wall (the plant's wall time, its Python systems included),
        what no callback took is split into `plant` (up to plant_alone_wall with the
        plant's Python systems) and `other`, else it is `plant_and_framework`."""
        rest = max(0.0, wall - sum(self.seconds.values()))
        out = {c: s / wall for c, s in self.seconds.items()}
        if plant_alone_wall is None:
            out["plant_and_framework"] = rest / wall
        else:
            plant = min(rest, max(0.0, plant_alone_wall - self.seconds["plant"]))
            out["plant"] += plant / wall
            out["other"] += (rest - plant) / wall
        return out
