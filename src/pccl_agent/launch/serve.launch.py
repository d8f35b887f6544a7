"""Serve a trained policy: reach the poses external systems publish on pccl/goal.

    ros2 launch pccl_agent serve.launch.py checkpoint:=/path/run_dir           # sim arm
    ros2 launch pccl_agent serve.launch.py checkpoint:=/path/run_dir arm:=ur   # real UR5e

Goals: geometry_msgs/PoseStamped in base_link on <namespace>/pccl/goal; outcomes:
diagnostic_msgs/DiagnosticStatus on <namespace>/pccl/reach_result.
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
    sim_params = PathJoinSubstitution([FindPackageShare("pccl_sim_bridge"), "config",
                                       "sim_node.yaml"])
    ur_params = PathJoinSubstitution([FindPackageShare("pccl_sim_bridge"), "config",
                                      "ur_bridge.yaml"])
    return LaunchDescription([
        DeclareLaunchArgument("checkpoint", description="run folder or checkpoint.pt"),
        DeclareLaunchArgument("arm", default_value="sim", choices=["sim", "ur"],
                              description="sim: MuJoCo sim_node; ur: ur_bridge_node"),
        DeclareLaunchArgument("namespace", default_value="/pccl_arm",
                              description="namespace of the contract topics"),
        DeclareLaunchArgument("arm_mode", default_value="dynamic",
                              description="sim_node mode: kinematic | dynamic"),
        DeclareLaunchArgument("goal_policy", default_value="queue",
                              choices=["queue", "preempt"],
                              description="what a goal arriving during a reach does"),
        Node(package="pccl_sim_bridge", executable="sim_node", namespace=namespace,
             parameters=[sim_params, {"mode": arm_mode}], output="screen",
             condition=LaunchConfigurationEquals("arm", "sim")),
        Node(package="pccl_sim_bridge", executable="ur_bridge_node", namespace=namespace,
             parameters=[ur_params], output="screen",
             condition=LaunchConfigurationEquals("arm", "ur")),
        Node(package="pccl_agent", executable="serve", namespace=namespace, output="screen",
             arguments=["--checkpoint", LaunchConfiguration("checkpoint"), "--arm", "attach",
                        "--goal-policy", LaunchConfiguration("goal_policy")]),
    ])
