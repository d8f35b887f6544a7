# PCCL reach stack on the official ROS 2 Jazzy image (Ubuntu 24.04, Python 3.12).
# NOT BUILT on the development machines (no Docker engine there); see docker/README.md.
#
#   docker build -f docker/Dockerfile -t pccl-reach .
#   docker run --rm -it pccl-reach                       # trains on the sim (ros transport)
#   docker compose -f docker/compose.yaml up sim         # the same, with a runs/ volume
FROM ros:jazzy-ros-base

ARG DEBIAN_FRONTEND=noninteractive
# PyTorch's CPU wheel index keeps the image ~2 GB smaller than the default CUDA wheel;
# pass it with --build-arg TORCH_INDEX_URL=<the PyTorch CPU wheel index>.
ARG TORCH_INDEX_URL=""

RUN apt-get update && apt-get install -y --no-install-recommends \
        python3-pip python3-colcon-common-extensions python3-yaml python3-tqdm \
        python3-matplotlib libegl1 libegl-mesa0 \
        ros-jazzy-pinocchio ros-jazzy-diagnostic-msgs ros-jazzy-trajectory-msgs \
        ros-jazzy-std-srvs ros-jazzy-launch-ros \
    && rm -rf /var/lib/apt/lists/*

# Ubuntu 24.04 marks the system Python as externally managed; in a single-purpose image
# installing next to the ROS packages is what ros2 run's interpreter (/usr/bin/python3) sees.
ENV PIP_BREAK_SYSTEM_PACKAGES=1 PIP_NO_CACHE_DIR=1
RUN if [ -n "$TORCH_INDEX_URL" ]; then \
        pip3 install --index-url "$TORCH_INDEX_URL" torch==2.13.0; \
    else \
        pip3 install torch==2.13.0; \
    fi \
    && pip3 install "mujoco==4.0.1" "gymnasium>=1.0" "tensorboard>=2.16" "viser==1.1.1" \
        "rosbags==0.11.9" "threadpoolctl>=3.5"

WORKDIR /ws
COPY src/ /ws/src/
RUN . /opt/ros/jazzy/setup.sh && colcon build --event-handlers console_direct-

# Discovery stays on this host unless the compose file (real arm) opens it.
ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
COPY docker/entrypoint.sh /entrypoint.sh
ENTRYPOINT ["/entrypoint.sh"]
CMD ["ros2", "run", "pccl_agent", "train", "--run-dir", "/runs/train"]
