"""forceskills: constraint-based force-controlled assembly skills.

An implementation of the reactive force controller (two-stage QP with
admittance, robust force bounds by invariance control and joint limits),
skills and task programs, and sensorless force estimation, validated on a
simulated dual-arm ABB YuMi.
"""

from forceskills.errors import ForceSkillsError, RobotModelError, TaskError
from forceskills.robots import RobotModel, load_robot

__version__ = "0.1.0"
__all__ = ["ForceSkillsError", "RobotModel", "RobotModelError", "TaskError", "load_robot", "__version__"]
