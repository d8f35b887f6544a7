"""Starts the training graph's other nodes as child processes and always ends them.

``ros2 run pccl_agent train`` and ``python -m pccl_agent.apps.train`` both use this (a venv has
no ``launch``); on a ROS install ``train.launch.py`` starts the same nodes instead.
"""

from __future__ import annotations

import dataclasses
import logging
import os
import signal
import subprocess
import sys
from pathlib import Path

from pccl_agent.config import ExperimentConfig
from pccl_agent.transports.affinity import thread_affinity

logger = logging.getLogger(__name__)


def _param(name: str, value: object) -> list[str]:
    if isinstance(value, bool):
        text = "true" if value else "false"
    elif isinstance(value, (list, tuple)):
        text = "[" + ",".join(repr(float(v)) for v in value) + "]"
    else:
        text = str(value)
    return ["-p", f"{name}:={text}"]


def sim_node_args(config: ExperimentConfig, sim_seed: int,
                  idle_publish_hz: float = 0.0) -> list[str]:
    """ROS arguments that make sim_node simulate what the inproc transport would.

    Training keeps idle publishing off (every state is an answer); ``serve`` turns it on,
    so viewers see the arm between goals as they would a real arm's driver."""
    args = ["--ros-args"]
    args += _param("mode", config.train.arm_mode)
    args += _param("seed", sim_seed)
    args += _param("idle_publish_hz", float(idle_publish_hz))
    train = config.train
    if train.position_noise_std or train.actuation_delay_s:  # the stand-in's imperfections
        from pccl_agent.transports.inprocess import inprocess_sim_config

        sim = inprocess_sim_config(train.arm_mode, sim_seed, train.position_noise_std,
                                   train.actuation_delay_s)
        args += _param("position_noise_std", float(sim.position_noise_std))
        args += _param("actuation_delay_s", float(sim.actuation_delay_s))
        args += _param("control_period", float(sim.control_period))
    if config.train.namespace:
        args += ["-r", f"__ns:={config.train.namespace}"]
    return args


def curriculum_node_args(config: ExperimentConfig) -> list[str]:
    """ROS arguments carrying the run's schedule to curriculum_node."""
    args = ["--ros-args"]
    c = config.curriculum
    for field in dataclasses.fields(c):  # every ScheduleConfig field, so none is forgotten
        args += _param(field.name, getattr(c, field.name))
    if config.train.namespace:
        args += ["-r", f"__ns:={config.train.namespace}"]
    return args


NodeSpec = tuple[str, str, list[str]]
"""(name, module, arguments) of one child node; its log is ``<run_dir>/<name>.log``."""


class NodeGraph:
    """The sim and curriculum nodes of one run, with their logs in the run folder.

    ``specs`` replaces the training graph with other nodes (``serve`` starts only sim_node).
    """

    def __init__(self, config: ExperimentConfig, run_dir: Path, sim_seed: int,
                 max_restarts: int = 0, specs: list[NodeSpec] | None = None,
                 cpus: set[int] | None = None) -> None:
        self.procs: list[tuple[str, subprocess.Popen]] = []
        self.run_dir = run_dir
        self.max_restarts = max_restarts
        self.cpus = cpus  # where the children run (train.pin_cpus); None = anywhere
        self.restarts = 0
        self._specs = specs if specs is not None else [
            ("sim_node", "pccl_sim_bridge.sim_node", sim_node_args(config, sim_seed)),
            ("curriculum_node", "pccl_curriculum.curriculum_node",
             curriculum_node_args(config)),
        ]

    def start(self) -> None:
        self.procs = [(name, self._spawn(name, module, args))
                      for name, module, args in self._specs]

    def _spawn(self, name: str, module: str, args: list[str]) -> subprocess.Popen:
        # A child inherits the affinity of the thread that starts it, DDS threads included.
        with (self.run_dir / f"{name}.log").open("a") as log, thread_affinity(self.cpus):
            # sys.executable: the ROS wheels' bootstrap only sets up this interpreter.
            proc = subprocess.Popen([sys.executable, "-m", module, *args], stdout=log,
                                    stderr=subprocess.STDOUT, env=os.environ.copy())
        logger.info("started %s (pid %d), log %s", name, proc.pid, log.name)
        return proc

    def restart_dead(self) -> None:
        """Restart any child that exited; past ``max_restarts`` raise as check_alive does."""
        for i, (name, proc) in enumerate(self.procs):
            if proc.poll() is None:
                continue
            if self.restarts >= self.max_restarts:
                self.check_alive()
            self.restarts += 1
            logger.warning("%s exited with code %s; restart %d of %d", name, proc.returncode,
                           self.restarts, self.max_restarts)
            _, module, args = self._specs[i]
            self.procs[i] = (name, self._spawn(name, module, args))

    def check_alive(self) -> None:
        """Raise naming any node that exited, with the tail of its log."""
        for name, proc in self.procs:
            code = proc.poll()
            if code is not None:
                tail = (self.run_dir / f"{name}.log").read_text()[-2000:]
                raise RuntimeError(f"{name} exited with code {code}:\n{tail}")

    def stop(self, grace_s: float = 5.0) -> None:
        """SIGINT, then SIGTERM, then SIGKILL (rclpy can swallow signals: GOTCHAS)."""
        for _, proc in self.procs:
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        for sig in (signal.SIGTERM, signal.SIGKILL):
            for _, proc in self.procs:
                try:
                    proc.wait(timeout=grace_s)
                except subprocess.TimeoutExpired:
                    proc.send_signal(sig)
        for _, proc in self.procs:
            try:
                proc.wait(timeout=grace_s)
            except subprocess.TimeoutExpired:
                logger.error("pid %d survived SIGKILL", proc.pid)
