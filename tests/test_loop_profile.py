"""LoopProfile (scenario/loop_profile.py) and `dreamer-drake benchmark --scenarios`:
each Python system's callbacks are charged to its category, nested callbacks
exclusively, and the shares of a scenario's wall time sum to one."""

import json
import time

import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from dreamer_drake import cli
from dreamer_drake.scenario.loop_profile import CATEGORIES, LoopProfile


class SensorSampler(LeafSystem):  # named as the sensors' class: charged to "sensors"
    def __init__(self):
        super().__init__()
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(0.01, 0.0, self._Update)
        self.DeclareVectorOutputPort("y", 1, self._Calc)

    def _Update(self, context, state):
        pass

    def _Calc(self, context, output):
        time.sleep(0.005)
        output.SetFromVector([context.get_time()])


class SkillFSM(LeafSystem):  # reads the sampler's output inside its own update
    def __init__(self):
        super().__init__()
        self.u = self.DeclareVectorInputPort("u", 1)
        self.DeclareDiscreteState(1)
        self.DeclarePeriodicDiscreteUpdateEvent(0.01, 0.0, self._Update)

    def _Update(self, context, state):
        self.u.Eval(context)


def test_callbacks_are_charged_to_their_system_exclusively():
    with LoopProfile() as profile:
        builder = DiagramBuilder()
        a = builder.AddSystem(SensorSampler())
        b = builder.AddSystem(SkillFSM())
        builder.Connect(a.get_output_port(), b.get_input_port())
        simulator = Simulator(builder.Build())
        simulator.Initialize()
        t0 = time.perf_counter()
        simulator.AdvanceTo(0.095)  # 10 updates of each
        wall = time.perf_counter() - t0
    assert profile.calls["sensors"] >= 20 and profile.calls["fsm"] == 10
    assert profile.seconds["sensors"] >= 10 * 0.005
    # The sampler's output, computed inside the state machine's update, is not
    # charged to it (10 updates doing nothing else: well under 1 ms each).
    assert profile.seconds["fsm"] < 0.01
    shares = profile.shares(wall)
    assert sum(shares.values()) == pytest.approx(1.0)
    # Outside the context manager nothing is wrapped.
    assert LeafSystem.DeclareVectorOutputPort.__name__ == "DeclareVectorOutputPort"
    assert "loop_profile" not in getattr(LeafSystem.DeclareVectorOutputPort, "__module__", "")


def test_benchmark_scenarios_json(capsys):
    """`benchmark --scenarios --json`: per scenario the real-time factor and the shares
    of wall time per system (they sum to one), JSON on standard output."""
    assert cli.main(["benchmark", "--scenarios", "--seconds", "0.05", "--only",
                     "balance_push", "--no-meshcat", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    row = r["scenarios"]["balance_push"]
    assert row["realtime_factor"] > 0 and row["plant_alone_realtime_factor"] > 0
    assert set(CATEGORIES) <= set(row["shares"])
    assert sum(row["shares"].values()) == pytest.approx(1.0)
    assert all(0.0 <= v <= 1.0 for v in row["shares"].values())
    assert row["shares"]["controller"] > 0 and row["shares"]["estimator"] > 0
    # One controller tick per controller period (the scenario's: 5 ms), per 1 ms.
    assert row["calls_per_tick"]["controller"] == pytest.approx(0.2, abs=0.03)
