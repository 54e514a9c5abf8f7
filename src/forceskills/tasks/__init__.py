"""Task variables of the paper: absolute and relative frame poses (3), (45), (46)."""

from forceskills.tasks.pose import ANGULAR, COMPONENTS, PoseTask, TaskState, normalize_components

__all__ = ["ANGULAR", "COMPONENTS", "PoseTask", "TaskState", "normalize_components"]
