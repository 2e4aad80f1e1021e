"""SkillFSM: the skill state machine (docs/design.md section 6).

It holds the requested skill and the operator switches, and outputs the skill the
controller runs:
  - emergency stop                 -> the safe skill, until `reset`
  - a safety trigger (below)       -> the safe skill, until `reset`
  - upper body not enabled         -> the `hold` skill (posture held, emulating the
                                      joint brakes of the powered-down robot)
  - otherwise                      -> the requested skill (start_skill / stop_skill;
                                      stop returns to `hold`)
with the base motors masked (wheel damping only) until `enable_base`.

Safety triggers, from the controller's task status and the estimated state:
  - the controller reports an invalid input for `max_invalid_ticks` ticks in a row;
  - the base tilts (estimated) more than `max_tilt_deg` from the terrain normal's
    direction... from vertical;
  - the CoM task's error exceeds `max_com_error` (m);
  - a level named in `infeasible_levels` stays infeasible for `infeasible_ticks` ticks.
The safe skill (default `safe`) holds the posture stiffly and damps the base; it has no
CoM task, so it cannot fight a fall with big upper-body motions.
"""

import copy
from dataclasses import dataclass, field, replace
import math

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from dreamer_drake.controller.skill import Skill
from dreamer_drake.controller.whole_body_control import ControlStatus


@dataclass
class SafetyConfig:
    # Switch to the safe skill when the base tilts more than this from vertical (deg).
    max_tilt_deg: float = 40.0
    # ... when the CoM task's error exceeds this (m).
    max_com_error: float = 0.15
    # Name of the CoM task whose error is watched.
    com_task: str = "com"
    # ... after this many consecutive ticks with an invalid controller input.
    max_invalid_ticks: int = 20
    # Level names (e.g. "hand_base") whose infeasibility for `infeasible_ticks`
    # consecutive ticks triggers the safe skill.
    infeasible_levels: list[str] = field(default_factory=list)
    infeasible_ticks: int = 200
    # The skill to switch to.
    safe_skill: str = "safe"


@dataclass
class FsmState:
    """The state machine's state. A value held in a context is never modified (SkillFSM
    replaces it with a new one when something changes), so Drake's copies of the
    context's state share it (__deepcopy__ returns the same object); a caller that
    reads one (the fsm_state output) must not modify it either."""
    requested: str = "hold"
    upper_body_enabled: bool = False
    base_enabled: bool = False
    latched_safe: bool = False
    reason: str = "start"
    events_seen: int = 0
    invalid_ticks: int = 0
    infeasible_ticks: dict = field(default_factory=dict)
    transitions: list = field(default_factory=list)  # (time, from, to, reason)

    def __deepcopy__(self, memo):
        return self

    def active(self, safety: SafetyConfig) -> str:
        if self.latched_safe:
            return safety.safe_skill
        if not self.upper_body_enabled:
            return "hold"
        return self.requested


class SkillFSM(LeafSystem):
    def __init__(self, skills: dict, *, initial_skill: str = "hold", period: float = 1e-3,
                 safety: SafetyConfig | None = None, upper_body_enabled: bool = False,
                 base_enabled: bool = False, nq: int = 20):
        super().__init__()
        self.safety = safety or SafetyConfig()
        for required in ("hold", self.safety.safe_skill, initial_skill):
            if required not in skills:
                raise ValueError(f"skills: the state machine needs a skill '{required}'; "
                                 f"have {sorted(skills)}")
        self.skills = dict(skills)
        self._nq = nq
        self._events = self.DeclareAbstractInputPort("operator_events", AbstractValue.Make([]))
        self._status = self.DeclareAbstractInputPort("task_status",
                                                     AbstractValue.Make(ControlStatus()))
        self._x = self.DeclareVectorInputPort("estimated_state", nq + 19)
        initial = FsmState(requested=initial_skill, upper_body_enabled=upper_body_enabled,
                           base_enabled=base_enabled)
        self._state = self.DeclareAbstractState(AbstractValue.Make(initial))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._Update)
        self.DeclareAbstractOutputPort("skill", lambda: AbstractValue.Make(Skill("none")),
                                       self._CalcSkill)
        self.DeclareStateOutputPort("fsm_state", self._state)

    # ------------------------------------------------------------------------------
    def _Update(self, context, state):
        # Copy on write: a tick where nothing changes (the common one) leaves the state
        # as it is, without allocating.
        cur = context.get_abstract_state(self._state).get_value()
        s = cur
        events = self._events.Eval(context) if self._events.HasValue(context) else ()
        if len(events) > cur.events_seen:
            s = self._Own(s, cur)
            for e in events[cur.events_seen:]:
                self._Apply(s, e)
            s.events_seen = len(events)
        elif len(events) < cur.events_seen:
            s = self._Own(s, cur)
            s.events_seen = len(events)
        if self._status.HasValue(context):
            s = self._Watch(s, cur, self._status.Eval(context), self._x.Eval(context))
        if s is cur:
            return
        before, after = cur.active(self.safety), s.active(self.safety)
        if after != before:
            s.transitions.append((context.get_time(), before, after, s.reason))
        state.get_mutable_abstract_state(self._state).set_value(s)

    @staticmethod
    def _Own(s: FsmState, cur: FsmState) -> FsmState:
        """s, or a copy of it (its lists too) if it is the context's value."""
        if s is not cur:
            return s
        return replace(cur, transitions=list(cur.transitions),
                       infeasible_ticks=dict(cur.infeasible_ticks))

    def _Apply(self, s: FsmState, e):
        kind = e.kind
        if kind == "enable_upper_body":
            s.upper_body_enabled = True
        elif kind == "disable_upper_body":
            s.upper_body_enabled = False
        elif kind == "enable_base":
            s.base_enabled = True
        elif kind == "disable_base":
            s.base_enabled = False
        elif kind == "start_skill":
            if e.skill not in self.skills:
                s.reason = f"start_skill ignored: unknown skill '{e.skill}'"
                return
            s.requested = e.skill
        elif kind == "stop_skill":
            s.requested = "hold"
        elif kind == "emergency_stop":
            s.latched_safe = True
            s.base_enabled = False
        elif kind == "reset":
            s.latched_safe = False
            s.invalid_ticks = 0
            s.infeasible_ticks = {}
        s.reason = kind if kind != "start_skill" else f"start_skill {e.skill}"

    def _Watch(self, s: FsmState, cur: FsmState, status, x) -> FsmState:
        """s after this tick's safety checks (a copy of it if something changes and s
        is the context's value `cur`)."""
        if s.latched_safe:
            return s
        cfg = self.safety
        invalid = 0 if status.valid else s.invalid_ticks + 1
        if invalid != s.invalid_ticks:
            s = self._Own(s, cur)
            s.invalid_ticks = invalid
        if s.invalid_ticks >= cfg.max_invalid_ticks:
            return self._Trip(self._Own(s, cur), f"controller input invalid for "
                              f"{s.invalid_ticks} ticks: {status.fault}")
        w, qx, qy, qz = x[:4].tolist()  # Python floats: a few us less than numpy here
        n2 = w * w + qx * qx + qy * qy + qz * qz
        if math.isfinite(n2) and n2 > 0.25:  # finite, and norm over 0.5
            # The z axis of the base, its world z part, for the normalized quaternion.
            cos_tilt = 1.0 - 2.0 * (qx * qx + qy * qy) / n2
            tilt = math.degrees(math.acos(max(-1.0, min(1.0, cos_tilt))))
            if tilt > cfg.max_tilt_deg:
                return self._Trip(self._Own(s, cur),
                                  f"base tilt {tilt:.1f} deg over {cfg.max_tilt_deg} deg")
        for level in status.levels:
            if level.name == cfg.com_task and level.error_norm > cfg.max_com_error:
                return self._Trip(self._Own(s, cur), f"CoM error {level.error_norm:.3f} m "
                                  f"over {cfg.max_com_error} m")
            if level.name in cfg.infeasible_levels:
                n = 0 if level.feasible else s.infeasible_ticks.get(level.name, 0) + 1
                if s.infeasible_ticks.get(level.name) != n:
                    s = self._Own(s, cur)
                    s.infeasible_ticks[level.name] = n
                if n >= cfg.infeasible_ticks:
                    return self._Trip(self._Own(s, cur),
                                      f"level {level.name} infeasible for {n} ticks")
        return s

    @staticmethod
    def _Trip(s: FsmState, reason: str) -> FsmState:
        s.latched_safe = True
        s.reason = reason
        return s

    def _CalcSkill(self, context, output):
        """The active skill itself (not a copy: readers must not modify it), or, while
        the base is not enabled, a shallow copy of it with its base motors off."""
        s = context.get_abstract_state(self._state).get_value()
        skill = self.skills[s.active(self.safety)]
        if skill.base_enabled and not s.base_enabled:
            skill = copy.copy(skill)
            skill.base_enabled = False
        output.set_value(skill)

    # ------------------------------------------------------------------------------
    def Parameters(self) -> dict:
        """'skill.task.param' -> value of every skill."""
        return {f"{name}.{k}": v for name, skill in self.skills.items()
                for k, v in skill.Parameters().items()}

    def SetParameter(self, key: str, value):
        """Set 'skill.task.param' at run time (e.g. 'kinesthetic.com.kp')."""
        name, _, rest = key.partition(".")
        if name not in self.skills:
            raise KeyError(f"unknown skill '{name}' in '{key}'; skills are {sorted(self.skills)}")
        self.skills[name].SetParameter(rest, value)
