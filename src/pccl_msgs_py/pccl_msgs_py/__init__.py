"""The PCCL topic contract: names, joint facts, QoS and message <-> numpy conversion.

``contract`` is pure Python (no ROS import) so the ROS-free cores can use the joint
names and limits; ``qos`` and ``conversions`` import the ROS message and QoS types.
"""

from pccl_msgs_py.contract import (
    JOINT_NAMES,
    MAX_JOINT_VELOCITY,
    MAX_STEP_RAD,
    NUM_JOINTS,
    POSITION_LIMITS,
    ContractError,
)

__all__ = [
    "JOINT_NAMES",
    "MAX_JOINT_VELOCITY",
    "MAX_STEP_RAD",
    "NUM_JOINTS",
    "POSITION_LIMITS",
    "ContractError",
]
