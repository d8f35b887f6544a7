"""The PCCL training loop (the paper's Algorithm 1), ROS-free.

It talks to an ``Arm`` (in-process simulator or ROS topics) and an ``EpsilonSource``
(the schedule itself, or the curriculum node), so the ros and inproc transports run this
same code and, for one seed, give the same transitions and the same learning curve.
"""

from __future__ import annotations

import csv
import logging
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from pccl_agent.algos.factory import make_agent
from pccl_agent.config import ExperimentConfig
from pccl_agent.replay.buffer import ReplayBuffer, ReplayFolder
from pccl_agent.replay.her import relabel, relabel_epsilon
from pccl_agent.task.goals import Goal, GoalSampler
from pccl_agent.task.reach import ReachTask
from pccl_agent.training.batch_rollout import ArmBatch, run_episodes
from pccl_agent.training.checkpoint import (
    CheckpointError,
    interrupts_deferred,
    load_checkpoint,
    save_checkpoint,
)
from pccl_agent.training.recording import EpisodeRecorder
from pccl_agent.training.rollout import EpisodeResult, replay_fields, run_episode
from pccl_agent.transports.affinity import thread_affinity
from pccl_curriculum.schedules import epsilon_at
from pccl_msgs_py.arm import Arm, ArmTimeoutError
from pccl_sim_bridge.kinematics import UR5eKinematics

logger = logging.getLogger(__name__)

METRIC_COLUMNS = ("epoch", "epsilon", "train_success", "eval_success", "env_steps", "wall_s",
                  "episodes", "critic_loss", "actor_loss", "q_mean", "eval_pos_err",
                  "eval_orient_err")
MAX_EPISODE_RETRIES = 3
"""Consecutive silent-arm failures of one episode before the run stops (exit code 3)."""
REPLAY_DIR = "replay"
"""The run folder's replay segments (``ReplayFolder``), written with each checkpoint when
``train.persist_replay`` is on; ``replay.pt``, one file of the whole buffer, is the older
layout, still restored."""
EVAL_SEED_OFFSET = 1_000_003
"""Evaluation goals come from seed + this, so they never overlap the training goals' stream."""


class EpsilonSource(Protocol):
    """Where the precision of an epoch comes from."""

    def epsilon_for(self, epoch: int, successes: list[float]) -> float:
        """Epsilon to train epoch ``epoch`` with; ``successes`` are the training success
        rates of epochs 0..epoch-1 (an adaptive curriculum is a function of them)."""
        ...


@dataclass
class ScheduleEpsilon:
    """The in-process source: the same schedule function the curriculum node runs."""

    config: object

    def epsilon_for(self, epoch: int, successes: list[float]) -> float:
        return epsilon_at(self.config, epoch, successes)


def seeds_for(seed: int) -> dict[str, int]:
    """Independent child seeds of the master seed, one per random stream."""
    # Append only; "retry" and "first_branch" belong to retired options and keep their
    # place, so every other seed stays what it was.
    names = ("goals", "explore", "replay", "torch", "sim", "her",
             "epsilon_relabel", "start", "retry", "first_branch")
    children = np.random.SeedSequence(seed).spawn(len(names))
    return {n: int(c.generate_state(1)[0]) for n, c in zip(names, children, strict=True)}


class Trainer:
    """Runs epochs of rollouts and DDPG updates, evaluates, logs and checkpoints."""

    def __init__(self, config: ExperimentConfig, arm: Arm, epsilon_source: EpsilonSource,
                 run_dir: Path, on_epoch: Callable[[dict], None] | None = None,
                 rollout_cpus: set[int] | None = None,
                 arm_batch: ArmBatch | None = None) -> None:
        self.config = config.validate()
        self.arm_batch = arm_batch  # train.num_arms arms in process, stepped together
        self.rollout_cpus = rollout_cpus  # where episodes run (train.pin_cpus); None = anywhere
        self.arm = arm
        self.epsilon_source = epsilon_source
        self.run_dir = Path(run_dir)
        self.on_epoch = on_epoch
        seeds = seeds_for(config.train.seed)
        self.task = ReachTask(config.task)
        kinematics = UR5eKinematics()
        self.goal_sampler = GoalSampler(config.goals, kinematics, seed=seeds["goals"])
        eval_sampler = GoalSampler(config.goals, kinematics,
                                   seed=config.train.seed + EVAL_SEED_OFFSET)
        self.eval_goals: list[Goal] = [eval_sampler.sample()
                                       for _ in range(config.train.eval_goals)]
        self.explore_rng = np.random.default_rng(seeds["explore"])
        self.agent = make_agent(self.task.obs_dim, self.task.act_dim, config.ddpg,
                                seed=seeds["torch"])
        # t / T (step index, episode length) locate an episode's later poses for HER.
        fields = {**replay_fields(self.task), "t": (), "T": ()}
        self.buffer = ReplayBuffer(config.train.buffer_size, fields, seed=seeds["replay"])
        self.her_rng = np.random.default_rng(seeds["her"])
        self.epsilon_rng = np.random.default_rng(seeds["epsilon_relabel"])
        # Random start poses (train.random_start_fraction): drawn like goals, own stream.
        self.start_sampler = GoalSampler(config.goals, kinematics, seed=seeds["start"])
        self.epoch = 0  # next epoch to run
        self.env_steps = 0
        self.wall_s = 0.0
        self._clock_origin = time.perf_counter()
        self.last_eval: float | None = None
        self.train_successes: list[float] = []  # per epoch, for an adaptive curriculum
        self.arm_interruptions = 0  # episodes dropped because the arm went silent
        # One entry per resume (kept in the checkpoint): where the run continued, whether
        # its replay came back (else it went on from an empty buffer, not as an unbroken
        # run would have), and the code that continued it (``restore``'s ``origin``).
        self.resumes: list[dict[str, Any]] = []
        self.replay_files = ReplayFolder(self.run_dir / REPLAY_DIR)
        self.eval_recorder: EpisodeRecorder | None = None  # train --record-bag
        self._replay_saved_until = 0  # transitions already in replay_files' segments

    # -- rollouts ----------------------------------------------------------------------
    def run_episode(self, goal: Goal, epsilon: float, explore: bool,
                    collect: bool, start_joints: np.ndarray | None = None) -> EpisodeResult:
        """One episode from the initial pose (or ``start_joints``) towards ``goal`` at
        precision ``epsilon``.

        If the arm goes silent mid-episode, the episode is dropped (none of its transitions
        reach the replay buffer), the trainer waits up to ``arm_recovery_timeout_s`` for
        the arm to answer again, and runs the episode again from the start.
        """
        budget = self.config.train.arm_recovery_timeout_s
        for attempt in range(MAX_EPISODE_RETRIES + 1):
            try:
                true_pose = (self.arm.true_tool_pose7
                             if collect and self.config.train.reward_on_true_pose else None)
                return run_episode(self.task, self.agent, self.arm, goal, epsilon, explore,
                                   self.explore_rng, collect, start_joints, true_pose)
            except ArmTimeoutError as exc:
                if budget <= 0 or attempt == MAX_EPISODE_RETRIES:
                    raise
                logger.warning("%s; episode dropped, waiting up to %.0f s for the arm",
                               exc, budget)
                self.arm_interruptions += 1
                self.arm.wait_until_ready(budget)
        raise AssertionError("unreachable")

    def _training_episodes(self, epsilon: float) -> Iterator[EpisodeResult]:
        """This epoch's exploring episodes: one arm at a time, or the goals drawn in the
        same order and run ``num_arms`` at a time."""
        count = self.config.train.episodes_per_epoch
        if self.arm_batch is None:
            for _ in range(count):
                goal = self.goal_sampler.sample()
                yield self.run_episode(goal, epsilon, explore=True, collect=True,
                                       start_joints=self._start_joints())
            return
        goals = [self.goal_sampler.sample() for _ in range(count)]
        starts = [self._start_joints() for _ in goals]
        yield from self._batched_episodes(goals, epsilon, explore=True, collect=True,
                                          start_joints=starts)

    def _batched_episodes(self, goals: list[Goal], epsilon: float, explore: bool,
                          collect: bool, start_joints: list[np.ndarray | None] | None = None
                          ) -> list[EpisodeResult]:
        """``goals`` in chunks of ``num_arms`` on the arm batch (in-process: never silent),
        from ``start_joints`` where given (None entries: the initial pose)."""
        n = self.arm_batch.n
        starts = start_joints or [None] * len(goals)
        return [result for i in range(0, len(goals), n)
                for result in run_episodes(
                    self.task, self.agent, self.arm_batch, goals[i:i + n], epsilon, explore,
                    self.explore_rng, collect,
                    reward_on_true_pose=collect and self.config.train.reward_on_true_pose,
                    start_joints=starts[i:i + n])]

    def _start_joints(self) -> np.ndarray | None:
        """A random start pose for the next training episode, or None (the initial pose).
        Draws nothing at fraction 0, so the paper's runs keep their random streams."""
        fraction = self.config.train.random_start_fraction
        if fraction <= 0.0 or self.start_sampler.rng.random() >= fraction:
            return None
        return self.start_sampler.sample().joint_positions

    def evaluate(self, epsilon: float | None = None) -> dict[str, float]:
        """Greedy policy on the fixed evaluation goals at ``epsilon`` (default e_m)."""
        eps = self.config.final_precision if epsilon is None else epsilon
        rec = self.eval_recorder
        if rec is not None:
            return self._summary(self._recorded_evaluation(eps, rec))
        with thread_affinity(self.rollout_cpus):
            if self.arm_batch is None:
                results = [self.run_episode(g, eps, explore=False, collect=False)
                           for g in self.eval_goals]
            else:
                results = self._batched_episodes(self.eval_goals, eps, explore=False,
                                                 collect=False)
        return self._summary(results)

    def _recorded_evaluation(self, eps: float, rec: EpisodeRecorder) -> list[EpisodeResult]:
        """``evaluate``'s episodes, the same ones, on arms that record into ``rec`` (train
        --record-bag); each episode goes into the bag once it has ended."""
        max_steps = self.config.task.max_steps
        arm, batch = self.arm, self.arm_batch
        with thread_affinity(self.rollout_cpus):
            try:
                if batch is None:
                    self.arm = rec.wrap(arm)
                    results = []
                    for g in self.eval_goals:
                        results.append(self.run_episode(g, eps, explore=False, collect=False))
                        rec.write_all([g], eps, results[-1:], max_steps)
                    return results
                self.arm_batch = rec.wrap_batch(batch)
                results = self._batched_episodes(self.eval_goals, eps, explore=False,
                                                 collect=False)
                rec.write_all(self.eval_goals, eps, results, max_steps)
                return results
            finally:
                self.arm, self.arm_batch = arm, batch

    @staticmethod
    def _summary(results: list[EpisodeResult]) -> dict[str, float]:
        """Success rate and median final errors of evaluation episodes."""
        return {"success": float(np.mean([r.success for r in results])),
                "pos_err": float(np.median([r.final_pos_err for r in results])),
                "orient_err": float(np.median([r.final_orient_err for r in results]))}

    # -- the loop ----------------------------------------------------------------------
    def _sample(self, batch_size: int) -> dict[str, np.ndarray]:
        idx = self.buffer.sample_indices(batch_size)
        b = self.buffer.get(idx)
        if self.config.replay.her_strategy != "none":
            b = relabel(b, idx, self.buffer, self.task, self.config.replay, self.her_rng)
        if self.config.replay.epsilon_relabel != "none":
            b = relabel_epsilon(b, self.task, self.config.replay, self.epsilon_rng)
        eps = b["epsilon"]
        return {"obs": self.task.observation(b["state"], b["goal"], eps),
                "next_obs": self.task.observation(b["next_state"], b["goal"], eps),
                "action": b["action"], "reward": b["reward"], "done": b["done"]}

    def train_epoch(self, epoch: int) -> dict[str, float | int | str]:
        """Collect ``episodes_per_epoch`` episodes at this epoch's epsilon, then update."""
        epsilon = float(self.epsilon_source.epsilon_for(epoch, self.train_successes[:epoch]))
        cfg = self.config.train
        successes = 0
        with thread_affinity(self.rollout_cpus):  # the updates below use every CPU
            for result in self._training_episodes(epsilon):
                # The whole episode enters replay only once it is complete: an arm failure
                # mid-episode (an exception above) leaves no partial episode behind.
                steps = len(result.transitions["reward"])
                self.buffer.add_batch(**result.transitions, t=np.arange(steps),
                                      T=np.full(steps, steps))
                if self.config.ddpg.normalize_inputs:
                    t = result.transitions
                    self.agent.update_normalizer(
                        self.task.observation(t["state"], t["goal"], t["epsilon"]))
                successes += result.success
                self.env_steps += result.steps
        stats = self.agent.train(self._sample, self.config.ddpg.updates_per_epoch)
        eval_success: float | str = ""
        eval_pos = eval_orient = ""
        if (epoch + 1) % cfg.eval_every == 0 or epoch + 1 == cfg.epochs:
            ev = self.evaluate()
            eval_success, eval_pos, eval_orient = ev["success"], ev["pos_err"], ev["orient_err"]
            self.last_eval = ev["success"]
        self.wall_s = time.perf_counter() - self._clock_origin
        self.train_successes.append(successes / cfg.episodes_per_epoch)
        return {"epoch": epoch, "epsilon": epsilon,
                "train_success": successes / cfg.episodes_per_epoch,
                "eval_success": eval_success, "env_steps": self.env_steps,
                "wall_s": round(self.wall_s, 3), "episodes": cfg.episodes_per_epoch,
                "critic_loss": stats["critic_loss"], "actor_loss": stats["actor_loss"],
                "q_mean": stats["q_mean"], "eval_pos_err": eval_pos,
                "eval_orient_err": eval_orient}

    def run(self, logger_cb: Callable[[dict], None] | None = None) -> dict[str, Any]:
        """Train from ``self.epoch`` to the configured number of epochs."""
        cfg = self.config.train
        # wall_s counts everything since the run began (rollouts, updates, evaluations,
        # checkpoints), continued across resumes.
        self._clock_origin = time.perf_counter() - self.wall_s
        metrics_path = self.run_dir / "metrics.csv"
        new_file = not metrics_path.exists()
        with metrics_path.open("a", newline="") as fh:
            writer = csv.DictWriter(fh, fieldnames=METRIC_COLUMNS)
            if new_file:
                writer.writeheader()
            while self.epoch < cfg.epochs:
                row = self.train_epoch(self.epoch)
                writer.writerow(row)
                fh.flush()
                self.epoch += 1
                if self.epoch % cfg.checkpoint_every == 0 or self.epoch == cfg.epochs:
                    self.save()
                if logger_cb is not None:
                    logger_cb(row)
        return {"final_eval_success": self.last_eval, "env_steps": self.env_steps,
                "wall_s": self.wall_s, "resumes": list(self.resumes)}

    # -- persistence -------------------------------------------------------------------
    def save(self) -> None:
        """Atomic checkpoint of everything needed to continue exactly here (an interrupt
        waits until the checkpoint and the replay it goes with are both written)."""
        with interrupts_deferred():
            self._save()

    def _save(self) -> None:
        # Order matters for a kill at any moment: the new replay segment first, then the
        # checkpoint that counts it (``replay.n_added``), then the clean-up. A segment
        # written after the last checkpoint is dropped by the next restore.
        persist = self.config.train.persist_replay
        if persist:
            self.replay_files.save(self.buffer, self._replay_saved_until)
            self._replay_saved_until = self.buffer.n_added
        save_checkpoint(self.run_dir / "checkpoint.pt", {
            "epoch": self.epoch,
            "env_steps": self.env_steps,
            "wall_s": self.wall_s,
            "last_eval": self.last_eval,
            "train_successes": list(self.train_successes),
            "resumes": list(self.resumes),
            "agent": self.agent.state_dict(),
            "rng": {"goals": self.goal_sampler.rng.bit_generator.state,
                    "explore": self.explore_rng.bit_generator.state,
                    "replay": self.buffer.rng.bit_generator.state,
                    "her": self.her_rng.bit_generator.state,
                    "epsilon_relabel": self.epsilon_rng.bit_generator.state,
                    "start": self.start_sampler.rng.bit_generator.state},
            **({"replay": {"n_added": self.buffer.n_added, "size": len(self.buffer)}}
               if persist else {}),
        })
        if persist:  # the older one-file layout, superseded by this checkpoint's segments
            (self.run_dir / "replay.pt").unlink(missing_ok=True)

    def restore(self, origin: dict[str, Any] | None = None) -> None:
        """Continue from the run folder's checkpoint (and replay, if it was persisted), and
        add this resume, with ``origin`` (e.g. the commit of the code continuing the run),
        to the run's resume history. The run folder is untouched if its files are refused."""
        state = load_checkpoint(self.run_dir / "checkpoint.pt")
        self.agent.load_state_dict(state["agent"])
        self.goal_sampler.rng.bit_generator.state = state["rng"]["goals"]
        self.explore_rng.bit_generator.state = state["rng"]["explore"]
        self.buffer.rng.bit_generator.state = state["rng"]["replay"]
        if "her" in state["rng"]:
            self.her_rng.bit_generator.state = state["rng"]["her"]
        if "epsilon_relabel" in state["rng"]:
            self.epsilon_rng.bit_generator.state = state["rng"]["epsilon_relabel"]
        if "start" in state["rng"]:
            self.start_sampler.rng.bit_generator.state = state["rng"]["start"]
        self.epoch = int(state["epoch"])
        self.env_steps = int(state["env_steps"])
        self.wall_s = float(state["wall_s"])
        self.last_eval = state["last_eval"]
        self.train_successes = [float(v) for v in state.get("train_successes", [])]
        resumes = [dict(r) for r in state.get("resumes", [])]
        if len(self.train_successes) != self.epoch:
            self.train_successes = successes_from_metrics(self.run_dir / "metrics.csv",
                                                          self.epoch)
        restored = self._restore_replay(state) if self.config.train.persist_replay else None
        self.resumes = [*resumes, {"epoch": self.epoch, "env_steps": self.env_steps,
                                   "replay_restored": restored is not None,
                                   "transitions_restored": restored or 0, **(origin or {})}]
        if self.config.train.persist_replay:  # only now that nothing was refused
            if restored is not None and "replay" in state:  # its segments go on
                self.replay_files.prune(self.buffer.n_added - len(self.buffer),
                                        self.buffer.n_added)
                self._replay_saved_until = self.buffer.n_added
            else:  # empty, or from replay.pt: the next save writes all it holds anew
                self.replay_files.clear()
                self._replay_saved_until = self.buffer.n_added - len(self.buffer)
        truncate_metrics(self.run_dir / "metrics.csv", self.epoch)

    def _restore_replay(self, state: dict[str, Any]) -> int | None:
        """Refill the buffer with the replay saved with checkpoint ``state``; return how
        many transitions it holds, None if there is none (never saved, or deleted since,
        e.g. by the experiment runner once the run had finished). CheckpointError if it is
        there but is not this checkpoint's: incomplete, unreadable, or older."""
        checkpoint = self.run_dir / "checkpoint.pt"
        if "replay" in state:
            if int(state["replay"]["n_added"]) == 0:
                return 0  # saved before the first episode: nothing to lose
            if not self.replay_files.segments():
                logger.warning("%s holds no replay segments: resuming with an empty replay "
                               "buffer", self.replay_files.folder)
                return None
            try:
                return self.replay_files.load(self.buffer, int(state["replay"]["n_added"]))
            except ValueError as exc:
                raise CheckpointError(
                    f"the replay in {self.replay_files.folder} does not go with {checkpoint} "
                    f"({exc}): delete that folder to resume with an empty replay buffer"
                ) from exc
        replay = self.run_dir / "replay.pt"
        if not replay.exists():
            return None
        replay_state = load_checkpoint(replay)
        # The one-file layout wrote its two files one after the other; a kill between the
        # writes leaves an older replay. The buffer's sampling RNG advances with every batch
        # it draws (each epoch's updates), so it tells whether this replay was saved with
        # this checkpoint.
        if replay_state.get("rng") != state["rng"]["replay"]:
            raise CheckpointError(
                f"{replay} was not saved with {checkpoint} (was the run killed between the "
                "two writes?): delete it to resume with an empty replay buffer")
        self.buffer.load_state_dict(replay_state)
        return len(self.buffer)


def successes_from_metrics(path: Path, epochs_done: int) -> list[float]:
    """Training success of epochs 0..epochs_done-1 from metrics.csv (older checkpoints)."""
    if not path.exists():
        raise CheckpointError(f"{path} is missing: cannot rebuild the training successes")
    with path.open(newline="") as fh:
        rows = {int(r["epoch"]): float(r["train_success"]) for r in csv.DictReader(fh)}
    missing = [k for k in range(epochs_done) if k not in rows]
    if missing:
        raise CheckpointError(f"{path} lacks the training success of epochs {missing[:5]}...")
    return [rows[k] for k in range(epochs_done)]


def truncate_metrics(path: Path, epochs_done: int) -> None:
    """Drop metric rows of epochs after the checkpoint, so a resume never duplicates one."""
    if not path.exists():
        return
    with path.open(newline="") as fh:
        rows = [r for r in csv.DictReader(fh) if int(r["epoch"]) < epochs_done]
    tmp = path.with_suffix(".csv.tmp")
    with tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=METRIC_COLUMNS)
        writer.writeheader()
        writer.writerows(rows)
    tmp.replace(path)
