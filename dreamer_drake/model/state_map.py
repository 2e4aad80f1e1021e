"""Maps between the simulated plant's layout (with rollers) and the control model's."""

import numpy as np
from pydrake.systems.framework import LeafSystem

from dreamer_drake.model.robot_indices import ACTUATED_JOINTS, ENCODER_JOINTS


class PlantToControlState(LeafSystem):
    """The true state of the simulated robot in the control model's layout: base pose
    and twist, and every 1-DoF joint (rollers dropped)."""

    def __init__(self, sim_indices, control_indices):
        super().__init__()
        self._sim_x = self.DeclareVectorInputPort("plant_state", sim_indices.nq + sim_indices.nv)
        s, c = sim_indices, control_indices
        self._src = np.concatenate([s.base_q, s.q_indices(ENCODER_JOINTS),
                                    s.nq + s.base_v, s.nq + s.v_indices(ENCODER_JOINTS)])
        self._dst = np.concatenate([c.base_q, c.q_indices(ENCODER_JOINTS),
                                    c.nq + c.base_v, c.nq + c.v_indices(ENCODER_JOINTS)])
        self._n = c.nq + c.nv
        self.DeclareVectorOutputPort("control_state", self._n, self._Calc)

    def Map(self, x_sim: np.ndarray) -> np.ndarray:
        x = np.zeros(self._n)
        x[self._dst] = x_sim[self._src]
        return x

    def _Calc(self, context, output):
        output.SetFromVector(self.Map(self._sim_x.Eval(context)))


def motor_to_actuation_matrix(sim_indices) -> np.ndarray:
    """(nu_plant x 12): tau_control (ACTUATED_JOINTS order) -> the plant's actuation port."""
    B = np.zeros((sim_indices.nu, len(ACTUATED_JOINTS)))
    B[sim_indices.u_order, np.arange(len(ACTUATED_JOINTS))] = 1.0
    return B
