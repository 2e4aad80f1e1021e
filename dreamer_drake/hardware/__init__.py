"""Hardware runs over LCM (docs/design.md section 7): the message types, the hardware
interface the controller system runs against, the simulated robot behind the same
channels, the real-time loop and the link monitor."""

from dreamer_drake.hardware.hardware_interface import (
    DEFAULT_LCM_URL, HardwareInterface, HardwareInterfaceConfig, LinkStatus)
from dreamer_drake.hardware.simulated_robot_lcm import (
    RobotLinkConfig, RobotLinkStatus, SimulatedRobotLcm)

__all__ = ["DEFAULT_LCM_URL", "HardwareInterface", "HardwareInterfaceConfig", "LinkStatus",
           "RobotLinkConfig", "RobotLinkStatus", "SimulatedRobotLcm"]
