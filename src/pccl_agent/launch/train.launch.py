"""Train on one machine: arm node + curriculum node + agent, in one namespace.

    ros2 launch pccl_agent train.launch.py                 # MuJoCo sim arm (default)
    ros2 launch pccl_agent train.launch.py arm:=ur         # a real UR5e via ur_bridge_node
    ros2 launch pccl_agent train.launch.py namespace:=/arm2 config:=/path/train.yaml

With arm:=ur, start the Universal Robots driver first (ur_robot_driver ur_control.launch.py);
the bridge's contract topics live under the namespace so they never collide with the
driver's /joint_states.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import LaunchConfigurationEquals
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    namespace = LaunchConfiguration("namespace")
    arm_mode = LaunchConfiguration("arm_mode")
    config = LaunchConfiguration("config")
    sim_params = PathJoinSubstitution([FindPackageShare("pccl_sim_bridge"), "config",
                                       "sim_node.yaml"])
    ur_params = PathJoinSubstitution([FindPackageShare("pccl_sim_bridge"), "config",
                                      "ur_bridge.yaml"])
    curriculum_params = PathJoinSubstitution([FindPackageShare("pccl_curriculum"), "config",
                                              "curriculum.yaml"])
    return LaunchDescription([
        DeclareLaunchArgument("arm", default_value="sim", choices=["sim", "ur"],
                              description="sim: MuJoCo sim_node; ur: ur_bridge_node"),
        DeclareLaunchArgument("namespace", default_value="/pccl_arm",
                              description="namespace of the contract topics (one per arm)"),
        DeclareLaunchArgument("arm_mode", default_value="kinematic",
                              description="sim_node mode: kinematic | dynamic"),
        DeclareLaunchArgument(
            "config", description="train config YAML (sections train/task/ddpg/...)",
            default_value=PathJoinSubstitution([FindPackageShare("pccl_agent"), "config",
                                                "train.yaml"])),
        Node(package="pccl_sim_bridge", executable="sim_node", namespace=namespace,
             parameters=[sim_params, {"mode": arm_mode}], output="screen",
             condition=LaunchConfigurationEquals("arm", "sim")),
        Node(package="pccl_sim_bridge", executable="ur_bridge_node", namespace=namespace,
             parameters=[ur_params], output="screen",
             condition=LaunchConfigurationEquals("arm", "ur")),
        Node(package="pccl_curriculum", executable="curriculum_node", namespace=namespace,
             parameters=[curriculum_params], output="screen"),
        # The agent reads its own YAML (--config); --attach: the nodes above are the graph.
        # The curriculum node's schedule comes from its params file: keep the two in step.
        Node(package="pccl_agent", executable="train", namespace=namespace, output="screen",
             arguments=["--preset", "paper", "--attach", "--config", config,
                        "--arm-mode", arm_mode]),  # train.yaml holds the paper's recipe
    ])
