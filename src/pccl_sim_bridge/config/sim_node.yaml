# sim_node parameters (one per SimConfig field; `ros2 run pccl_sim_bridge sim_node --help`).
/**:
  ros__parameters:
    mode: kinematic            # kinematic (ideal tracking) | dynamic (servos, gravity)
    control_period: 0.6        # s, most simulated time per step
    timestep: 0.004            # s, physics substep
    settle_position_tol: 0.001 # rad
    settle_velocity_tol: 0.02  # rad/s
    max_acceleration: 25.0     # rad/s^2, times each move with the velocity limit
    initial_pose: [-1.5707963267948966, -1.5707963267948966, 0.0, 1.5707963267948966, 1.5707963267948966, -1.5707963267948966]
    position_noise_std: 0.0    # rad, sensor noise on reported joints
    actuation_delay_s: 0.0     # s, dynamic mode: dead time before a command moves
    seed: 0
    idle_publish_hz: 10.0      # state rate while no command arrives (0 = off)
