"""Where a training run's time goes: the arm's step and reset, the agent's own work between
two steps, and per epoch the updates, the epsilon handshake, evaluation and checkpoints,
timed call by call inside a real ``pccl_agent.apps.train`` run.

The lockstep bench (bench_ros_lockstep.py) times stepping alone; inside training the same
step cost more (docs/benchmarks.md, the protocol section), so this wraps the arm of the
transports (``RosArm``, ``InProcessArm``) and runs ``train`` with the given
arguments unchanged. At exit it prints, per kind of call: count, mean, median, p90, p99,
max (us) and the total seconds. "between" is from the end of one step to the start of the
next within an episode: policy, task, replay bookkeeping; "epoch" is the whole of
``Trainer.train_epoch``, so what the rows above it do not cover is the rest of an epoch
(episode bookkeeping, replay inserts, metrics).

    ROS_DOMAIN_ID=8 ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST .venv/bin/python \\
        benchmarks/profile_steps.py --transport ros --epochs 150 --run-dir /tmp/prof-ros
    .venv/bin/python benchmarks/profile_steps.py --transport inproc --epochs 150 \\
        --run-dir /tmp/prof-inproc
"""

from __future__ import annotations

import atexit
import sys
import time

import numpy as np


class CallTimer:
    """Wraps ``step`` and ``reset`` of an arm class and keeps every duration."""

    def __init__(self) -> None:
        self.seconds: dict[str, list[float]] = {
            "step": [], "reset": [], "between": [], "updates": [], "epsilon": [],
            "evaluate": [], "checkpoint": [], "epoch": []}
        self._last_step_end: float | None = None

    def wrap(self, arm_class: type) -> None:
        step, reset = arm_class.step, arm_class.reset
        timer = self

        def timed_step(arm, increment):
            start = time.perf_counter()
            if timer._last_step_end is not None:
                timer.seconds["between"].append(start - timer._last_step_end)
            state = step(arm, increment)
            timer._last_step_end = time.perf_counter()
            timer.seconds["step"].append(timer._last_step_end - start)
            return state

        def timed_reset(arm):
            start = time.perf_counter()
            state = reset(arm)
            timer.seconds["reset"].append(time.perf_counter() - start)
            timer._last_step_end = None  # the next step starts an episode: no "between"
            return state

        arm_class.step, arm_class.reset = timed_step, timed_reset

    def wrap_call(self, owner: type, method: str, name: str) -> None:
        """Time every call of ``owner.method`` under ``name``."""
        original = getattr(owner, method)
        seconds = self.seconds[name]

        def timed(*args, **kwargs):
            start = time.perf_counter()
            try:
                return original(*args, **kwargs)
            finally:
                seconds.append(time.perf_counter() - start)

        setattr(owner, method, timed)

    def report(self) -> None:
        print("\n| call | n | mean us | median us | p90 us | p99 us | max us | total s |",
              file=sys.stderr)
        print("|---|---:|---:|---:|---:|---:|---:|---:|", file=sys.stderr)
        for name, values in self.seconds.items():
            if not values:
                continue
            us = np.asarray(values) * 1e6
            print(f"| {name} | {us.size:,} | {us.mean():.1f} | {np.median(us):.1f} | "
                  f"{np.percentile(us, 90):.1f} | {np.percentile(us, 99):.1f} | "
                  f"{us.max():.0f} | {us.sum() / 1e6:.2f} |", file=sys.stderr)


def main(argv: list[str]) -> int:
    if "-h" in argv or "--help" in argv:
        print(__doc__)
        print("Every argument goes to pccl_agent.apps.train unchanged; its options follow.\n")
    from pccl_agent.algos import ddpg, sac, td3
    from pccl_agent.training.trainer import ScheduleEpsilon, Trainer
    from pccl_agent.transports.ros import RosArm, RosEpsilonSource
    from pccl_sim_bridge.inproc_arm import InProcessArm

    timer = CallTimer()
    for arm_class in (RosArm, InProcessArm):  # only the transport's own arm is ever called
        timer.wrap(arm_class)
    for source in (RosEpsilonSource, ScheduleEpsilon):
        timer.wrap_call(source, "epsilon_for", "epsilon")
    for agent_class in (ddpg.DDPG, td3.TD3, sac.SAC):
        if "train" in vars(agent_class):  # wrap each class's own method once
            timer.wrap_call(agent_class, "train", "updates")
    timer.wrap_call(Trainer, "evaluate", "evaluate")
    timer.wrap_call(Trainer, "save", "checkpoint")
    timer.wrap_call(Trainer, "train_epoch", "epoch")
    atexit.register(timer.report)
    from pccl_agent.apps.train import main as train_main

    return train_main(argv)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
