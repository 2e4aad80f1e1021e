"""A skill: a named, ordered task hierarchy (the paper's "current state"). Level 0 has
the highest priority; a level holds one task or several tasks stacked together."""

from dataclasses import dataclass, field

POSTURE_LAWS = ("weighted", "weighted_static", "projection")


@dataclass
class Level:
    tasks: list

    @property
    def name(self) -> str:
        return "+".join(t.name for t in self.tasks)

    @property
    def dim(self) -> int:
        return sum(t.dim for t in self.tasks)


@dataclass
class Skill:
    name: str
    levels: list = field(default_factory=list)
    # How the posture level (the last level, if it holds one PostureTask) makes its
    # command: "weighted" = the paper's dynamically weighted law (eqs. 33-39) with the
    # derivative terms of the controllable directions, "weighted_static" = the same
    # without them, "projection" = the plain null-space projection (eq. 17).
    posture_law: str = "weighted"
    # Wheel rows of the constraint set to switch off (e.g. a wheel off the ground).
    inactive_constraints: tuple = ()
    # Motor groups: a disabled group gets zero torque (the wheels: viscous damping only),
    # applied after the hierarchy (the operator's enable switches).
    upper_body_enabled: bool = True
    base_enabled: bool = True

    def __post_init__(self):
        self.Validate()

    def Validate(self):
        if self.posture_law not in POSTURE_LAWS:
            raise ValueError(f"skill '{self.name}': posture_law '{self.posture_law}' unknown, "
                             f"allowed {list(POSTURE_LAWS)}")
        names = [t.name for level in self.levels for t in level.tasks]
        if len(set(names)) != len(names):
            raise ValueError(f"skill '{self.name}': task names must be unique, got {names}")
        for k, level in enumerate(self.levels):
            if not level.tasks:
                raise ValueError(f"skill '{self.name}': level {k} is empty")

    def tasks(self) -> dict:
        return {t.name: t for level in self.levels for t in level.tasks}

    def task(self, name: str):
        tasks = self.tasks()
        if name not in tasks:
            raise KeyError(f"skill '{self.name}': unknown task '{name}'; tasks are {sorted(tasks)}")
        return tasks[name]

    def Parameters(self) -> dict:
        """'task.param' -> value for every task parameter, and the skill's own
        'posture_law'."""
        out = {f"{t}.{k}": v for t, task in self.tasks().items()
               for k, v in task.Parameters().items()}
        out["posture_law"] = self.posture_law
        return out

    def SetParameter(self, key: str, value) -> None:
        """Set 'task.param' (e.g. 'com.kp') or 'posture_law' at run time."""
        if key == "posture_law":
            if value not in POSTURE_LAWS:
                raise ValueError(f"skill '{self.name}': posture_law '{value}' unknown, "
                                 f"allowed {list(POSTURE_LAWS)}")
            self.posture_law = value
            return
        if "." not in key:
            raise KeyError(f"skill '{self.name}': parameter '{key}' must be 'task.param'")
        task, param = key.split(".", 1)
        self.task(task).SetParameter(param, value)
