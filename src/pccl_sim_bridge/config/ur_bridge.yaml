# ur_bridge_node parameters: the defaults of UrBridgeConfig (pccl_sim_bridge/ur_bridge_core.py),
# one per field; `python -m pccl_sim_bridge.ur_bridge_node --help` describes each.
# tests/unit/test_ur_bridge_core.py keeps this file and the dataclass in step. Use it with:
#   ros2 run pccl_sim_bridge ur_bridge_node --ros-args -r __ns:=/pccl_arm \
#       --params-file config/ur_bridge.yaml
# The bridge must run in a namespace (or with joint_states remapped): the driver owns
# /joint_states. "/**" matches the node in any namespace.
/**:
  ros__parameters:
    # --- the Universal_Robots_ROS2_Driver's interface
    driver_namespace: /
    driver_joint_states_topic: joint_states
    joint_prefix: ""                   # the driver's tf_prefix, e.g. "ur_"
    command_interface: trajectory      # trajectory | forward_position
    trajectory_controller: scaled_joint_trajectory_controller
    controller_applies_speed_scaling: true   # false for a plain joint_trajectory_controller
    forward_controller: forward_position_controller
    status_controller: io_and_status_controller
    speed_scaling_topic: speed_scaling_state_broadcaster/speed_scaling   # Float64, 0-100 %
    # --- safety (tighter than the robot's limits; rad, JOINT_NAMES order)
    joint_lower: [-3.141592653589793, -3.141592653589793, -2.827433388230814, -6.083185307179586, -3.141592653589793, -3.141592653589793]
    joint_upper: [3.141592653589793, 0.0, 2.827433388230814, 6.083185307179586, 3.141592653589793, 3.141592653589793]
    joint_limit_policy: clamp          # clamp (as the sim) | refuse
    workspace_min: [-0.95, -0.95, 0.05]   # m, tool0 box in base_link: set it to the cell
    workspace_max: [0.95, 0.95, 1.2]
    table_height: 0.0                  # m in base_link
    min_clearance: 0.05                # m, forearm, wrists and tool0 above the table
    path_check_step: 0.05              # rad between checked poses along a move
    max_step: 0.5235987755982988       # rad per step (pi/6), bigger increments are clamped
    max_joint_speed: 0.5               # rad/s peak at 100 % speed scaling (UR5e max: pi)
    max_joint_acceleration: 2.0        # rad/s^2 peak at 100 % speed scaling
    min_move_duration: 0.1             # s
    watchdog_timeout_s: 5.0            # s without a command while moving -> stop
    stop_duration_s: 0.2               # s, time_from_start of the hold point of a stop
    dry_run: false                     # log trajectories, send nothing, answer the measured state
    # --- lockstep
    initial_pose: [-1.5707963267948966, -1.5707963267948966, 0.0, 1.5707963267948966, 1.5707963267948966, -1.5707963267948966]
    goal_tolerance: 0.002              # rad, arrival
    settle_velocity_tol: 0.02          # rad/s, arrival (when the driver reports velocities)
    settle_timeout_s: 1.0              # s of robot time past a move's duration -> stop, warn
    reset_timeout_s: 60.0              # s
    state_timeout_s: 0.5               # s, older driver joint_states -> commands refused
    speed_scaling_timeout_s: 1.0       # s, older speed scaling -> commands refused (0 = off)
    min_speed_scaling: 1.0             # %, below it commands are refused
    startup_timeout_s: 10.0            # s to see the driver's joint_states and controller
    control_rate_hz: 100.0
    idle_publish_hz: 10.0              # state rate while no command arrives (0 = off)
