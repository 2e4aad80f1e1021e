"""The simulated person of the slope scenarios (disturbances.person), through the
Disturbances system's ports on a plant that is built but not simulated: its state is
fixed (the hand still) and changed between Simulator.AdvanceTo calls to move the hand.

  * profile "min_jerk": the target passes through each waypoint at its time, at rest
    (zero velocity and acceleration there), its velocity (read through the damper, the
    spring off) matching the finite difference of its position;
  * max_lead: a person who waits, the target stops short of max_lead ahead of a hand that
    is held back, and moves on when the hand follows;
  * bad values of both name the field.
"""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from dreamer_drake.model.simulated_plant import SimulatedPlantConfig
from dreamer_drake.robot.simulated_robot import SimulatedRobot
from dreamer_drake.scenario.disturbances import (Disturbances, DisturbancesConfig,
                                                 PersonConfig)

WAYPOINTS = [[1.0, 0.0, 0.0, 0.0], [3.0, 0.4, 0.0, 0.1], [4.0, 0.0, 0.2, 0.0]]


@pytest.fixture(scope="module")
def sim():
    return SimulatedRobot(SimulatedPlantConfig()).sim


class PersonRig:
    def __init__(self, sim, **person):
        cfg = DisturbancesConfig(person=PersonConfig(enabled=True, start_time=0.5, **person))
        b = DiagramBuilder()
        self.d = b.AddSystem(Disturbances(sim, cfg))
        b.ExportInput(self.d.GetInputPort("plant_state"), "plant_state")
        self.diagram = b.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.sim = sim
        self.q0 = sim.StandingPositions()
        self.SetBaseX(0.0)
        self.simulator = Simulator(self.diagram, self.context)
        self.simulator.Initialize()
        self.dctx = self.d.GetMyContextFromRoot(self.context)

    def SetBaseX(self, dx):
        """The robot standing still, its floating base moved dx along world x."""
        q = self.q0.copy()
        q[4] += dx  # q = [quaternion wxyz, base xyz, joints]
        self.diagram.GetInputPort("plant_state").FixValue(
            self.context, np.concatenate([q, np.zeros(self.sim.plant.num_velocities())]))

    def hand(self):
        plant = self.sim.plant
        ctx = plant.CreateDefaultContext()
        plant.SetPositions(ctx, self.diagram.GetInputPort("plant_state").Eval(self.context)[
            :plant.num_positions()])
        return plant.CalcPointsPositions(ctx, plant.GetFrameByName(
            "hand", self.sim.model_instance), np.zeros(3), plant.world_frame()).reshape(3)

    def target(self, t):
        self.simulator.AdvanceTo(t)
        return self.d.GetOutputPort("person_target").Eval(self.dctx).copy()

    def force(self, t):
        self.simulator.AdvanceTo(t)
        return self.d.GetOutputPort("person_force").Eval(self.dctx).copy()


def test_min_jerk_path_passes_each_waypoint_at_rest(sim):
    # Spring off, unit damper, no force limit: on the still hand the force is the
    # target's velocity.
    rig = PersonRig(sim, waypoints=WAYPOINTS, profile="min_jerk", stiffness=0.0,
                    damping=1.0, max_force=1e9)
    anchor = rig.target(0.8)
    np.testing.assert_allclose(anchor, rig.hand(), atol=1e-12)
    W = np.array(WAYPOINTS)
    h = 1e-3  # finite-difference step (s)
    for t, *d in WAYPOINTS:
        np.testing.assert_allclose(rig.target(t) - anchor, d, atol=1e-9,
                                   err_msg=f"waypoint at t = {t}")
        assert np.linalg.norm(rig.force(t)) < 1e-9, f"velocity at the waypoint t = {t}"
        # At rest and not accelerating: the displacement 10 ms on is O(h^3) (linear: 2 mm).
        if t < W[-1, 0]:
            at = rig.target(t)
            step = np.linalg.norm(rig.target(t + 10 * h) - at)
            assert step < 1e-5, f"moved {step} m in 10 ms from the waypoint at t = {t}"
    # Between the waypoints, the velocity is the position's rate (central differences),
    # and it is not the linear profile's constant velocity: it peaks mid-segment.
    rig = PersonRig(sim, waypoints=WAYPOINTS, profile="min_jerk", stiffness=0.0,
                    damping=1.0, max_force=1e9)
    for t in (1.3, 2.0, 2.6, 3.4, 3.75):
        behind = rig.target(t - h)
        v = rig.force(t)
        fd = (rig.target(t + h) - behind) / (2 * h)
        np.testing.assert_allclose(v, fd, atol=1e-5, err_msg=f"velocity at t = {t}")
    mean = (W[1, 1:] - W[0, 1:]) / (W[1, 0] - W[0, 0])
    rig = PersonRig(sim, waypoints=WAYPOINTS, profile="min_jerk", stiffness=0.0,
                    damping=1.0, max_force=1e9)
    assert np.linalg.norm(rig.force(1.2)) < 0.5 * np.linalg.norm(mean)
    assert np.linalg.norm(rig.force(2.0)) > 1.8 * np.linalg.norm(mean)
    # Held after the last waypoint.
    np.testing.assert_allclose(rig.target(6.0) - anchor, W[-1, 1:], atol=1e-9)
    assert np.linalg.norm(rig.force(6.0)) < 1e-12


def test_person_who_waits_stops_short_of_max_lead_and_goes_on(sim):
    max_lead = 0.1
    rig = PersonRig(sim, waypoints=[[1.0, 0.0, 0.0, 0.0], [3.0, 0.4, 0.0, 0.0]],
                    max_lead=max_lead)
    anchor = rig.target(0.8)
    # The path runs at its pace (0.2 m/s) while the lead is under half of max_lead.
    np.testing.assert_allclose(rig.target(1.2) - anchor, [0.04, 0, 0], atol=1e-9)
    # The hand held back: the target slows and stops short of max_lead.
    leads = [np.linalg.norm(rig.target(t) - rig.hand()) for t in (1.5, 2.0, 2.5, 3.5)]
    assert 0.5 * max_lead < leads[0] < max_lead
    assert np.all(np.diff(leads) >= -1e-12) and leads[-1] < max_lead, leads
    assert leads[-1] - leads[-2] < 1e-3, f"the target still runs on: {leads}"
    # The hand moves on 0.33 m, past the target: a target behind the hand runs at the
    # path's full pace (the lead is along the path: not held back by a hand ahead), on
    # to the path's end, 0.07 m ahead of the hand.
    rig.SetBaseX(0.33)
    t_now = rig.context.get_time()
    before = rig.target(t_now)
    np.testing.assert_allclose(rig.target(t_now + 0.2) - before, [0.04, 0, 0], atol=1e-9)
    np.testing.assert_allclose(rig.target(t_now + 5.0) - anchor, [0.4, 0, 0], atol=1e-9)


@pytest.mark.parametrize("field, value, message", [
    ("profile", "cubic", "disturbances.person.profile"),
    ("max_lead", 0.0, "disturbances.person.max_lead"),
    ("max_lead", float("nan"), "disturbances.person.max_lead"),
])
def test_bad_person_values_name_the_field(sim, field, value, message):
    with pytest.raises(ValueError, match=message.replace(".", r"\.")):
        PersonRig(sim, waypoints=WAYPOINTS, **{field: value})
