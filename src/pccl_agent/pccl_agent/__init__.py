"""The learning side of PCCL: the reach task, DDPG/TD3/SAC, replay, the trainer and its CLIs.

Sub-packages, lowest first (a package imports only those above it in this list):
``task`` (goals, observation, reward, success), ``algos`` (one algorithm a file),
``replay`` (buffer and hindsight relabelling), ``transports`` (the ``Arm`` in process and over
ROS), ``training`` (the PCCL loop, checkpoints, run folders), ``serving`` (reaching goals with a
trained policy), ``envs`` (Gymnasium wrapper), ``apps`` (train, evaluate, serve, render CLIs).
``research`` (experiment grids, records, report) sits on top; no runtime module imports it.
See docs/architecture.md.
"""
