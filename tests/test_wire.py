"""The hip-thorax wire in simulation: SAP's coupler constraint keeps q_hip = q_thorax
while the hip motor drives the torso through its range."""

import math

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from dreamer_drake.model.robot_indices import ENCODER_JOINTS
from dreamer_drake.model.simulated_plant import AddSimulatedDreamer

LOW, HIGH = math.radians(-15.0), math.radians(45.0)
PERIOD = 6.0  # s: one full sweep -15 -> 45 -> -15 deg, peak rate 31 deg/s
# Hip servo: SAP implicit PD. The upper body above the hip (~23 kg, ~2.5 kg m^2 about
# the hip axis) weighs up to ~50 N m at 45 deg: with kp = 5000 N m/rad the droop is
# <= 0.6 deg; kd = 2 sqrt(kp I) ~ 220 (critically damped).
KP, KD = 5000.0, 220.0
# The bound. The coupler is a holonomic constraint solved by SAP each step
# together with contact; the wire carries the thorax's gravity and inertia torque
# (up to ~30 N m). Measured max |q_hip - q_thorax| = 2e-8 rad (printed below); without
# the coupler the thorax, unactuated, would fold under its own weight.
TOL = 1e-3  # rad


class HipSweep(LeafSystem):
    """Desired [q; v] of the instance's 12 actuators: the hip follows
    q = mid - amp cos(2 pi t / T) (starts at LOW at rest, HIGH at T/2); the other
    entries are ignored (no PD gains on them)."""

    def __init__(self, hip_u):
        super().__init__()
        self._u = hip_u
        self.DeclareVectorOutputPort("desired", 24, self._calc)

    @staticmethod
    def reference(t):
        mid, amp, w = 0.5 * (LOW + HIGH), 0.5 * (HIGH - LOW), 2 * math.pi / PERIOD
        return mid - amp * math.cos(w * t), amp * w * math.sin(w * t)

    def _calc(self, context, output):
        x = np.zeros(24)
        x[self._u], x[12 + self._u] = self.reference(context.get_time())
        output.SetFromVector(x)


def test_wire_keeps_hip_and_thorax_together():
    builder = DiagramBuilder()
    sim = AddSimulatedDreamer(builder, pd_gains={"hip_pitch": (KP, KD)})
    plant, idx = sim.plant, sim.indices
    sweep = builder.AddSystem(HipSweep(idx.actuator_u["hip_pitch"]))
    builder.Connect(sweep.get_output_port(), plant.get_desired_state_input_port(sim.model_instance))
    diagram = builder.Build()
    ctx = diagram.CreateDefaultContext()
    pc = plant.GetMyMutableContextFromRoot(ctx)
    plant.SetPositions(pc, sim.StandingPositions(joints={"hip_pitch": LOW}))
    plant.get_actuation_input_port(sim.model_instance).FixValue(pc, np.zeros(12))
    # Everything but hip and thorax held (Joint.Lock): wheels braked, waist and arm
    # rigid, so the hip motor alone moves the torso.
    for n in ENCODER_JOINTS:
        if n not in ("hip_pitch", "thorax_pitch"):
            plant.GetJointByName(n, sim.model_instance).Lock(pc)
    simulator = Simulator(diagram, ctx)
    iq_hip, iq_thx = idx.joints["hip_pitch"].q, idx.joints["thorax_pitch"].q
    hip, gap = [], []
    for k in range(1, int(PERIOD / 0.01) + 1):
        simulator.AdvanceTo(0.01 * k)
        q = plant.GetPositions(pc)
        hip.append(q[iq_hip])
        gap.append(abs(q[iq_hip] - q[iq_thx]))
    hip = np.array(hip)
    print(f"\nhip range [{math.degrees(hip.min()):.2f}, {math.degrees(hip.max()):.2f}] deg, "
          f"max |q_hip - q_thorax| = {max(gap):.2e} rad")
    # The torso really went through the range (within 1 deg of both ends) ...
    assert math.degrees(hip.max()) >= 44.0
    assert math.degrees(hip.min()) <= -14.0
    # ... with the wire holding q_hip = q_thorax at every sample.
    assert max(gap) < TOL
    # The robot stayed upright on its wheels (the lean moved the CoM by ~6 cm only).
    R = plant.EvalBodyPoseInWorld(pc, plant.GetBodyByName("base_link")).rotation().matrix()
    assert R[2, 2] > math.cos(math.radians(5.0))
