"""Robot descriptions and the Pinocchio-backed controller model."""

from forceskills.robots.loader import SHIPPED, load_robot
from forceskills.robots.model import ArmGroup, RobotModel

__all__ = ["SHIPPED", "ArmGroup", "RobotModel", "load_robot"]
