#!/usr/bin/env bash
# Source ROS 2 and the workspace, then run the command (default: train on the sim).
set -e
source /opt/ros/jazzy/setup.bash
source /ws/install/setup.bash
exec "$@"
