"""One training run wired to its transport, logging and progress display."""

from __future__ import annotations

import logging
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

from pccl_agent.config import ExperimentConfig
from pccl_agent.training.machine import source_commit
from pccl_agent.training.trainer import ScheduleEpsilon, Trainer, seeds_for
from pccl_agent.transports.inprocess import inprocess_sim_config, make_inprocess_arm

if TYPE_CHECKING:
    from pccl_agent.transports.inprocess import SimConfig

logger = logging.getLogger(__name__)


def sim_config_for(config: ExperimentConfig) -> SimConfig:
    """The simulator both transports run for this config (same mode, same seed)."""
    return inprocess_sim_config(config.train.arm_mode, seeds_for(config.train.seed)["sim"])


class TrainingSession:
    """Builds arm + epsilon source for the configured transport and runs the trainer."""

    def __init__(self, config: ExperimentConfig, run_dir: Path, resume: bool = False,
                 ros_args: list[str] | None = None) -> None:
        self.ros_args = ros_args or []
        self.config = config
        self.run_dir = Path(run_dir)
        self.resume = resume
        self._graph = None
        self._ros = None
        self._writer = None
        self._bar = None
        self._rollout_cpus: set[int] | None = None

    def __enter__(self) -> TrainingSession:
        cfg = self.config
        if cfg.train.transport == "inproc":
            arm = make_inprocess_arm(sim_config_for(cfg))
            epsilon_source = ScheduleEpsilon(cfg.curriculum)
        else:
            from pccl_agent.transports.affinity import lockstep_cpus
            from pccl_agent.transports.graph import NodeGraph
            from pccl_agent.transports.ros import AgentRosInterface

            cpus = lockstep_cpus() if cfg.train.pin_cpus else None
            if cfg.train.pin_cpus:
                logger.info("pin_cpus: %s", "impossible here (needs Linux and two CPUs)"
                            if cpus is None else f"agent rollouts on CPU {cpus[0]}, "
                                                 f"nodes on CPU {cpus[1]}")
            if cpus is not None:
                self._rollout_cpus = cpus[0]
            if cfg.train.spawn_nodes:
                self._graph = NodeGraph(cfg, self.run_dir, seeds_for(cfg.train.seed)["sim"],
                                        max_restarts=cfg.train.max_node_restarts,
                                        cpus=None if cpus is None else cpus[1])
                self._graph.start()
            self._ros = AgentRosInterface(cfg.train.namespace, cfg.train.arm_timeout_s,
                                          cfg.train.curriculum_timeout_s,
                                          ros_args=self.ros_args,
                                          recovery_timeout_s=cfg.train.arm_recovery_timeout_s,
                                          busy_poll_s=cfg.train.lockstep_busy_poll_s)
            arm, epsilon_source = self._ros.arm, self._ros.epsilon_source
            if self._graph is not None:  # a crashed child is restarted while we wait for it
                arm.before_retry = self._graph.restart_dead
                epsilon_source.before_retry = self._graph.restart_dead
        self.trainer = Trainer(cfg, arm, epsilon_source, self.run_dir,
                               rollout_cpus=self._rollout_cpus)
        if self.resume:
            self.trainer.restore(origin=source_commit())
            logger.info("resumed %s at epoch %d", self.run_dir, self.trainer.epoch)
        else:
            self.trainer.save()  # resumable even if the graph never answers
        if self._ros is not None:
            try:
                self._ros.wait_for_graph(cfg.train.discovery_timeout_s)
            except Exception:
                if self._graph is not None:
                    self._graph.check_alive()  # a crashed node explains the silence best
                raise
        return self

    def run(self) -> dict[str, Any]:
        cfg = self.config.train
        if cfg.tensorboard:
            from torch.utils.tensorboard import SummaryWriter

            self._writer = SummaryWriter(str(self.run_dir / "tb"))
        if cfg.progress:
            from tqdm import tqdm

            self._bar = tqdm(total=cfg.epochs, initial=self.trainer.epoch, unit="epoch",
                             dynamic_ncols=True)
        result = self.trainer.run(self._on_epoch)
        result["epochs"] = self.trainer.epoch
        result["run_dir"] = str(self.run_dir)
        return result

    def _on_epoch(self, row: dict) -> None:
        if self._graph is not None:
            self._graph.restart_dead()
        epoch = int(row["epoch"])
        if self._writer is not None:
            w = self._writer
            w.add_scalar("charts/train_success", row["train_success"], epoch)
            w.add_scalar("charts/epsilon", row["epsilon"], epoch)
            w.add_scalar("charts/env_steps", row["env_steps"], epoch)
            w.add_scalar("charts/wall_s", row["wall_s"], epoch)
            for key in ("critic_loss", "actor_loss", "q_mean"):
                w.add_scalar(f"losses/{key}", row[key], epoch)
            if row["eval_success"] != "":
                w.add_scalar("eval/success", row["eval_success"], epoch)
                w.add_scalar("eval/median_pos_err", row["eval_pos_err"], epoch)
                w.add_scalar("eval/median_orient_err", row["eval_orient_err"], epoch)
        if self._bar is not None:
            last = self.trainer.last_eval
            self._bar.set_postfix(eps=f"{row['epsilon']:.4f}", succ=f"{row['train_success']:.2f}",
                                  eval="-" if last is None else f"{last:.2f}")
            self._bar.update(1)

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        if self._bar is not None:
            self._bar.close()
        if self._writer is not None:
            self._writer.close()
        if self._ros is not None:
            self._ros.close()
        if self._graph is not None:
            self._graph.stop()
