"""The reach task, ROS-free: goal sampling and validation, wrist rules, observation, reward."""
