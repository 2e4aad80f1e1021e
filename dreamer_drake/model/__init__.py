"""Robot and terrain models: the control plant, the simulated plant, their indices."""

from dreamer_drake.model.paths import models_dir, dreamer_urdf_path
from dreamer_drake.model.robot_indices import RobotIndices
from dreamer_drake.model.control_model import ControlModel
