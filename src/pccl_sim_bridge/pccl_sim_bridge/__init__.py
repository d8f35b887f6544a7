"""The arm side of PCCL: the UR5e description, Pinocchio FK, the goal sampler, the MuJoCo
simulator and the ROS nodes over them.

Import discipline: ``kinematics`` and ``goal_sampler`` need Pinocchio but not MuJoCo (the
agent uses them); ``simulator`` needs MuJoCo; ``*_node`` modules are the only ones that
import rclpy.
"""
