"""The named training recipes of the experiment runner: the ablation rows (one changed
config per row, ``experiments --grid ablations``) and, per train preset, the rows it was
chosen from (``experiments --recipe NAME`` runs the paper's grid on them). Each is a list of
``train --set`` items, so a row says exactly what it changes from the paper's recipe."""

from __future__ import annotations

from pccl_agent.config import RETIRED_OPTIONS

_PRECISE_INPUTS = ("task.step_scaling=goal_distance", "task.goal_error_features=true",
                   "task.goal_error_units=direction")
_PRECISE_BASE = (*_PRECISE_INPUTS, "curriculum.em=0.02")
_PLANAR_WRIST = ("task.wrist_coupling_rule=planar", "goals.wrist_coupling_rule=planar")
_ANY_POSE_IK = ("task.step_scaling=goal_distance", "task.step_gain=1.0",
                "task.goal_error_features=true", "task.goal_error_units=direction",
                "task.dense_shape=log", "task.wrist_coupling=false",
                "goals.wrist_coupling=false", "goals.top_down_fraction=0.25",
                "goals.side_fraction=0.25", "train.num_arms=10", "ddpg.hidden=[256, 256]",
                "ddpg.batch_size=256", "ddpg.updates_per_epoch=32",
                "task.ik_step_features=true")
_ANY_POSE_SPARSE_IK = tuple(item for item in _ANY_POSE_IK if item != "task.dense_shape=log")
_STANDIN_TRAINING = ("train.arm_mode=dynamic", "train.position_noise_std=0.002",
                     "train.actuation_delay_s=0.05")
ANY_POSE_ROW = "log-reward+any-pose+arms-10+hidden-256x256+batch-256x32+ik-step+gain-1+em-0.01"
"""The any-pose recipe's training: its goals (the baselines' and the SB3 peer's) and its
dense row before the aim (``ANY_POSE_AIM_ROW``)."""
ANY_POSE_AIM_ROW = ANY_POSE_ROW + "+aim-0.6"
"""The any-pose recipe's dense row: ``train --preset any-pose`` (the default)."""
_ANY_POSE_SPARSE_ROW = ("sparse-any-pose+arms-10+hidden-256x256+batch-256x32+ik-step+gain-1"
                        "+em-0.01+clip-q")
RECIPE_ROWS: dict[str, dict[str, str]] = {
    "precise": {"dense": "precise-gain-0.25+log-reward+planar-wrist",
                "sparse": "sparse-precise-gain-0.25+planar-wrist+clip-q"},
    "any-pose": {"dense": ANY_POSE_AIM_ROW, "sparse": _ANY_POSE_SPARSE_ROW + "+aim-0.6"}}
"""Per reward, the ablation row each train preset was chosen from (a test keeps the preset
and these rows identical); ``experiments --recipe NAME`` runs the paper's grid with them."""
RECIPE_REVISIONS: dict[str, int] = {"precise": 2, "any-pose": 2}
"""The revision of each recipe's rows: 1 for the first, raised by one whenever they change
(``tests/unit/test_report_recipes.py`` pins the rows of each revision). Each revision's grid has
its own name (``experiments.paper_grid``), so its records never meet another revision's: a
record is never replaced by a run of the same name, and a changed recipe would otherwise
leave its grid unable to restore or record. 'precise' revision 1 (grid
``paper-precise-1500ep``, kept as recorded) had the sparse row without the bounded TD
target; revision 2 adds it. 'any-pose' revision 2 adds the aim (``task.aim_fraction`` 0.6)
to revision 1's rows."""

ABLATIONS: dict[str, tuple[str, str, tuple[str, ...]]] = {
    "paper": ("dense", "pccl", ()),
    "normalize+quat": ("dense", "pccl", ("ddpg.normalize_inputs=true", "task.encoding=quat")),
    "her-future": ("dense", "pccl", ("replay.her_strategy=future",)),
    "cubic-action": ("dense", "pccl", ("task.action_power=3.0",)),
    "action-scale-0.1": ("dense", "pccl", ("task.action_scale=0.1",)),
    "utd-4x": ("dense", "pccl", ("ddpg.updates_per_epoch=256",)),
    "goal-error": ("dense", "pccl", ("task.goal_error_features=true",)),
    "goal-error+eps-tightest": ("dense", "pccl", ("task.goal_error_features=true",
                                                  "replay.epsilon_relabel=tightest")),
    "td3": ("dense", "pccl", ("ddpg.algorithm=td3",)),
    "sac": ("dense", "pccl", ("ddpg.algorithm=sac",)),
    "adaptive-curriculum": ("dense", "adaptive", ()),
    "eps-tightest": ("dense", "pccl", ("replay.epsilon_relabel=tightest",)),
    "normalize": ("dense", "pccl", ("ddpg.normalize_inputs=true",)),
    "her+eps-tightest": ("dense", "pccl", ("replay.her_strategy=future",
                                           "replay.epsilon_relabel=tightest")),
    "utd-4x-small-nets": ("dense", "pccl", ("ddpg.updates_per_epoch=256",
                                            "ddpg.hidden=[256, 256]")),
    "utd-4x-small-nets+goal-error+eps-tightest": (
        "dense", "pccl", ("ddpg.updates_per_epoch=256", "ddpg.hidden=[256, 256]",
                          "task.goal_error_features=true", "replay.epsilon_relabel=tightest")),
    "step-scaling": ("dense", "pccl", ("task.step_scaling=goal_distance",)),
    "direction": ("dense", "pccl", ("task.goal_error_features=true",
                                    "task.goal_error_units=direction")),
    "step-scaling+direction": ("dense", "pccl", ("task.step_scaling=goal_distance",
                                                 "task.goal_error_features=true",
                                                 "task.goal_error_units=direction")),
    "step-scaling+direction+eps-tightest": (
        "dense", "pccl", ("task.step_scaling=goal_distance", "task.goal_error_features=true",
                          "task.goal_error_units=direction", "replay.epsilon_relabel=tightest")),
    "step-scaling+direction+gain-0.5": ("dense", "pccl", ("task.step_scaling=goal_distance",
                                                          "task.goal_error_features=true",
                                                          "task.goal_error_units=direction",
                                                          "task.step_gain=0.5")),
    "step-scaling+direction+gain-0.5+td3": ("dense", "pccl", (
        "task.step_scaling=goal_distance", "task.goal_error_features=true",
        "task.goal_error_units=direction", "task.step_gain=0.5", "ddpg.algorithm=td3")),
    "step-scaling+direction+gain-0.5+normalize": ("dense", "pccl", (
        "task.step_scaling=goal_distance", "task.goal_error_features=true",
        "task.goal_error_units=direction", "task.step_gain=0.5", "ddpg.normalize_inputs=true")),
    "step-scaling+direction+utd-4x-small-nets": (
        "dense", "pccl", ("task.step_scaling=goal_distance", "task.goal_error_features=true",
                          "task.goal_error_units=direction", "ddpg.updates_per_epoch=256",
                          "ddpg.hidden=[256, 256]")),
    "sparse-step-scaling+direction+eps-tightest": (
        "sparse", "pccl", ("task.step_scaling=goal_distance", "task.goal_error_features=true",
                           "task.goal_error_units=direction",
                           "replay.epsilon_relabel=tightest")),
    "precise+eps-tightest": ("dense", "pccl", ("task.step_scaling=goal_distance",
                                               "task.goal_error_features=true",
                                               "task.goal_error_units=direction",
                                               "replay.epsilon_relabel=tightest",
                                               "curriculum.em=0.02")),
    "precise-gain-1.5": ("dense", "pccl", _PRECISE_BASE),
    "precise-gain-0.5": ("dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.5")),
    "precise-gain-0.25": ("dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25")),
    "precise-gain-0.25+free-wrist": ("dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25",
                                                       "task.wrist_coupling=false")),
    "precise-gain-0.25+em-0.01": ("dense", "pccl", (*_PRECISE_INPUTS, "curriculum.em=0.01",
                                                    "task.step_gain=0.25")),
    "precise-gain-0.25+log-reward": ("dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25",
                                                       "task.dense_shape=log")),
    "precise-gain-0.25+log-reward+free-wrist": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          "task.wrist_coupling=false")),
    "precise-gain-0.25+log-reward+em-0.01": (
        "dense", "pccl", (*_PRECISE_INPUTS, "curriculum.em=0.01", "task.step_gain=0.25",
                          "task.dense_shape=log")),
    # The paper's question (does the curriculum speed learning up?) asked of a recipe that
    # learns: the same rows at the fixed final precision from the first epoch.
    "precise-gain-0.25+log-reward+no-curriculum": (
        "dense", "none", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log")),
    "sparse-precise-gain-0.25+no-curriculum": (
        "sparse", "none", (*_PRECISE_BASE, "task.step_gain=0.25")),
    "precise-gain-0.25+log-reward+random-start-0.5": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          "train.random_start_fraction=0.5")),
    "precise-gain-0.25+log-reward+random-start-0.5+retry-0.3": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          "train.random_start_fraction=0.5",
                          "train.retry_failed_goal_fraction=0.3")),
    "precise-gain-0.25+log-reward+wrist-full": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          "task.wrist_catch_up=full")),
    # The goals the preset still misses, trained on more often (docs/benchmarks.md, 11).
    "precise-gain-0.25+log-reward+first-branch-0.2": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          "train.first_branch_goal_fraction=0.2")),
    "precise-gain-0.25+log-reward+first-branch-0.2+random-start-0.5": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          "train.first_branch_goal_fraction=0.2",
                          "train.random_start_fraction=0.5")),
    "precise-gain-0.25+log-reward+first-branch-0.2+wrist-full": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          "train.first_branch_goal_fraction=0.2", "task.wrist_catch_up=full")),
    # The coupling without the paper's jump (goal_sampler.WRIST_COUPLING_RULES): most of the
    # preset's failures are goals on, or paths across, the paper rule's first branch.
    "precise-gain-0.25+log-reward+planar-wrist": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          *_PLANAR_WRIST)),
    "precise-gain-0.25+log-reward+planar-wrist+random-start-0.5": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          *_PLANAR_WRIST, "train.random_start_fraction=0.5")),
    "sparse-precise-gain-0.25+planar-wrist": (
        "sparse", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", *_PLANAR_WRIST)),
    # The paper's baseline (DDPG at the fixed final precision) on the best recipe: the
    # preset's rows with --curriculum none (the 'precise' recipe of the paper grid).
    "precise-gain-0.25+log-reward+planar-wrist+no-curriculum": (
        "dense", "none", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          *_PLANAR_WRIST)),
    "sparse-precise-gain-0.25+planar-wrist+no-curriculum": (
        "sparse", "none", (*_PRECISE_BASE, "task.step_gain=0.25", *_PLANAR_WRIST)),
    # Sparse reaches e_m only at 5/6 of the run under the paper's decay: a shorter one
    # (absolute epochs, not scaled with --epochs) and the success-driven one.
    "sparse-precise-gain-0.25+planar-wrist+decay-500": (
        "sparse", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", *_PLANAR_WRIST,
                           "curriculum.decay_epochs=500")),
    "sparse-precise-gain-0.25+planar-wrist+adaptive": (
        "sparse", "adaptive", (*_PRECISE_BASE, "task.step_gain=0.25", *_PLANAR_WRIST)),
    "sparse-precise-gain-0.25+planar-wrist+random-start-0.5": (
        "sparse", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", *_PLANAR_WRIST,
                           "train.random_start_fraction=0.5")),
    # The precise sparse grid's seed-4 PCCL run (revision 1) learned to 0.95 by epoch 1249
    # and then collapsed to 0.27 as its mean Q passed 1, a return no policy can get: the
    # bootstrapped value bounded by it.
    "sparse-precise-gain-0.25+planar-wrist+clip-q": (
        "sparse", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", *_PLANAR_WRIST,
                           "ddpg.clip_target_q=true")),
    "sparse-precise-gain-0.25+planar-wrist+clip-q+no-curriculum": (
        "sparse", "none", (*_PRECISE_BASE, "task.step_gain=0.25", *_PLANAR_WRIST,
                           "ddpg.clip_target_q=true")),
    # The same bound on the dense preset rows (their returns are <= 1 too): whether it can
    # join --preset precise without costing the dense reward anything.
    "precise-gain-0.25+log-reward+planar-wrist+clip-q": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          *_PLANAR_WRIST, "ddpg.clip_target_q=true")),
    "precise-gain-0.25+log-reward+planar-wrist+clip-q+no-curriculum": (
        "dense", "none", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          *_PLANAR_WRIST, "ddpg.clip_target_q=true")),
    "precise-gain-0.25+normalize": ("dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25",
                                                      "ddpg.normalize_inputs=true")),
    "sparse-precise-gain-0.5": ("sparse", "pccl", (*_PRECISE_BASE, "task.step_gain=0.5")),
    "sparse-precise-gain-0.25": ("sparse", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25")),
    "sparse-precise-gain-0.25+random-start-0.5": (
        "sparse", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25",
                           "train.random_start_fraction=0.5")),
    # The dense preset on ten arms stepped together (one batched forward pass per step) and
    # with smaller networks: the update cost is most of an epoch's time (docs/benchmarks.md,
    # "Where an epoch's time goes"); whether 256x256 keeps the preset's 2 cm success.
    "precise-gain-0.25+log-reward+planar-wrist+arms-10": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          *_PLANAR_WRIST, "train.num_arms=10")),
    "precise-gain-0.25+log-reward+planar-wrist+arms-10+hidden-256x256": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          *_PLANAR_WRIST, "train.num_arms=10", "ddpg.hidden=[256, 256]")),
    "precise-gain-0.25+log-reward+planar-wrist+arms-10+hidden-128x128": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          *_PLANAR_WRIST, "train.num_arms=10", "ddpg.hidden=[128, 128]")),
    "precise-gain-0.25+log-reward+planar-wrist+arms-10+hidden-256x256+batch-256x32": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          *_PLANAR_WRIST, "train.num_arms=10", "ddpg.hidden=[256, 256]",
                          "ddpg.batch_size=256", "ddpg.updates_per_epoch=32")),
    # The damped-least-squares step towards the goal as an input, on the coupled task.
    "precise-gain-0.25+log-reward+planar-wrist+arms-10+hidden-256x256+batch-256x32"
    "+jacobian-step": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          *_PLANAR_WRIST, "train.num_arms=10", "ddpg.hidden=[256, 256]",
                          "ddpg.batch_size=256", "ddpg.updates_per_epoch=32",
                          "task.jacobian_step_features=true")),
    # The product's task: every tool pose above the table, all six joints free (goals drawn
    # uniformly in joint space with wrist_1 free too), on the dense preset's other settings:
    # where the best recipe for the coupled task stands on it.
    "precise-gain-0.25+log-reward+any-pose+arms-10": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          "task.wrist_coupling=false", "goals.wrist_coupling=false",
                          "train.num_arms=10")),
    # The same task with the arm's damped-least-squares step towards the goal as an input
    # (task.jacobian_step_features), on the faster networks of the row above it.
    "precise-gain-0.25+log-reward+any-pose+arms-10+hidden-256x256+batch-256x32+jacobian-step": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          "task.wrist_coupling=false", "goals.wrist_coupling=false",
                          "train.num_arms=10", "ddpg.hidden=[256, 256]",
                          "ddpg.batch_size=256", "ddpg.updates_per_epoch=32",
                          "task.jacobian_step_features=true")),
    # ... trained on the arm it is judged on: the dynamic arm with the stand-in's sensor noise
    # and dead time (research.grids.REAL_ROBOT_STANDIN).
    "precise-gain-0.25+log-reward+any-pose+arms-10+hidden-256x256+batch-256x32+jacobian-step"
    "+standin-training": (
        "dense", "pccl", (*_PRECISE_BASE, "task.step_gain=0.25", "task.dense_shape=log",
                          "task.wrist_coupling=false", "goals.wrist_coupling=false",
                          "train.num_arms=10", "ddpg.hidden=[256, 256]",
                          "ddpg.batch_size=256", "ddpg.updates_per_epoch=32",
                          "task.jacobian_step_features=true", "train.arm_mode=dynamic",
                          "train.position_noise_std=0.002", "train.actuation_delay_s=0.05")),
    # The product's task with grasp goals (a quarter top-down, a quarter side, the rest
    # uniform in joint space), the step to the goal's nearest closed-form IK solution as an
    # input (task.ik_step_features), the curriculum tightening to the product's 1 cm /
    # 0.01 rad, and the fine-motion step scale at gain 1: an action of 1 is then as large as
    # the pose error (rad per m + rad), so the last step can land on the goal where gain 0.25
    # needs many small ones, each a chance for a noisy reading to stop the reach short
    # (the closed-form reference: 0.80 at 1 cm on the stand-in at gain 0.25, 1.00 at 1).
    ANY_POSE_ROW: ("dense", "pccl", (*_ANY_POSE_IK, "curriculum.em=0.01")),
    # ... deployed aiming at 0.6 x epsilon (task.aim_fraction; training is unchanged): a
    # reach stops when the reading is within 6 mm / 0.006 rad and is judged at 1 cm, so the
    # stand-in's reading noise (~0.005 rad at the tool) cannot end it short of the tolerance.
    ANY_POSE_ROW + "+aim-0.6": (
        "dense", "pccl", (*_ANY_POSE_IK, "curriculum.em=0.01", "task.aim_fraction=0.6")),
    # ... learned by TD3 instead of DDPG (clipped double Q, target smoothing, delayed actor
    # updates): does it avoid the mid-run collapse one seed in twenty shows?
    ANY_POSE_ROW + "+aim-0.6+td3": (
        "dense", "pccl", (*_ANY_POSE_IK, "curriculum.em=0.01", "task.aim_fraction=0.6",
                          "ddpg.algorithm=td3")),
    # ... trained on the arm it is judged on (research.grids.REAL_ROBOT_STANDIN).
    ANY_POSE_ROW + "+standin-training": (
        "dense", "pccl", (*_ANY_POSE_IK, "curriculum.em=0.01", *_STANDIN_TRAINING)),
    # ... and rewarded on the true tool pose while the reach stops on the noisy reading
    # (train.reward_on_true_pose): only a true success pays.
    ANY_POSE_ROW + "+standin-training+true-pose-reward": (
        "dense", "pccl", (*_ANY_POSE_IK, "curriculum.em=0.01", *_STANDIN_TRAINING,
                          "train.reward_on_true_pose=true")),
    # ... with half the training episodes starting from a random reachable pose: serve
    # reaches each goal from wherever the last one left the arm.
    ANY_POSE_ROW + "+random-start-0.5": (
        "dense", "pccl", (*_ANY_POSE_IK, "curriculum.em=0.01",
                          "train.random_start_fraction=0.5")),
    ANY_POSE_ROW + "+standin-training+true-pose-reward+random-start-0.5": (
        "dense", "pccl", (*_ANY_POSE_IK, "curriculum.em=0.01", *_STANDIN_TRAINING,
                          "train.reward_on_true_pose=true",
                          "train.random_start_fraction=0.5")),
    # Its sparse twin (the paper grid's other reward): no log penalty, the bounded TD target.
    _ANY_POSE_SPARSE_ROW: (
        "sparse", "pccl", (*_ANY_POSE_SPARSE_IK, "curriculum.em=0.01", "ddpg.clip_target_q=true")),
    _ANY_POSE_SPARSE_ROW + "+aim-0.6": (
        "sparse", "pccl", (*_ANY_POSE_SPARSE_IK, "curriculum.em=0.01", "ddpg.clip_target_q=true",
                           "task.aim_fraction=0.6")),
    "sparse-paper": ("sparse", "pccl", ()),
    "sparse-her": ("sparse", "pccl", ("replay.her_strategy=future",)),
    "sparse-her+eps-tightest": ("sparse", "pccl", ("replay.her_strategy=future",
                                                   "replay.epsilon_relabel=tightest")),
}
"""Ablation rows: name -> (reward, curriculum, --set items); same seeds and goals for all."""


def retired_options_of(sets: tuple[str, ...]) -> list[str]:
    """The options of ``sets`` (``train --set`` items) that the code no longer has."""
    return [item.split("=", 1)[0] for item in sets
            if item.split("=", 1)[0] in RETIRED_OPTIONS]


RETIRED_ROWS: tuple[str, ...] = tuple(name for name, (_, _, sets) in ABLATIONS.items()
                                      if retired_options_of(sets))
"""Ablation rows that set a retired option: their results stay in the committed records;
``experiments`` cannot run them any more (config.RETIRED_AT has the code that did)."""

RECIPES = ("paper", *RECIPE_ROWS)
"""What the paper grid trains: the paper's recipe, or a preset's (``RECIPE_ROWS``)."""


def recipe_sets(recipe: str, reward: str) -> tuple[str, ...]:
    """The ``--set`` items of ``recipe`` for ``reward`` (none for the paper's own)."""
    if recipe == "paper":
        return ()
    if recipe not in RECIPE_ROWS:
        raise ValueError(f"unknown recipe '{recipe}'; known: {list(RECIPES)}")
    if reward not in RECIPE_ROWS[recipe]:
        raise ValueError(f"recipe '{recipe}' has no row for reward '{reward}'; it has "
                         f"{list(RECIPE_ROWS[recipe])}")
    return ABLATIONS[RECIPE_ROWS[recipe][reward]][2]
