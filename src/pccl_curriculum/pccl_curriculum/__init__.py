"""PCCL precision curricula: decay schedules (ROS-free) and the node that latches epsilon.

Importing the package pulls in only the ROS-free schedules; the node lives in
``pccl_curriculum.curriculum_node``.
"""

from pccl_curriculum.schedules import (
    KINDS,
    ScheduleConfig,
    ScheduleConfigError,
    epsilon_at,
    epsilon_curve,
)

__all__ = ["KINDS", "ScheduleConfig", "ScheduleConfigError", "epsilon_at", "epsilon_curve"]
