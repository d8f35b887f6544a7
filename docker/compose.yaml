# docker compose -f docker/compose.yaml up sim     train on the MuJoCo sim (paper defaults)
# docker compose -f docker/compose.yaml up real    serve a policy on a real UR5e (see README)
# Not run on the development machines (no Docker engine there).
services:
  sim:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    image: pccl-reach
    environment:
      ROS_DOMAIN_ID: "42"
      ROS_AUTOMATIC_DISCOVERY_RANGE: LOCALHOST
    volumes:
      - ../runs:/runs
    command: ["ros2", "run", "pccl_agent", "train", "--run-dir", "/runs/train"]

  real:
    image: pccl-reach
    # The UR driver (ur_robot_driver) runs on the host or another container on this
    # network; DDS discovery must reach it, so this service opens discovery to the subnet.
    network_mode: host
    environment:
      ROS_DOMAIN_ID: "${ROS_DOMAIN_ID:-0}"
      ROS_AUTOMATIC_DISCOVERY_RANGE: SUBNET
    volumes:
      - ../runs:/runs:ro
    command: ["ros2", "launch", "pccl_agent", "serve.launch.py", "arm:=ur",
              "checkpoint:=/runs/train"]
