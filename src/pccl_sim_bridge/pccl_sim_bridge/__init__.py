"""The arm side of PCCL: the UR5e description, Pinocchio FK, the MuJoCo simulator, the
real-arm bridge and the ROS nodes over them.

Import discipline: ``kinematics`` and ``sim_config`` need no MuJoCo (the agent uses them);
``simulator``, ``inproc_arm`` and ``render`` need MuJoCo; ``*_node`` modules are the only ones
that import rclpy.
"""
