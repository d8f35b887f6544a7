"""One training run wired to its transport, logging and progress display."""

from __future__ import annotations

import logging
import sys
import time
from pathlib import Path
from types import TracebackType
from typing import TYPE_CHECKING, Any

from pccl_agent.config import ExperimentConfig
from pccl_agent.replay.buffer import ReplayBuffer
from pccl_agent.training.machine import source_commit
from pccl_agent.training.trainer import REPLAY_DIR, ScheduleEpsilon, Trainer, seeds_for
from pccl_agent.transports.inprocess import (
    inprocess_sim_config,
    make_inprocess_arm,
    make_inprocess_arm_batch,
)

if TYPE_CHECKING:
    from pccl_agent.transports.inprocess import SimConfig

logger = logging.getLogger(__name__)

LADDER = (0.01, 0.02, 0.05, 0.10)
"""The precision ladder each evaluation line reports (``apps.evaluate.DEFAULT_LADDER``, which
this layer cannot import; a test keeps the two equal). Measured: one 100-goal evaluation of
the in-process kinematic arm costs about as much as one training epoch (0.83-0.91 s for an
untrained policy, every episode its full 100 steps), so the three rungs besides e_m add ~3 %
to a run that evaluates every 100 epochs. Run only against simulators this process started
(``ladder_evaluations``): on an attached arm, a real one perhaps, each rung would be 100 more
reaches."""


def sim_config_for(config: ExperimentConfig) -> SimConfig:
    """The simulator both transports run for this config (same mode, same seed)."""
    train = config.train
    return inprocess_sim_config(train.arm_mode, seeds_for(train.seed)["sim"],
                                position_noise_std=train.position_noise_std,
                                actuation_delay_s=train.actuation_delay_s)


class TrainingSession:
    """Builds arm + epsilon source for the configured transport and runs the trainer."""

    def __init__(self, config: ExperimentConfig, run_dir: Path, resume: bool = False,
                 ros_args: list[str] | None = None, recipe: str = "") -> None:
        self.ros_args = ros_args or []
        self.recipe = recipe  # for the start banner: the preset (or 'custom') it trains
        self.config = config
        self.run_dir = Path(run_dir)
        self.resume = resume
        self._graph = None
        self._ros = None
        self._writer = None
        self._bar = None
        self._rollout_cpus: set[int] | None = None
        self._started = 0.0  # perf_counter when this process's first epoch began
        self._first_epoch = 0  # the epoch it began at (a resume starts later)

    def __enter__(self) -> TrainingSession:
        cfg = self.config
        arm_batch = None
        if cfg.train.transport == "inproc":
            arm = make_inprocess_arm(sim_config_for(cfg))
            if cfg.train.num_arms > 1:
                arm_batch = make_inprocess_arm_batch(sim_config_for(cfg), cfg.train.num_arms)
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
                               rollout_cpus=self._rollout_cpus, arm_batch=arm_batch)
        if self.resume:
            self.trainer.restore(origin=source_commit())
            last = self.trainer.resumes[-1]
            logger.info("resumed %s at epoch %d, %s", self.run_dir, self.trainer.epoch,
                        f"replay restored: {last['transitions_restored']} transitions"
                        if last["replay_restored"] else "replay NOT restored: the buffer "
                        "starts empty (not the run an unbroken one would be)")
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

    def banner(self) -> list[str]:
        """What a user needs before a long run: where it writes, what it trains, how long
        it should take and how to watch it."""
        cfg = self.config
        t = cfg.train
        start = self.trainer.epoch
        lines = [f"train: run folder {self.run_dir}",
                 f"train: recipe {self.recipe or '(not named)'}; reward {cfg.task.reward}, "
                 f"curriculum {cfg.curriculum.kind} to e_m {cfg.final_precision:g} m / rad, "
                 f"transport {t.transport}, arm {t.arm_mode}, seed {t.seed}",
                 f"train: epochs {start}..{t.epochs} of {t.epochs} ({t.episodes_per_epoch} "
                 f"episodes and {cfg.ddpg.updates_per_epoch} updates each); evaluation every "
                 f"{t.eval_every} epochs on {t.eval_goals} fixed goals at e_m; ETA after the "
                 "first epoch"]
        if t.persist_replay:
            per = ReplayBuffer.nbytes_for(1, self.trainer.buffer.fields)
            most = min(t.buffer_size, t.epochs * t.episodes_per_epoch * cfg.task.max_steps)
            lines.append(f"train: replay saved with each checkpoint in "
                         f"{self.run_dir / REPLAY_DIR}: {per} B a transition, at most "
                         f"{per * most / 1e6:,.{0 if per * most >= 1e7 else 1}f} MB for this run "
                         f"({most:,} transitions)")
        else:
            lines.append("train: replay NOT saved (train.persist_replay=false): a --resume "
                         "continues from an empty replay buffer")
        if t.tensorboard:
            lines.append(f"train: watch it with: tensorboard --logdir {self.run_dir / 'tb'}")
        return lines

    def _say(self, line: str) -> None:
        """One line to stderr, above the progress bar when there is one."""
        if self._bar is not None:
            self._bar.write(line, file=sys.stderr)
        else:
            print(line, file=sys.stderr, flush=True)

    def run(self) -> dict[str, Any]:
        cfg = self.config.train
        for line in self.banner():
            self._say(line)
        self._started, self._first_epoch = time.perf_counter(), self.trainer.epoch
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
        self._report(row)
        if self._bar is not None:
            last = self.trainer.last_eval
            self._bar.set_postfix(eps=f"{row['epsilon']:.4f}", succ=f"{row['train_success']:.2f}",
                                  eval="-" if last is None else f"{last:.2f}")
            self._bar.update(1)

    def _report(self, row: dict) -> None:
        """The ETA once the first epoch is measured, and one line per evaluation."""
        t = self.config.train
        done = int(row["epoch"]) + 1
        ran = done - self._first_epoch
        per_epoch = (time.perf_counter() - self._started) / max(ran, 1)
        eta = f"ETA {_duration(per_epoch * (t.epochs - done))}"
        if ran == 1 and done < t.epochs:
            self._say(f"train: epoch {done} took {per_epoch:.2f} s: {eta} for the "
                      f"{t.epochs - done} left (estimate from one epoch; evaluations every "
                      f"{t.eval_every} epochs come on top)")
        if row["eval_success"] != "":
            em = self.config.final_precision
            if self.ladder_evaluations:
                rates = {eps: float(row["eval_success"]) if abs(eps - em) < 1e-12 else
                         self.trainer.evaluate(eps)["success"] for eps in LADDER}
                ladder = "ladder " + " ".join(f"{eps:g}: {r:.2f}" for eps, r in rates.items())
                if self._writer is not None:
                    for eps, rate in rates.items():
                        self._writer.add_scalar(f"eval/success_at_{eps:g}", rate, done - 1)
            elif not self.config.train.progress:
                ladder = "ladder: at the end (evaluate)"
            else:
                ladder = "ladder: not on an attached arm (evaluate after training)"
            self._say(f"train: epoch {done}/{t.epochs} eps {row['epsilon']:.4f}: success at "
                      f"e_m {em:g} {row['eval_success']:.2f} (median error "
                      f"{100 * row['eval_pos_err']:.2f} cm, {row['eval_orient_err']:.3f} rad); "
                      f"{ladder}; {eta} (measured)")

    @property
    def ladder_evaluations(self) -> bool:
        """Whether each evaluation also runs the ladder's other rungs: only for a person
        watching (``train.progress``; the experiment runner turns it off and evaluates the
        ladder once, at the end, where its evaluations every epochs/30 would otherwise
        cost three more each) and only against a simulator this process runs or started."""
        cfg = self.config.train
        return cfg.progress and (cfg.transport == "inproc" or self._graph is not None)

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


def _duration(seconds: float) -> str:
    """``1 h 05 min`` / ``12 min`` / ``40 s``: an ETA a person reads at a glance."""
    seconds = max(0.0, seconds)
    if seconds >= 3600:
        return f"{int(seconds // 3600)} h {int(seconds % 3600 // 60):02d} min"
    if seconds >= 60:
        return f"{round(seconds / 60)} min"
    return f"{round(seconds)} s"
