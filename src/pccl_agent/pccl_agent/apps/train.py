"""``train``: PCCL-DDPG on the UR5e reach task, the best recipe measured unless told otherwise.

Without flags it trains ``--preset any-pose``: every tool pose above the table, all six
joints free, to 1 cm / 0.01 rad in 600 epochs, on ten arms simulated in this process.
``--preset precise`` is the coupled-wrist recipe (2 cm / 0.02 rad in 1500 epochs) and
``--preset paper`` the paper's (Table I, 5 cm, 3000 epochs).

transport ros (the default of every preset but any-pose): sim_node, curriculum_node and
this agent run as separate processes talking over DDS, exactly as the agent would drive a
real arm; it drives one arm (``--set train.num_arms=1`` with the any-pose preset).
transport inproc: the same trainer against the simulator in this process, for fast
experiments; one seed gives the same learning curve on both.
"""

from __future__ import annotations

import argparse
import json
import logging
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import yaml

from pccl_agent.config import (
    CURRICULUM_ALIASES,
    DEFAULT_PRESET,
    PRESETS,
    ConfigError,
    ExperimentConfig,
    apply_overrides,
    load_yaml,
    paper_defaults_for,
    preset_overrides,
)
from pccl_agent.training.checkpoint import CheckpointError
from pccl_agent.training.run_lock import RunFolderBusyError, RunFolderLock
from pccl_curriculum.schedules import KINDS
from pccl_msgs_py.arm import ArmTimeoutError
from pccl_msgs_py.bags import BagError, check_new_bag
from pccl_msgs_py.exit_codes import (
    EXIT_INTERRUPTED,
    EXIT_NODE_DIED,
    EXIT_OK,
    EXIT_UNAVAILABLE,
    EXIT_USAGE,
)

if TYPE_CHECKING:  # torch and pinocchio load only once the arguments are good
    from pccl_agent.training.recording import EpisodeRecorder

logger = logging.getLogger("pccl_agent.apps.train")

EXIT_CONFIG, EXIT_SILENT = EXIT_USAGE, EXIT_UNAVAILABLE  # the names this module used

FLAG_FIELDS: dict[str, tuple[str, str]] = {
    "reward": ("task", "reward"),
    "e0": ("curriculum", "e0"),
    "em": ("curriculum", "em"),
    "decay_epochs": ("curriculum", "decay_epochs"),
    "alpha": ("curriculum", "alpha"),
    "epochs": ("train", "epochs"),
    "seed": ("train", "seed"),
    "transport": ("train", "transport"),
    "arm_mode": ("train", "arm_mode"),
    "run_dir": ("train", "run_dir"),
    "episodes_per_epoch": ("train", "episodes_per_epoch"),
    "eval_every": ("train", "eval_every"),
    "eval_goals": ("train", "eval_goals"),
    "buffer_size": ("train", "buffer_size"),
    "namespace": ("train", "namespace"),
}
"""Flag -> (section, field). Every other field is reachable with --set section.field=value."""


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="train",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        allow_abbrev=False,  # --epoch must not quietly mean --epochs
        epilog="Precedence: defaults < paper defaults for the reward < --preset < --config < "
               "flags < --set."
               f"\nExit codes: {EXIT_OK} done (also a --resume of a finished run), "
               f"{EXIT_USAGE} bad usage or configuration, "
               f"{EXIT_UNAVAILABLE} a node went silent (resumable), "
               f"{EXIT_NODE_DIED} a node died, {EXIT_INTERRUPTED} stopped by SIGINT/SIGTERM "
               "(resumable; the nodes it started are stopped too).",
    )
    p.add_argument("--preset", choices=sorted(PRESETS), default=DEFAULT_PRESET,
                   help="starting recipe: any-pose (default: the product's task, every "
                        "tool pose above the table with all six joints free, to 1 cm / "
                        "0.01 rad in 600 epochs on ten in-process arms, the IK-step input, "
                        "deployed aiming at 0.6 of the tolerance; see docs/training.md), "
                        "precise (the coupled-wrist task to 2 cm / 0.02 rad: fine-motion "
                        "steps near the goal at gain 0.25, scale-free goal-error inputs, the "
                        "log-distance dense penalty, the planar wrist coupling, for sparse "
                        "the bounded TD target, e_m 0.02 in 1500 epochs; measured at 2 cm "
                        "0.99 dense and 0.95 sparse over 10 seeds, see docs/results) or "
                        "paper (the paper's Table I and task, e_m 0.05 in 3000 epochs); "
                        "--print-config shows it all")
    p.add_argument("--config", metavar="FILE.yaml",
                   help="YAML with sections train/task/ddpg/replay/curriculum/goals")
    p.add_argument("--reward", choices=("dense", "sparse"), help="reward (default dense)")
    p.add_argument("--curriculum", choices=(*CURRICULUM_ALIASES, *KINDS),
                   help="pccl = the paper's power decay (default); none = fixed e_m baseline")
    p.add_argument("--e0", type=float, help="start precision (dense 0.15, sparse 0.25)")
    p.add_argument("--em", type=float,
                   help="final precision e_m (any-pose 0.01, precise 0.02, paper 0.05)")
    p.add_argument("--decay-epochs", type=int, help="epochs to reach e_m, the paper's s "
                                                    "(paper: dense 1000, sparse 2500; "
                                                    "precise: 500, 1250; any-pose: 200, "
                                                    "500)")
    p.add_argument("--alpha", type=float, help="power-decay exponent (default 0.8)")
    p.add_argument("--epochs", type=int,
                   help="training epochs (any-pose 600, precise 1500, paper 3000)")
    p.add_argument("--seed", type=int, help="master seed (default 0)")
    p.add_argument("--transport", choices=("ros", "inproc"), help="default ros")
    p.add_argument("--arm-mode", choices=("kinematic", "dynamic"), help="default kinematic")
    p.add_argument("--run-dir", help="run folder (default runs/<date>-<reward>-<curr>-s<seed>)")
    p.add_argument("--resume", metavar="RUN_DIR", help="continue the run in RUN_DIR from its "
                   "last checkpoint (its config.yaml is used; --epochs may extend it)")
    p.add_argument("--episodes-per-epoch", type=int, help="default 10")
    p.add_argument("--eval-every", type=int, help="default 100")
    p.add_argument("--eval-goals", type=int, help="default 100")
    p.add_argument("--buffer-size", type=int, help="replay capacity (default 5e6)")
    p.add_argument("--namespace", help="ROS namespace of the graph")
    p.add_argument("--attach", action="store_true",
                   help="ros transport: use already running arm and curriculum nodes")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="any config field, YAML-typed, e.g. --set ddpg.batch_size=256")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument("--record-bag", metavar="DIR",
                   help="record every evaluation episode (joint states, tool pose, goal, "
                        "commands, epsilon, reach results) as a rosbag2 MCAP folder DIR (new "
                        "or empty), each on its own time; play it back with: viewer --bag DIR")
    p.add_argument("--print-config", action="store_true",
                   help="print the resolved config and exit")
    return p


def resolve_config(args: argparse.Namespace) -> ExperimentConfig:
    """Defaults < paper defaults for the reward < preset < YAML < flags < --set;
    validated."""
    file_cfg = load_yaml(args.config) if args.config else {}
    flag_cfg: dict[str, dict[str, Any]] = {}
    for flag, (section, name) in FLAG_FIELDS.items():
        value = getattr(args, flag, None)
        if value is not None:
            flag_cfg.setdefault(section, {})[name] = value
    if args.curriculum is not None:
        kind = CURRICULUM_ALIASES.get(args.curriculum, args.curriculum)
        flag_cfg.setdefault("curriculum", {})["kind"] = kind
    if args.attach:
        flag_cfg.setdefault("train", {})["spawn_nodes"] = False
    if args.no_progress:
        flag_cfg.setdefault("train", {})["progress"] = False
    for item in args.set:
        key, sep, raw = item.partition("=")
        section, dot, name = key.partition(".")
        if not (sep and dot):
            raise ConfigError(f"--set needs SECTION.FIELD=VALUE, got '{item}'")
        flag_cfg.setdefault(section, {})[name] = yaml.safe_load(raw)

    reward = flag_cfg.get("task", {}).get("reward", file_cfg.get("task", {}).get("reward",
                                                                                  "dense"))
    config = ExperimentConfig()
    apply_overrides(config, {"curriculum": paper_defaults_for(reward)})
    apply_overrides(config, preset_overrides(args.preset, reward))
    apply_overrides(config, file_cfg)
    apply_overrides(config, flag_cfg)
    return config.validate()


RECIPE_FREE = {("train", "epochs"), ("curriculum", "decay_epochs")}
"""Preset fields a run may change and still be called that preset's recipe (its length)."""


def recipe_of(config: ExperimentConfig) -> str:
    """The recipe a resolved config trains, so the start banner can name it even on a
    resume (whose config.yaml does not say which preset made it): a non-paper preset
    whose every setting holds, else 'paper' when the learning sections are the paper's
    defaults, else 'custom'."""
    reward = config.task.reward
    for name in sorted(p for p in PRESETS if p != "paper"):
        overrides = preset_overrides(name, reward)
        if all(getattr(getattr(config, section), field) == value
               for section, fields in overrides.items() for field, value in fields.items()
               if (section, field) not in RECIPE_FREE):
            return name
    paper = ExperimentConfig()
    apply_overrides(paper, {"curriculum": paper_defaults_for(reward)})
    paper.task.reward = reward
    same = all(getattr(config, s) == getattr(paper, s) for s in ("task", "ddpg", "replay",
                                                                  "goals"))
    return "paper" if same else "custom"


def default_run_dir(config: ExperimentConfig) -> Path:
    kind = {"power": "pccl", "constant": "baseline"}.get(config.curriculum.kind,
                                                          config.curriculum.kind)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    return Path("runs") / f"{stamp}-{config.task.reward}-{kind}-s{config.train.seed}"


def main(argv: list[str] | None = None) -> int:
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s: %(message)s")
    argv = sys.argv[1:] if argv is None else list(argv)
    # `ros2 launch` appends "--ros-args ..." (namespace, remaps): those go to rclpy.
    split = argv.index("--ros-args") if "--ros-args" in argv else len(argv)
    args = build_parser().parse_args(argv[:split])
    ros_args = argv[split:]
    try:
        if args.resume:
            run_dir = Path(args.resume)
            config = ExperimentConfig()
            apply_overrides(config, load_yaml(run_dir / "config.yaml"))
            if args.epochs is not None:
                config.train.epochs = args.epochs
            if args.no_progress:
                config.train.progress = False
            config.validate()
        else:
            config = resolve_config(args)
            run_dir = Path(config.train.run_dir) if config.train.run_dir else \
                default_run_dir(config)
            config.train.run_dir = str(run_dir)
    except ConfigError as exc:
        print(f"train: configuration error: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    if args.print_config:
        print(yaml.safe_dump(config.to_dict(), sort_keys=False))
        return EXIT_OK
    if args.record_bag is not None:
        try:
            check_new_bag(args.record_bag)
        except BagError as exc:
            print(f"train: {exc}", file=sys.stderr)
            return EXIT_CONFIG
    recipe = recipe_of(config)
    if not args.resume and recipe != args.preset:
        recipe = f"{args.preset}, changed by --config/flags/--set ({recipe})"
    run_dir.mkdir(parents=True, exist_ok=True)
    try:
        with RunFolderLock(run_dir):  # before anything in the folder is written
            resume = bool(args.resume)
            if resume:
                done = _epochs_done(run_dir)
                if done is None:  # killed before its first checkpoint: nothing to keep
                    print(f"train: {run_dir} has no checkpoint yet; starting it from epoch 0",
                          file=sys.stderr)
                    (run_dir / "metrics.csv").unlink(missing_ok=True)
                    resume = False
                elif done >= config.train.epochs:
                    print(f"train: {run_dir} already finished: {done} of "
                          f"{config.train.epochs} epochs done; nothing to do (more epochs: "
                          f"--resume {run_dir} --epochs N)")
                    return EXIT_OK
            recorder = None
            if args.record_bag is not None:
                recorder = _open_recorder(args.record_bag, config)
                if recorder is None:
                    return EXIT_CONFIG
            try:
                return _train(config, run_dir, resume, ros_args, recipe, recorder)
            finally:
                if recorder is not None:
                    print(f"train: recorded {recorder.episodes} evaluation episodes, "
                          f"{recorder.writer.finish()}", file=sys.stderr)
    except RunFolderBusyError as exc:
        print(f"train: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    except CheckpointError as exc:
        print(f"train: cannot resume: {exc}", file=sys.stderr)
        return EXIT_CONFIG


def _open_recorder(path: str, config: ExperimentConfig) -> EpisodeRecorder | None:
    """An EpisodeRecorder into a new bag at ``path`` on the run's control period, or None
    after printing why it cannot be made."""
    from pccl_agent.training.recording import EpisodeRecorder
    from pccl_agent.training.session import sim_config_for
    from pccl_msgs_py.bags import BagError, BagWriter

    try:
        return EpisodeRecorder(BagWriter(path, config.train.namespace),
                               sim_config_for(config).control_period)
    except BagError as exc:
        print(f"train: {exc}", file=sys.stderr)
        return None


def _epochs_done(run_dir: Path) -> int | None:
    """Epochs the checkpoint in ``run_dir`` has done, None if it has none; CheckpointError
    if it cannot be read."""
    if not (run_dir / "checkpoint.pt").exists():
        return None
    from pccl_agent.training.checkpoint import load_checkpoint  # torch: only for a resume

    return int(load_checkpoint(run_dir / "checkpoint.pt")["epoch"])


def _train(config: ExperimentConfig, run_dir: Path, resume: bool, ros_args: list[str],
           recipe: str = "", recorder: EpisodeRecorder | None = None) -> int:
    """Run the session in ``run_dir`` (locked by the caller), its evaluations recorded into
    ``recorder`` if given; returns the exit code."""
    config_text = yaml.safe_dump(config.to_dict(), sort_keys=False)
    if not resume:
        (run_dir / "config.yaml").write_text(config_text)

    from pccl_agent.training.session import TrainingSession  # heavy imports after argument checks

    # Python dies on SIGTERM without unwinding, which would orphan the sim and curriculum
    # nodes this process started (still answering on the domain): make it an interrupt so
    # the session's exit stops them, as Ctrl-C does.
    _STOP_REQUESTED.clear()
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous_sigterm = signal.signal(signal.SIGTERM, _interrupt) if in_main_thread else None
    try:
        with TrainingSession(config, run_dir, resume=resume, ros_args=ros_args,
                             recipe=recipe) as session:
            if resume:  # only once the checkpoint and replay were accepted
                (run_dir / "config.yaml").write_text(config_text)
            session.trainer.eval_recorder = recorder
            result = session.run()
    except KeyboardInterrupt:
        return _interrupted(run_dir)
    except ArmTimeoutError as exc:
        print(f"train: {exc}\ntrain: stopped; continue with: train --resume {run_dir}",
              file=sys.stderr)
        return EXIT_SILENT
    except CheckpointError as exc:
        print(f"train: cannot resume: {exc}", file=sys.stderr)
        return EXIT_CONFIG
    except RuntimeError as exc:
        if _STOP_REQUESTED.is_set():  # the interrupt surfaced through rclpy's C++ code
            return _interrupted(run_dir)
        if "exited with code" in str(exc):
            print(f"train: {exc}\ntrain: continue with: train --resume {run_dir}",
                  file=sys.stderr)
            return EXIT_NODE_DIED
        raise
    finally:
        if in_main_thread and previous_sigterm is not None:  # None: set outside Python
            signal.signal(signal.SIGTERM, previous_sigterm)
    (run_dir / "summary.json").write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))
    return EXIT_OK


_STOP_REQUESTED = threading.Event()
"""Set by SIGTERM. Raised inside an rclpy callback, the KeyboardInterrupt reaches us as
pybind11's RuntimeError ('Unable to convert call argument'); this flag tells the two apart."""


def _interrupt(signum: int, frame: object) -> None:
    _STOP_REQUESTED.set()
    raise KeyboardInterrupt(f"signal {signum}")


def _interrupted(run_dir: Path) -> int:
    print(f"train: interrupted; continue with: train --resume {run_dir}", file=sys.stderr)
    return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
