"""The resolved configuration of a training run: one dataclass per component, one file.

Precedence: dataclass defaults (the paper's Table I and reach task) < a YAML file
(``--config``, sections named as the fields of ``ExperimentConfig``) < command-line flags.
The resolved config is written to the run folder and is all ``--resume`` needs.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from pccl_agent.algos.ddpg import DDPGConfig
from pccl_agent.replay.her import ReplayConfig
from pccl_agent.task.goals import GoalSamplerConfig
from pccl_agent.task.reach import TaskConfig
from pccl_curriculum.schedules import ScheduleConfig
from pccl_msgs_py.coercion import FieldValueError, coerce_field

TRANSPORTS = ("ros", "inproc")
ARM_MODES = ("kinematic", "dynamic")

PAPER_CURRICULUM = {
    "dense": {"e0": 0.15, "decay_epochs": 1000},
    "sparse": {"e0": 0.25, "decay_epochs": 2500},
}
"""The paper's start precision and decay length per reward (alpha = 0.8 for both)."""

PAPER_EPOCHS = 3000
"""The paper's run length (Table I)."""


def scaled_decay_epochs(reward: str, epochs: int) -> int:
    """The paper's decay length for ``reward`` scaled to a run of ``epochs`` (dense
    1000 -> epochs/3, sparse 2500 -> 5 epochs/6), so a shortened run keeps the schedule's
    shape: how the experiment runner and the presets shorten the paper's protocol."""
    return max(1, round(PAPER_CURRICULUM[reward]["decay_epochs"] * epochs / PAPER_EPOCHS))

REAL_ROBOT_STANDIN = {"arm_mode": "dynamic", "position_noise_std": 0.002,
                      "actuation_delay_s": 0.05}
"""Table III's 'real' column here: the dynamic arm (servos, gravity, settling), joint
readings with Gaussian noise of 0.002 rad (about 2 mm at the tool) and a 50 ms dead time
before each command starts moving. A stand-in, not a real UR5e."""

DEFAULT_FINAL_PRECISION = ScheduleConfig().em
"""e_m, which the paper does not state: 5 cm / 0.05 rad (2.9 deg), FetchReach's threshold.
Results are always reported on the ladder 0.01/0.02/0.05/0.10 besides e_m."""

PRESETS: dict[str, dict[str, dict[str, Any]]] = {
    "paper": {},
    "precise": {
        "task": {"step_scaling": "goal_distance", "step_gain": 0.25,
                 "goal_error_features": True, "goal_error_units": "direction",
                 "wrist_coupling_rule": "planar"},
        "goals": {"wrist_coupling_rule": "planar"},
        "curriculum": {"em": 0.02},
        "train": {"epochs": 1500},
    },
    "any-pose": {
        "task": {"step_scaling": "goal_distance", "step_gain": 1.0,
                 "goal_error_features": True, "goal_error_units": "direction",
                 "wrist_coupling": False, "ik_step_features": True, "aim_fraction": 0.6},
        "goals": {"wrist_coupling": False, "top_down_fraction": 0.25, "side_fraction": 0.25},
        "ddpg": {"hidden": [256, 256], "batch_size": 256, "updates_per_epoch": 32},
        "curriculum": {"em": 0.01},
        "train": {"num_arms": 10, "epochs": 600, "transport": "inproc"},
    },
}
"""Named starting points for ``train --preset``: 'paper' is the paper's recipe (the
defaults); 'precise' is the best combination of the ablation table for fine reaching:
fine-motion steps near the goal (gain 0.25: a lower gain leaves the policy's resting points
closer to the goal; 1.5, 0.5 and 0.25 measured), scale-free goal-error inputs, the
log-distance dense penalty (steeper near the goal: 0.87-0.93 at 2 cm over the last third
of three 1500-epoch seeds, against 0.55-0.87 with the paper's linear one), the planar wrist
coupling (no jump for the coupled arm to chatter across: 894 of 900 goals reached at 2 cm
over three seeds, against 822 with the paper's rule) and the curriculum tightening to
2 cm / 0.02 rad in 1500 epochs, the budget it was measured at, with the paper's decay
scaled to it (``scaled_decay_epochs``: 500 epochs dense, 1250 sparse), and for sparse
reward the bounded TD target (``PRESET_REWARD_OVERRIDES``): the ablation rows
``precise-gain-0.25+log-reward+planar-wrist`` and
``sparse-precise-gain-0.25+planar-wrist+clip-q`` at ``--epochs 1500``
(``recipes.RECIPE_ROWS``; docs/results/README.md, docs/benchmarks.md section 11).
Left out, measured worse or no
better: epsilon relabelling, input normalization, e_m = 0.01, a free wrist_1, first-branch
goals, random starts and failed-goal retries.

'any-pose' is the product's task and its best recipe measured: every tool pose above the
table, all six joints free (goals: a quarter top-down grasps, a quarter side grasps, the
rest uniform in joint space), to 1 cm / 0.01 rad: the step to the goal's nearest
closed-form IK solution as an input (``task.ik_step_features``), the fine-motion step
scale at gain 1 (the last step can land on the goal, which the noisy, lagging stand-in arm
needs), ten arms, (256, 256) networks with 32 updates of 256 an epoch, 600 epochs (the
policies get decisive: ~7 steps to 1 cm instead of ~9 at 300), and deployed aiming at 0.6
of the tolerance (``task.aim_fraction``: a reach stops on a reading within 6 mm / 0.006 rad
and is judged at 1 cm, so the stand-in's reading noise cannot end it short; 0.5-1.0
measured): the ablation row ``recipes.ANY_POSE_AIM_ROW`` at ``--epochs 600``
(docs/results/README.md, docs/training.md). Its ten
arms are simulated in process (``train.transport`` inproc): over ROS the trainer drives one
arm, so ``--transport ros`` with it needs ``--set train.num_arms=1`` too."""

DEFAULT_PRESET = "any-pose"
"""What ``train`` trains without ``--preset``: the product's task and its best recipe
measured; ``--preset precise`` is the coupled-wrist recipe at 2 cm, ``--preset paper`` the
paper's. The dataclass defaults stay the paper's, so a config file or a ``--resume`` means
the same thing whatever this names."""

PRESET_REWARD_OVERRIDES: dict[str, dict[str, dict[str, dict[str, Any]]]] = {
    name: {"dense": {"task": {"dense_shape": "log"}},
           "sparse": {"ddpg": {"clip_target_q": True}}}
    for name in ("precise", "any-pose")
}
"""What a preset adds for one reward only, over ``PRESETS``: the log-distance penalty is the
dense reward's shape (sparse never reads it); the bounded TD target (``clip_target_q``)
helps only sparse: at 2 cm over five seeds, sparse PCCL 0.96 +- 0.01 with it against
0.76 +- 0.25 without (one unclipped seed collapsed as its mean Q passed 1), dense PCCL
0.98 +- 0.01 with it against 0.99 +- 0.00 without (docs/benchmarks.md, "A bounded TD
target"). SAC has no such bound, so ``--preset precise --reward sparse`` with
``ddpg.algorithm=sac`` needs ``--set ddpg.clip_target_q=false`` too (the config error says
so)."""

PRESET_EPOCHS: dict[str, int] = {"precise": 1500, "any-pose": 600}
"""The run length each non-paper preset was measured at (its ablation row's ``--epochs``)."""


def preset_epochs(name: str) -> int:
    """The run length preset ``name`` was measured at (the paper's 3000 for 'paper')."""
    return PRESET_EPOCHS.get(name, PAPER_EPOCHS)


def preset_overrides(name: str, reward: str = "dense") -> dict[str, dict[str, Any]]:
    """A copy of the overrides of preset ``name`` for ``reward``; ConfigError naming the
    known ones. A preset that shortens the run also shortens the paper's decay for that
    reward (``scaled_decay_epochs``) unless it sets the decay itself."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset '{name}'; known: {sorted(PRESETS)}")
    out = {section: dict(fields) for section, fields in PRESETS[name].items()}
    by_reward = PRESET_REWARD_OVERRIDES.get(name, {})
    # (a reward of the wrong type, from a file not yet checked, adds nothing: the file's
    # own check then names it)
    extra = by_reward.get(reward, {}) if isinstance(reward, str) else {}
    paper_reward = isinstance(reward, str) and reward in PAPER_CURRICULUM
    for section, fields in extra.items():
        out.setdefault(section, {}).update(fields)
    epochs = out.get("train", {}).get("epochs")
    curriculum = out.setdefault("curriculum", {})
    if epochs is not None and "decay_epochs" not in curriculum and paper_reward:
        curriculum["decay_epochs"] = scaled_decay_epochs(reward, epochs)
    if not curriculum:
        del out["curriculum"]
    return out


def preset_set_items(name: str, reward: str = "dense") -> tuple[str, ...]:
    """Preset ``name`` for ``reward`` as ``--set SECTION.FIELD=VALUE`` items (YAML-typed
    values)."""
    return tuple(f"{section}.{field}={yaml.safe_dump(value).splitlines()[0]}"
                 for section, fields in preset_overrides(name, reward).items()
                 for field, value in fields.items())


CURRICULUM_ALIASES = {"pccl": "power", "none": "constant"}
"""``--curriculum pccl`` is the paper's power decay; ``none`` is its fixed-e_m baseline."""


@dataclass
class TrainConfig:
    """The training protocol (Table I) and where and how the run happens."""

    epochs: int = 3000
    """Training epochs (Table I: 3K)."""
    episodes_per_epoch: int = 10
    """Episodes collected per epoch (Table I: 10)."""
    eval_every: int = 100
    """Evaluate the greedy policy every this many epochs (and after the last one)."""
    eval_goals: int = 100
    """Goals per evaluation; the same goals every time, at the final precision e_m."""
    seed: int = 0
    """Master seed: goals, exploration, replay sampling, network init, simulator."""
    transport: str = "ros"
    """'ros': sim, curriculum and agent as separate nodes over DDS; 'inproc': one process."""
    arm_mode: str = "kinematic"
    """Simulator mode: 'kinematic' (ideal tracking, fast) or 'dynamic' (servos, gravity)."""
    buffer_size: int = 5_000_000
    """Replay capacity in transitions (Table I: 5e6); memory is committed as it fills."""
    checkpoint_every: int = 10
    """Write an atomic checkpoint every this many epochs (and at the end)."""
    persist_replay: bool = True
    """Save the replay buffer with each checkpoint (``<run>/replay/``: only the transitions
    added since the last checkpoint are written, ~220 B each), so ``--resume`` continues
    with the experience it had, exactly as an unbroken run would; false resumes from an
    empty buffer (a different experiment, and ``summary.json`` says so)."""
    run_dir: str = ""
    """Run folder; empty = runs/<date>-<reward>-<curriculum>-s<seed>."""
    arm_timeout_s: float = 10.0
    """How long the agent waits for the arm to answer a step or a reset."""
    curriculum_timeout_s: float = 10.0
    """How long the agent waits for the curriculum's epsilon of a new epoch."""
    discovery_timeout_s: float = 30.0
    """How long the agent waits at start for the arm and curriculum nodes to appear."""
    arm_recovery_timeout_s: float = 120.0
    """When the arm or curriculum goes silent mid-run: how long to wait for it to come back
    (the broken episode is dropped) before stopping with exit code 3; 0 = stop at once."""
    num_arms: int = 1
    """inproc transport: simulated arms stepped together, one batched policy forward pass for
    all of them per step (training episodes and evaluation goals run num_arms at a time).
    Results are deterministic for a given num_arms; 1 steps one arm at a time (the ros
    transport's only choice: a real arm is one arm)."""
    random_start_fraction: float = 0.0
    """Share of training episodes that start from a random reachable pose (drawn like a
    goal) instead of the initial pose; the arm is driven there first in joint moves of at
    most one step each, which are not transitions. Evaluation always starts at the initial
    pose (the paper's). 0 = the paper's fixed start. The moves are straight joint-space
    lines that do not avoid the table: meant for simulated arms."""
    position_noise_std: float = 0.0
    """Simulated arms: Gaussian noise (rad) on every joint reading the agent gets, as the
    stand-in evaluation (``REAL_ROBOT_STANDIN``) has; 0 = exact readings.
    With actuation_delay_s and arm_mode 'dynamic' the policy trains on the arm it is judged
    on. Not for an attached arm (spawn_nodes false): a real arm brings its own."""
    actuation_delay_s: float = 0.0
    """Simulated arms: dead time (s, at most 1) before each command starts moving; the
    control period grows by as much, so a move is never cut short."""
    reward_on_true_pose: bool = False
    """inproc transport: reward training steps on where the tool really is, not on its
    (noisy) reading. A reach still stops at the first reading within epsilon, as it does on
    a real arm, but only a true success pays the success reward and ends the episode as a
    success; a stop on the reading alone is a truncation with the true pose's penalty. So a
    policy trained with position_noise_std learns to make the reading's first 'reached' a
    true one (cross the precision boundary in one step rather than creep up to it), which is
    how the stand-in evaluation judges it. Identical to the default without sensor noise."""
    lockstep_busy_poll_s: float = 0.002
    """ros transport: how long the agent polls for the arm's answer to a step before it
    blocks (pccl_agent.transports.lockstep).
    A sim_node answers within ~0.3-0.5 ms here, and a blocked
    wait costs a wake-up and a cold core; a real arm's step takes a control period, so the
    poll costs at most this much CPU per step. 0 = always block."""
    pin_cpus: bool = False
    """ros transport, Linux: sim_node and curriculum_node on the last CPU this process may
    use, the agent's rollouts on the first, its updates on all (pccl_agent.transports.affinity).
    Measured on a 2-vCPU VM: one A/B pair 31 % faster, three later interleaved pairs no
    difference (docs/benchmarks.md); off by default: on a shared machine it fights the
    scheduler for other work."""
    max_node_restarts: int = 3
    """ros transport with spawned nodes: restarts of a crashed sim/curriculum node."""
    spawn_nodes: bool = True
    """ros transport: start sim_node and curriculum_node as child processes; False = attach
    to nodes already running (e.g. a real-arm driver node)."""
    namespace: str = ""
    """ROS namespace of the graph (one per arm)."""
    progress: bool = True
    """Show a progress bar (epoch, epsilon, success, ETA)."""
    tensorboard: bool = True
    """Write TensorBoard events into the run folder."""

    def validate(self) -> None:
        """Raise ValueError naming the first invalid field."""
        for name in ("epochs", "episodes_per_epoch", "eval_every", "eval_goals",
                     "buffer_size", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.arm_recovery_timeout_s < 0 or not math.isfinite(self.arm_recovery_timeout_s):
            raise ValueError(f"arm_recovery_timeout_s must be >= 0, got "
                             f"{self.arm_recovery_timeout_s}")
        if self.num_arms < 1:
            raise ValueError(f"num_arms must be >= 1, got {self.num_arms}")
        if self.num_arms > 1 and self.transport != "inproc":
            raise ValueError("num_arms > 1 needs transport 'inproc': over ROS the trainer "
                             "drives one arm (add --set train.num_arms=1)")
        if not 0.0 <= self.random_start_fraction <= 1.0:  # also refuses NaN
            raise ValueError(f"random_start_fraction must be in [0, 1], got "
                             f"{self.random_start_fraction}")
        if not 0.0 <= self.position_noise_std < math.inf:  # also refuses NaN
            raise ValueError(f"position_noise_std must be >= 0 rad, got "
                             f"{self.position_noise_std}")
        if not 0.0 <= self.actuation_delay_s <= 1.0:
            raise ValueError(f"actuation_delay_s must be in [0, 1] s, got "
                             f"{self.actuation_delay_s}")
        if (self.position_noise_std or self.actuation_delay_s) and not self.spawn_nodes:
            raise ValueError("position_noise_std and actuation_delay_s shape a simulated arm; "
                             "an attached arm (spawn_nodes false) has its own")
        if self.reward_on_true_pose and self.transport != "inproc":
            raise ValueError("reward_on_true_pose needs transport 'inproc': only the "
                             "in-process simulator knows the true pose")
        if not 0.0 <= self.lockstep_busy_poll_s <= 1.0:  # also refuses NaN
            raise ValueError(f"lockstep_busy_poll_s must be in [0, 1] s, got "
                             f"{self.lockstep_busy_poll_s}")
        if self.max_node_restarts < 0:
            raise ValueError(f"max_node_restarts must be >= 0, got {self.max_node_restarts}")
        if self.seed < 0:
            raise ValueError(f"seed must be >= 0, got {self.seed}")
        if self.transport not in TRANSPORTS:
            raise ValueError(f"transport must be one of {TRANSPORTS}, got '{self.transport}'")
        if self.arm_mode not in ARM_MODES:
            raise ValueError(f"arm_mode must be one of {ARM_MODES}, got '{self.arm_mode}'")
        for name in ("arm_timeout_s", "curriculum_timeout_s", "discovery_timeout_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be > 0, got {value}")


@dataclass
class ExperimentConfig:
    """Everything a run needs; each section validates itself."""

    train: TrainConfig = field(default_factory=TrainConfig)
    task: TaskConfig = field(default_factory=TaskConfig)
    ddpg: DDPGConfig = field(default_factory=DDPGConfig)
    curriculum: ScheduleConfig = field(default_factory=ScheduleConfig)
    goals: GoalSamplerConfig = field(default_factory=GoalSamplerConfig)
    replay: ReplayConfig = field(default_factory=ReplayConfig)

    def validate(self) -> ExperimentConfig:
        """Check every section and the cross-section rules, so a run never starts half-valid.

        Returns:
            ``self``, valid.

        Raises:
            ConfigError: one line, ``SECTION: FIELD must be ...``, led by the config file
                that set the field where a file did (``load_yaml`` + ``apply_overrides``).
        """
        for section in dataclasses.fields(self):
            try:
                getattr(self, section.name).validate()
            except ValueError as exc:
                message = " ".join(str(exc).split())
                keys = [f"{section.name}.{name}" for name in re.findall(r"\w+", message)]
                raise ConfigError(_sourced(self, keys, f"{section.name}: {message}")) from exc
        # A free wrist_1 can still reach the paper's coupled goals (they are a subset);
        # the reverse is not true.
        if self.task.wrist_coupling and not self.goals.wrist_coupling:
            raise ConfigError(_sourced(
                self, ["task.wrist_coupling", "goals.wrist_coupling"],
                "task.wrist_coupling is on but goals.wrist_coupling is off: a coupled arm "
                "cannot reach uncoupled goals (turn both off, or only task.wrist_coupling "
                "to drive all six joints towards the paper's goals)"))
        if (self.task.wrist_coupling and self.goals.wrist_coupling
                and self.task.wrist_coupling_rule != self.goals.wrist_coupling_rule):
            raise ConfigError(_sourced(
                self, ["task.wrist_coupling_rule", "goals.wrist_coupling_rule"],
                f"task.wrist_coupling_rule '{self.task.wrist_coupling_rule}' and "
                f"goals.wrist_coupling_rule '{self.goals.wrist_coupling_rule}' differ: the "
                "arm could not reach its own goals (set both)"))
        if self.task.step_scaling == "goal_distance" and self.replay.her_strategy != "none":
            raise ConfigError(_sourced(
                self, ["task.step_scaling", "replay.her_strategy"],
                "task.step_scaling 'goal_distance' cannot be combined with "
                f"replay.her_strategy '{self.replay.her_strategy}': the step an action means "
                "depends on the goal, so a relabelled goal would change the stored action's "
                "meaning"))
        return self

    @property
    def final_precision(self) -> float:
        """e_m: the precision evaluations use."""
        return self.curriculum.em

    def to_dict(self) -> dict[str, Any]:
        """Plain data (tuples as lists) for YAML."""
        return _plain(dataclasses.asdict(self))


class ConfigError(ValueError):
    """A configuration that cannot run; the message is one line naming the key (and file)."""


SOURCES_ATTR = "_config_sources"
"""Where ``apply_overrides`` notes, on the config object (not a dataclass field, so it is never
saved), which file set which key to which value, so ``validate`` can name the file."""


class ConfigFile(dict):
    """A config file's sections as ``load_yaml`` read them, remembering the file's path so
    that errors about its keys can name it; otherwise a plain dict."""

    source: str = ""
    """The path the mapping was read from."""


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _found(value: Any) -> str:
    """What a user wrote, in words: ``a list``, ``the number 5``, ``the string 'x'``."""
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, (list, tuple)):
        return f"a list {_short(list(value))}"
    if isinstance(value, bool) or value is None:
        return f"{yaml.safe_dump(value).splitlines()[0]}"
    if isinstance(value, (int, float)):
        return f"the number {value!r}"
    if isinstance(value, str):
        return f"the string {_short(value)}"
    return f"a {type(value).__name__}"


def _short(value: Any, limit: int = 40) -> str:
    """``repr(value)`` cut to ``limit`` characters, so a message stays one readable line."""
    text = " ".join(repr(value).split())
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _prefixed(source: str, message: str) -> str:
    """``source: message`` where a file is known, else ``message``."""
    return f"{source}: {message}" if source else message


def _sourced(config: ExperimentConfig, keys: list[str], message: str) -> str:
    """``message`` led by the file that set the first of ``keys`` still holding its value."""
    sources: dict[str, tuple[str, Any]] = getattr(config, SOURCES_ATTR, {})
    for key in keys:
        if key not in sources:
            continue
        source, value = sources[key]
        section, _, name = key.partition(".")
        if getattr(getattr(config, section), name, None) == value:
            return _prefixed(source, message)
    return message


def _unknown(kind: str, name: Any, known: list[str], prefix: str = "") -> str:
    """``unknown KIND 'NAME'``, with the closest known name or else the known names."""
    close = difflib.get_close_matches(str(name), known, n=1)
    hint = f"did you mean '{prefix}{close[0]}'?" if close else f"known: {', '.join(known)}"
    return f"{prefix}{name}: unknown {kind}; {hint}"


def _coerce(section: str, name: str, value: Any, hint: Any) -> Any:
    try:
        return coerce_field(f"{section}.{name}", value, hint)
    except FieldValueError as exc:
        raise ConfigError(str(exc)) from exc


RETIRED_AT = "0e9973e"
"""The last commit whose code has the retired options below (``git checkout`` it to rerun
the ablation rows that set them; their results stay in the committed records)."""
RETIRED_OPTIONS: dict[str, tuple[Any, str]] = {
    "train.retry_failed_goal_fraction": (0.0, "retrying failed training goals"),
    "train.first_branch_goal_fraction": (0.0, "more training goals on the paper coupling's "
                                              "first branch"),
    "task.wrist_catch_up": ("step", "a wrist_1 that catches up faster than the step"),
    "task.action_power": (1.0, "a cubic action-to-increment map"),
}
"""Options whose ablations lost (docs/experiments.md): name -> (the value the code now
always uses, what the option did). Run configs written before they were removed still load
when they hold that value; any other value is refused."""


def _check_retired(where: str, value: Any) -> None:
    kept, what = RETIRED_OPTIONS[where]
    if value != kept:
        raise ConfigError(f"{where} was removed ({what} was measured no better); only its "
                          f"old default {kept!r} loads, got {value!r}. The code that ran it "
                          f"is at commit {RETIRED_AT}")


def apply_overrides(config: ExperimentConfig, overrides: dict[str, Any]) -> ExperimentConfig:
    """Set ``{section: {field: value}}`` on ``config``, refusing what no field can take.

    Args:
        config: the config to change in place.
        overrides: sections of field values; a ``ConfigFile`` (from ``load_yaml``) makes each
            error name its file, and each key it sets is noted so that ``validate`` can name
            the file too.

    Returns:
        ``config``.

    Raises:
        ConfigError: one line naming the file (where known), the key path, what was expected
            and what was found; an unknown name comes with the closest known one.
    """
    source = getattr(overrides, "source", "")
    if not isinstance(overrides, dict):
        raise ConfigError(_prefixed(source, "expected a mapping of config sections, found "
                                            f"{_found(overrides)}"))
    sections = [f.name for f in dataclasses.fields(config)]
    noted: dict[str, tuple[str, Any]] = getattr(config, SOURCES_ATTR, {})
    for section, values in overrides.items():
        if section not in sections:
            raise ConfigError(_prefixed(source, _unknown("config section", section, sections)))
        if not isinstance(values, dict):
            raise ConfigError(_prefixed(source, f"{section}: expected a mapping of {section} "
                                                f"fields, found {_found(values)}"))
        target = getattr(config, section)
        hints = typing.get_type_hints(type(target))
        known = [f.name for f in dataclasses.fields(target)]
        for name, value in values.items():
            key = f"{section}.{name}"
            if key in RETIRED_OPTIONS:
                try:
                    _check_retired(key, value)
                except ConfigError as exc:
                    raise ConfigError(_prefixed(source, str(exc))) from exc
                continue
            if name not in known:
                raise ConfigError(_prefixed(source, _unknown("field", name, known,
                                                             f"{section}.")))
            try:
                setattr(target, name, _coerce(section, name, value, hints[name]))
            except ConfigError as exc:
                raise ConfigError(_prefixed(source, str(exc))) from exc
            if source:
                noted[key] = (source, getattr(target, name))
            else:
                noted.pop(key, None)
    object.__setattr__(config, SOURCES_ATTR, noted)
    return config


def load_yaml(path: str | Path) -> dict[str, Any]:
    """Read a YAML config file, refusing any shape but sections of fields up front.

    Args:
        path: the file.

    Returns:
        A ``ConfigFile`` (a dict of section -> dict of field values) that remembers ``path``;
        an empty file or an empty section (``task:``) reads as empty.

    Raises:
        ConfigError: one line naming the file: it cannot be read, is not YAML (with the line
            and column), or is not a mapping of mappings.
    """
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise ConfigError(f"{path}: cannot read the config file: {reason}") from exc
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or " ".join(str(exc).split())
        raise ConfigError(f"{path}: not valid YAML{where}: {problem}") from exc
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of config sections (train:, task:, "
                          f"...), found {_found(data)}")
    out = ConfigFile()
    out.source = str(path)
    for section, values in data.items():
        if values is None:
            values = {}
        if not isinstance(values, dict):
            raise ConfigError(f"{path}: {section}: expected a mapping of {section} fields, "
                              f"found {_found(values)}")
        out[section] = dict(values)
    return out


def paper_defaults_for(reward: str) -> dict[str, Any]:
    """The paper's curriculum section for ``reward`` (dense or sparse)."""
    # (a reward of the wrong type, from a file not yet checked, gets none: the file's own
    # check then names it)
    known = isinstance(reward, str) and reward in PAPER_CURRICULUM
    return dict(PAPER_CURRICULUM[reward]) if known else {}
