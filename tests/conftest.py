"""Shared test fixtures: isolated ROS graphs and started-node bookkeeping.

Every ROS test gets its own ROS_DOMAIN_ID (so parallel or repeated runs never see each
other) and localhost-only discovery; subprocesses inherit both through the environment.
"""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import settings

# The Ray head fixture (``ray_head``) for the Ray tests: a plugin module, not a second
# conftest.py, which would shadow this one for ``from conftest import next_domain_id``.
pytest_plugins = ["ray_cluster"]

# Property tests draw the same examples on every run ("ci", the default), so a landing is
# never blocked by an input a previous run did not try; HYPOTHESIS_PROFILE=explore draws
# new ones (how the gamma = 0 gap of DDPGConfig.validate was found).
settings.register_profile("ci", derandomize=True)
settings.register_profile("explore", derandomize=False)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))

# A shell without job control starts background commands (`make test &` in a script, `nohup
# ... &`) with SIGINT ignored, and an ignored disposition survives exec into every process a
# test starts. Tests that interrupt a checkpoint write, or stop a node with SIGINT as a
# supervisor or Ctrl-C would, then measure nothing (measured: "DID NOT RAISE
# KeyboardInterrupt" under `(nohup bash -c './.ci/run' &)`). Python's own handler is what a
# terminal gives; its children get the default disposition back on exec.
if signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

# Offscreen rendering (the Fig. 1 render) without a display: MuJoCo picks its GL backend
# when it is first imported, so this has to happen before any test module imports it.
os.environ.setdefault("MUJOCO_GL", "egl")

DATA_DIR = Path(__file__).parent / "data"
_DOMAIN_BASE = 20 + (os.getpid() % 8) * 10  # 20..99: spreads concurrent pytest sessions
# Domains 0-19 and 100-101 are left to long runs and benchmarks (benchmarks/ default to
# 7 and 11): a test sharing a domain with a training run cross-talks with it (measured: a
# test's fake UR driver flooded a training agent's joint_states and cost it one episode).
_domains = itertools.count()


def next_domain_id() -> int:
    """A ROS domain id unused by earlier tests of this session (valid range 0..101)."""
    return _DOMAIN_BASE + next(_domains) % 10


@pytest.fixture
def ros_domain(monkeypatch: pytest.MonkeyPatch) -> int:
    """Give the test (and the processes it starts) a fresh, isolated ROS 2 domain."""
    domain = next_domain_id()
    monkeypatch.setenv("ROS_DOMAIN_ID", str(domain))
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    monkeypatch.delenv("ROS_LOCALHOST_ONLY", raising=False)
    return domain


class NodeProcesses:
    """Starts node subprocesses with this interpreter and always ends them."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen] = []

    def start(self, module: str, *args: str, env: dict[str, str] | None = None
              ) -> subprocess.Popen:
        """Run ``python -m module args`` (sys.executable: see GOTCHAS on the ROS wheels)."""
        proc = subprocess.Popen(
            [sys.executable, "-m", module, *args],
            env={**os.environ, **(env or {})},
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.procs.append(proc)
        return proc

    def stop(self, proc: subprocess.Popen, grace_s: float = 5.0) -> tuple[str, str]:
        """SIGINT, then terminate, then kill; returns (stdout, stderr)."""
        if proc.poll() is None:
            proc.send_signal(signal.SIGINT)
            try:
                return proc.communicate(timeout=grace_s)
            except subprocess.TimeoutExpired:
                proc.terminate()
                try:
                    return proc.communicate(timeout=grace_s)
                except subprocess.TimeoutExpired:
                    proc.kill()
        return proc.communicate(timeout=grace_s)

    def stop_all(self) -> None:
        for proc in self.procs:
            if proc.poll() is None:
                try:
                    self.stop(proc, grace_s=3.0)
                except Exception:
                    proc.kill()


@pytest.fixture
def node_processes() -> Iterator[NodeProcesses]:
    """Start nodes with ``node_processes.start(module, *args)``; all are ended afterwards."""
    procs = NodeProcesses()
    try:
        yield procs
    finally:
        procs.stop_all()


@pytest.fixture
def small_trainer():
    """``small_trainer(run_dir, **train_fields)``: a Trainer on the in-process kinematic arm
    with a tiny budget (2 epochs, 2 updates each, 2 evaluation goals), ``train_fields`` set
    on its TrainConfig (over those defaults)."""
    from pccl_agent.config import ExperimentConfig, TrainConfig
    from pccl_agent.training.session import sim_config_for
    from pccl_agent.training.trainer import ScheduleEpsilon, Trainer
    from pccl_sim_bridge.inproc_arm import InProcessArm

    def build(run_dir: Path, **train_fields) -> Trainer:
        cfg = ExperimentConfig()
        fields = {"epochs": 2, "eval_every": 2, "eval_goals": 2, "buffer_size": 5000,
                  "transport": "inproc", "run_dir": str(run_dir), "progress": False,
                  "tensorboard": False, **train_fields}
        cfg.train = TrainConfig(**fields)
        cfg.ddpg.updates_per_epoch = 2
        cfg.validate()
        return Trainer(cfg, InProcessArm(sim_config_for(cfg)),
                       ScheduleEpsilon(cfg.curriculum), run_dir)

    return build


@pytest.fixture
def ros_context(ros_domain: int) -> Iterator[object]:
    """An initialised rclpy Context of its own on the test's isolated domain, shut down after
    (nodes made on it are destroyed with it)."""
    import rclpy
    from rclpy.context import Context

    context = Context()
    rclpy.init(context=context)
    try:
        yield context
    finally:
        rclpy.try_shutdown(context=context)


@pytest.fixture(scope="session")
def untrained_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A run folder as training leaves it (``config.yaml`` + ``checkpoint.pt``, epoch 3,
    env_steps 42) holding an untrained agent with small (16, 16) networks: a real policy to
    load, act with and export, built in ~1 s instead of trained. Copy it before changing it."""
    import yaml

    from pccl_agent.algos.factory import make_agent
    from pccl_agent.config import ExperimentConfig
    from pccl_agent.task.reach import ReachTask
    from pccl_agent.training.checkpoint import save_checkpoint

    run = tmp_path_factory.mktemp("untrained") / "run"
    run.mkdir()
    cfg = ExperimentConfig()
    cfg.ddpg.hidden = (16, 16)
    cfg.validate()
    task = ReachTask(cfg.task)
    agent = make_agent(task.obs_dim, task.act_dim, cfg.ddpg, seed=5)
    (run / "config.yaml").write_text(yaml.safe_dump(cfg.to_dict()))
    save_checkpoint(run / "checkpoint.pt", {"epoch": 3, "env_steps": 42,
                                            "agent": agent.state_dict()})
    return run
