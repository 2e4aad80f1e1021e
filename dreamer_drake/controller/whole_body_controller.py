"""WholeBodyController: the Drake LeafSystem around WholeBodyControl (Algorithm 1).

Ports
  in   estimated_state   q (20) and v (19) of the control model, stacked
  in   terrain_normals   9 = three unit normals in world, row i under wheel i
  in   skill             AbstractValue[Skill]: the task hierarchy
  out  motor_torques     12, ACTUATED_JOINTS order (zero-order hold between ticks)
  out  task_status       AbstractValue[ControlStatus]

It runs as a periodic unrestricted update (the configured period, default 1 ms), like
a real-time controller: the torque computed from the inputs at tick k is output until
tick k+1. Its state is the held torque, the last status and the posture law's history.
"""

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import BasicVector, LeafSystem

from dreamer_drake.controller.skill import Skill
from dreamer_drake.controller.whole_body_control import (
    ControlStatus, ControllerMemory, WholeBodyControl)
from dreamer_drake.model.robot_indices import ACTUATED_JOINTS


class WholeBodyController(LeafSystem):
    def __init__(self, model, period: float = 1e-3, **control_options):
        super().__init__()
        if not period > 0:
            raise ValueError(f"controller period must be > 0 s, got {period}")
        self.model = model
        self.period = period
        self.control = WholeBodyControl(model, **control_options)
        nx = model.nq + model.nv
        self._state_in = self.DeclareVectorInputPort("estimated_state", nx)
        self._normals_in = self.DeclareVectorInputPort("terrain_normals", 9)
        self._skill_in = self.DeclareAbstractInputPort("skill", AbstractValue.Make(Skill("none")))
        self._tau = self.DeclareDiscreteState(len(ACTUATED_JOINTS))
        self._status = self.DeclareAbstractState(AbstractValue.Make(ControlStatus(valid=False, fault="not started")))
        self._memory = self.DeclareAbstractState(AbstractValue.Make(ControllerMemory()))
        self.DeclarePeriodicUnrestrictedUpdateEvent(period, 0.0, self._Update)
        self.DeclareStateOutputPort("motor_torques", self._tau)
        self.DeclareStateOutputPort("task_status", self._status)

    def _Update(self, context, state):
        x = self._state_in.Eval(context)
        nq = self.model.nq
        # The context's value must not be changed in place.
        memory = context.get_abstract_state(self._memory).get_value().Advanced()
        result = self.control.Compute(x[:nq], x[nq:], self._normals_in.Eval(context),
                                      self._skill_in.Eval(context), context.get_time(), memory)
        state.get_mutable_discrete_state(self._tau).set_value(result.tau)
        state.get_mutable_abstract_state(self._status).set_value(result.status)
        state.get_mutable_abstract_state(self._memory).set_value(memory)
