"""Operator events (the paper's operator switches) and their sources: a scenario's
timeline and, optionally, Meshcat buttons. A source outputs the cumulative list of
events so far; the state machine consumes the ones it has not seen."""

from dataclasses import dataclass, field

from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem

from dreamer_drake.controller.skill import Skill

EVENT_KINDS = ("enable_upper_body", "disable_upper_body", "enable_base", "disable_base",
               "start_skill", "stop_skill", "emergency_stop", "reset")
# What each kind does (skill_fsm.py; docs/skills.md lists them).
EVENT_MEANINGS = {
    "enable_upper_body": "powers the upper body: the requested skill runs (until then the "
                         "state machine runs `hold`, the joint brakes)",
    "disable_upper_body": "back to `hold` (the requested skill is kept for the next enable)",
    "enable_base": "powers the wheel motors (until then they only damp)",
    "disable_base": "the wheel motors only damp again",
    "start_skill": "requests the skill named by `skill` (runs once the upper body is "
                   "enabled)",
    "stop_skill": "requests `hold`",
    "emergency_stop": "the safe skill and the wheel motors off, latched until `reset`",
    "reset": "clears an emergency stop or a safety trigger: the requested skill runs "
             "again (the wheel motors stay off until `enable_base`)",
}


@dataclass
class OperatorEvent:
    # One of EVENT_KINDS.
    kind: str = ""
    # Time (s) at which a scheduled event fires.
    time: float = 0.0
    # start_skill: the skill's name.
    skill: str = ""

    def Validate(self, where="event"):
        if self.kind not in EVENT_KINDS:
            raise ValueError(f"{where}.kind: unknown operator event '{self.kind}', allowed "
                             f"{list(EVENT_KINDS)}")
        if self.kind == "start_skill" and not self.skill:
            raise ValueError(f"{where}: start_skill needs `skill`")
        if not self.time >= 0:
            raise ValueError(f"{where}.time: must be >= 0, got {self.time}")


class OperatorEventSource(LeafSystem):
    """Scheduled events (and Meshcat button presses when a Meshcat is given), output
    as the cumulative list of events that have happened. With a Meshcat: the fixed
    buttons (BUTTONS) and a `Start <skill>` button per skill of `skills` but the
    running one, which the optional input `skill` (the state machine's running skill)
    names; on a skill change the buttons follow. The output does not depend on that
    input (no loop through the controller)."""

    BUTTONS = (("Enable upper body", "enable_upper_body"), ("Enable base", "enable_base"),
               ("Emergency stop", "emergency_stop"), ("Reset", "reset"))

    def __init__(self, events: list, period: float = 0.01, meshcat=None, skills=()):
        super().__init__()
        for k, e in enumerate(events):
            e.Validate(f"events[{k}]")
        self._events = sorted(events, key=lambda e: e.time)
        self._meshcat = meshcat
        # label -> [event, clicks seen]; the Start buttons shown are in it too.
        self._buttons = {}
        self._skills = list(skills)
        self.running = None  # the skill whose Start button is hidden
        if meshcat is not None:
            for label, kind in self.BUTTONS:
                self._Add(label, OperatorEvent(kind))
            for name in self._skills:
                self._Add(f"Start {name}", OperatorEvent("start_skill", skill=name))
        # The model value is a Skill: AbstractValue.Make(None) fails on newer Drakes
        # (1.58: no Value instantiation for NoneType).
        self._skill_in = self.DeclareAbstractInputPort("skill", AbstractValue.Make(Skill("none")))
        self._pressed = self.DeclareAbstractState(AbstractValue.Make([]))
        if meshcat is not None:
            self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._Poll)
        self.DeclareAbstractOutputPort(
            "operator_events", lambda: AbstractValue.Make([]), self._Calc,
            prerequisites_of_calc={self.time_ticket(), self.all_state_ticket()})

    def _Add(self, label, event):
        self._meshcat.AddButton(label)
        self._buttons[label] = [event, 0]

    def _Follow(self, name):
        """Hides the running skill's Start button, shows the one it replaced."""
        if name == self.running:
            return
        if self.running in self._skills:
            self._Add(f"Start {self.running}", OperatorEvent("start_skill", skill=self.running))
        if name in self._skills:
            label = f"Start {name}"
            self._meshcat.DeleteButton(label, strict=False)
            self._buttons.pop(label, None)
        self.running = name

    def _Poll(self, context, state):
        pressed = list(context.get_abstract_state(self._pressed).get_value())
        for label, entry in self._buttons.items():
            event = entry[0]
            clicks = self._meshcat.GetButtonClicks(label)
            while entry[1] < clicks:
                entry[1] += 1
                pressed.append(OperatorEvent(event.kind, context.get_time(), event.skill))
        state.get_mutable_abstract_state(self._pressed).set_value(pressed)
        if self._skill_in.HasValue(context):
            skill = self._skill_in.Eval(context)
            if skill is not None:
                self._Follow(skill.name)

    def _Calc(self, context, output):
        t = context.get_time()
        due = [e for e in self._events if e.time <= t + 1e-12]
        pressed = list(context.get_abstract_state(self._pressed).get_value())
        # Merged by time (stable: scheduled first at equal times) so that the list only
        # grows at its end: the state machine applies the events past those it has seen.
        output.set_value(sorted(due + pressed, key=lambda e: e.time))
