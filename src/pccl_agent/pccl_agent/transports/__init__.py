"""The ``Arm`` the trainer talks to: the simulator in this process, or the contract over ROS."""
