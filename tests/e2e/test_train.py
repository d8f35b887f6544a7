"""End-to-end: the train entry point over real DDS and in process, and its failure modes."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from pccl_agent.apps import train
from pccl_agent.replay.buffer import ReplayFolder
from pccl_agent.training.checkpoint import load_checkpoint
from pccl_agent.training.machine import source_commit
from pccl_curriculum.schedules import ScheduleConfig, epsilon_at

TINY = ["--preset", "paper", "--epochs", "3", "--eval-every", "3", "--eval-goals", "3",
        "--buffer-size", "20000", "--no-progress", "--set", "train.checkpoint_every=1"]
LOOSE = ["--e0", "0.4", "--em", "0.2", "--decay-epochs", "2"]


def run_train(*args: str, timeout: float = 240.0) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "pccl_agent.apps.train", *args],
                          capture_output=True, text=True, timeout=timeout)


def read_metrics(run_dir: Path) -> list[dict[str, str]]:
    with (run_dir / "metrics.csv").open() as fh:
        return list(csv.DictReader(fh))


@pytest.mark.ros
def test_ros_training_smoke_uses_the_curriculum_nodes_epsilon(ros_domain: int,
                                                             tmp_path: Path) -> None:
    run_dir = tmp_path / "ros"
    proc = run_train(*TINY, *LOOSE, "--run-dir", str(run_dir))
    assert proc.returncode == 0, proc.stderr[-3000:]
    rows = read_metrics(run_dir)
    assert [int(r["epoch"]) for r in rows] == [0, 1, 2]
    schedule = ScheduleConfig(kind="power", e0=0.4, em=0.2, decay_epochs=2, alpha=0.8)
    for row in rows:  # the epsilon each epoch trained with is the node's value for it
        assert float(row["epsilon"]) == epsilon_at(schedule, int(row["epoch"]))
    assert rows[-1]["eval_success"] != ""
    assert int(rows[-1]["env_steps"]) > 0
    assert load_checkpoint(run_dir / "checkpoint.pt")["epoch"] == 3
    assert (run_dir / "curriculum_node.log").exists() and (run_dir / "sim_node.log").exists()
    assert list((run_dir / "tb").glob("events.out.tfevents.*"))


@pytest.mark.ros
@pytest.mark.parametrize(("preset", "extra"), [
    ("paper", []),
    ("precise", []),  # agent-side step scaling
    ("paper", ["--set", "train.random_start_fraction=0.5"]),  # positioning moves first
    # the other ways of waiting: nodes and rollouts pinned, no polling (blocking waits)
    ("paper", ["--set", "train.pin_cpus=true", "--set", "train.lockstep_busy_poll_s=0"]),
], ids=["paper", "precise", "random-start", "pinned-blocking"])
def test_ros_and_inproc_transports_give_identical_transitions(ros_domain: int,
                                                              tmp_path: Path, preset: str,
                                                              extra: list[str]) -> None:
    common = ["--epochs", "2", "--eval-every", "2", "--eval-goals", "2", "--buffer-size",
              "5000", "--no-progress", "--set", "train.persist_replay=true", "--seed", "7",
              "--preset", preset, *extra]
    runs = {}
    for transport in ("ros", "inproc"):
        run_dir = tmp_path / transport
        proc = run_train(*common, "--transport", transport, "--run-dir", str(run_dir))
        assert proc.returncode == 0, proc.stderr[-3000:]
        runs[transport] = run_dir
    replay = {t: ReplayFolder(d / "replay").arrays() for t, d in runs.items()}
    assert len(replay["ros"]["reward"]) == len(replay["inproc"]["reward"]) > 0
    for name, ros_value in replay["ros"].items():
        assert np.array_equal(ros_value, replay["inproc"][name]), name
    agents = {t: load_checkpoint(d / "checkpoint.pt")["agent"] for t, d in runs.items()}
    for name, tensor in agents["ros"]["actor"].items():
        assert torch.equal(tensor, agents["inproc"]["actor"][name]), name
    def without_wall_time(run_dir: Path) -> list[dict[str, str]]:
        return [{k: v for k, v in row.items() if k != "wall_s"} for row in read_metrics(run_dir)]

    assert without_wall_time(runs["ros"]) == without_wall_time(runs["inproc"])


@pytest.mark.ros
def test_adaptive_curriculum_follows_training_success_on_both_transports(
        ros_domain: int, tmp_path: Path) -> None:
    from pccl_curriculum.schedules import adaptive_epsilons

    # e0 = 3.2 (m and rad): every goal is within it, so epoch 0 succeeds and the curriculum
    # must tighten; later epochs at 1.6, 0.8 ... show whether it follows the real successes.
    common = ["--epochs", "4", "--eval-every", "4", "--eval-goals", "2", "--buffer-size",
              "5000", "--no-progress", "--seed", "3", "--curriculum", "adaptive",
              "--preset", "paper",
              "--e0", "3.2", "--em", "0.1", "--set", "curriculum.adaptive_window=1",
              "--set", "curriculum.adaptive_target=0.5",
              "--set", "curriculum.adaptive_factor=0.5"]
    rows = {}
    for transport in ("ros", "inproc"):
        run_dir = tmp_path / transport
        proc = run_train(*common, "--transport", transport, "--run-dir", str(run_dir))
        assert proc.returncode == 0, proc.stderr[-3000:]
        rows[transport] = read_metrics(run_dir)
    config = ScheduleConfig(kind="adaptive", e0=3.2, em=0.1, adaptive_window=1,
                            adaptive_target=0.5, adaptive_factor=0.5)
    successes = [float(r["train_success"]) for r in rows["inproc"]]
    expected = adaptive_epsilons(config, successes)[:-1]
    for transport in ("ros", "inproc"):
        assert [float(r["epsilon"]) for r in rows[transport]] == expected.tolist(), transport
    assert expected[1] < expected[0]  # it did tighten after the all-success first epoch
    assert [r["train_success"] for r in rows["ros"]] == [r["train_success"]
                                                         for r in rows["inproc"]]


def test_malformed_yaml_is_refused_before_anything_starts(tmp_path: Path, capsys) -> None:
    bad = tmp_path / "bad.yaml"
    bad.write_text("train: [epochs: 3\n")
    assert train.main(["--config", str(bad), "--run-dir", str(tmp_path / "r")]) == 2
    err = capsys.readouterr().err
    assert "not valid YAML" in err and str(bad) in err
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize(("args", "named"), [
    (["--e0", "-1"], "e0"),
    (["--epochs", "0"], "epochs"),
    (["--set", "ddpg.gamma=1.5"], "gamma"),
    (["--set", "task.nonsense=1"], "task.nonsense"),
    (["--em", "0.5", "--e0", "0.1"], "em"),
    (["--set", "task.step_scaling=goal_distance", "--set", "replay.her_strategy=future"],
     "her_strategy"),
    (["--set", "train.lockstep_busy_poll_s=-0.001"], "lockstep_busy_poll_s"),
    (["--set", "train.lockstep_busy_poll_s=.nan"], "lockstep_busy_poll_s"),
])
def test_out_of_range_hyperparameters_name_the_field(tmp_path: Path, args: list[str],
                                                     named: str, capsys) -> None:
    assert train.main([*args, "--run-dir", str(tmp_path / "r")]) == 2
    assert named in capsys.readouterr().err
    assert not (tmp_path / "r").exists()


@pytest.mark.ros
def test_silent_arm_exits_naming_the_topic_and_leaves_a_checkpoint(ros_domain: int,
                                                                  tmp_path: Path) -> None:
    run_dir = tmp_path / "silent"
    proc = run_train(*TINY, "--attach", "--run-dir", str(run_dir),
                     "--set", "train.discovery_timeout_s=2.0", timeout=60)
    assert proc.returncode == 3, proc.stderr[-2000:]
    assert "pccl/joint_increment" in proc.stderr and "--resume" in proc.stderr
    assert load_checkpoint(run_dir / "checkpoint.pt")["epoch"] == 0


@pytest.mark.ros
def test_silent_curriculum_is_named(ros_domain: int, tmp_path: Path, node_processes) -> None:
    node_processes.start("pccl_sim_bridge.sim_node", "--ros-args", "-p", "mode:=kinematic")
    proc = run_train(*TINY, "--attach", "--run-dir", str(tmp_path / "r"),
                     "--set", "train.discovery_timeout_s=6.0", timeout=60)
    assert proc.returncode == 3, proc.stderr[-2000:]
    assert "pccl/curriculum" in proc.stderr


@pytest.mark.slow
def test_a_run_resumed_with_its_persisted_replay_ends_as_an_unbroken_run(
        tmp_path: Path) -> None:
    """What the experiment grid relies on (experiments.RESUME_SETS): stopping a run and
    resuming it (``--resume --epochs`` more) changes nothing when the replay buffer was saved
    with the checkpoint, down to the last weight, with no epoch repeated or missing; without
    it the resumed run learns from an empty buffer and differs."""
    common = ["--preset", "paper", "--eval-every", "1", "--eval-goals", "2",
              "--buffer-size", "20000", "--no-progress", "--transport", "inproc", "--seed", "5",
              "--set", "train.checkpoint_every=1", "--set", "train.tensorboard=false"]

    first_replays: dict[str, bytes] = {}

    def stopped_and_resumed(name: str, persist: bool) -> Path:
        run_dir = tmp_path / name
        first = run_train(*common, "--epochs", "1", "--run-dir", str(run_dir),
                          "--set", f"train.persist_replay={str(persist).lower()}")
        assert first.returncode == 0, first.stderr[-2000:]
        assert bool(ReplayFolder(run_dir / "replay").segments()) == persist
        if persist:  # the epoch-1 replay, for the stale-replay check below
            first_replays[name] = {p.name: p.read_bytes()
                                   for p in (run_dir / "replay").iterdir()}
        again = run_train("--resume", str(run_dir), "--epochs", "2", "--no-progress")
        assert again.returncode == 0, again.stderr[-2000:]
        return run_dir

    unbroken = tmp_path / "unbroken"
    proc = run_train(*common, "--epochs", "2", "--run-dir", str(unbroken))
    assert proc.returncode == 0, proc.stderr[-2000:]

    def final_state(run_dir: Path) -> tuple[dict, list[dict[str, str]]]:
        agent = load_checkpoint(run_dir / "checkpoint.pt")["agent"]
        rows = [{k: v for k, v in r.items() if k != "wall_s"} for r in read_metrics(run_dir)]
        return agent, rows

    def same_weights(a: dict, b: dict) -> bool:
        return all(torch.equal(a[net][k], b[net][k]) for net in ("actor", "critic")
                   for k in a[net])

    reference_agent, reference_rows = final_state(unbroken)
    assert [int(r["epoch"]) for r in reference_rows] == [0, 1]
    persisted = stopped_and_resumed("persisted", True)
    assert load_checkpoint(persisted / "checkpoint.pt")["epoch"] == 2
    persisted_agent, persisted_rows = final_state(persisted)
    assert persisted_rows == reference_rows
    assert same_weights(persisted_agent, reference_agent)
    lost = stopped_and_resumed("lost", False)
    lost_agent, _ = final_state(lost)
    assert not same_weights(lost_agent, reference_agent)

    # Each training summary says how its run got there (the report's "resumed" column).
    def resumes(run_dir: Path) -> list[dict]:
        return json.loads((run_dir / "summary.json").read_text())["resumes"]

    assert resumes(unbroken) == []
    this_code = source_commit()
    steps_at_1 = int(persisted_rows[0]["env_steps"])
    assert resumes(persisted) == [{"epoch": 1, "env_steps": steps_at_1,
                                   "replay_restored": True,
                                   "transitions_restored": steps_at_1, **this_code}]
    assert [(r["replay_restored"], r["transitions_restored"])
            for r in resumes(lost)] == [(False, 0)]

    # A replay that does not go with its checkpoint (a segment missing: deleted, or a
    # checkpoint copied from elsewhere) is refused, and the refused resume changes nothing:
    # the persisted run's epoch-2 checkpoint beside its epoch-1 replay only.
    stale = persisted
    replay_dir = stale / "replay"
    assert set(first_replays["persisted"]) < {p.name for p in replay_dir.iterdir()}
    for path in replay_dir.iterdir():
        if path.name not in first_replays["persisted"]:
            path.unlink()
    before = {p.relative_to(stale): p.read_bytes() for p in stale.rglob("*") if p.is_file()}
    refused = run_train("--resume", str(stale), "--epochs", "3", "--no-progress")
    assert refused.returncode == 2
    assert "does not go with" in refused.stderr and "are missing" in refused.stderr
    after = {p.relative_to(stale): p.read_bytes() for p in stale.rglob("*") if p.is_file()}
    assert after == before


def test_goal_distance_step_scaling_trains_and_its_replay_holds_the_scaled_steps(
        tmp_path: Path) -> None:
    """Each stored transition's joint change is step_scale(tool, goal) * action: the
    scaling happens on the agent's side, so the arm (sim or driver) just sees increments."""
    from pccl_agent.task.reach import ReachTask, TaskConfig
    from pccl_msgs_py.contract import POSITION_LIMITS

    run_dir = tmp_path / "scaled"
    proc = run_train("--preset", "paper", "--epochs", "2", "--eval-every", "2",
                     "--eval-goals", "2", "--buffer-size", "5000", "--no-progress",
                     "--transport", "inproc", "--run-dir", str(run_dir),
                     "--set", "task.step_scaling=goal_distance",
                     "--set", "task.goal_error_features=true",
                     "--set", "task.goal_error_units=direction",
                     "--set", "task.step_gain=0.2")  # scaled below pi/6 under ~2.6 m + rad
    assert proc.returncode == 0, proc.stderr[-3000:]
    data = ReplayFolder(run_dir / "replay").arrays()  # persisted by default
    size = len(data["reward"])
    task = ReachTask(TaskConfig(step_scaling="goal_distance", step_gain=0.2))
    state, next_state = data["state"][:size], data["next_state"][:size]
    tool7 = task.decode_pose(state[:, :task.goal_dim])
    scales = np.array([task.step_scale(t, d) for t, d in zip(tool7, data["desired"][:size],
                                                              strict=True)])
    change = next_state[:, task.goal_dim:] - state[:, task.goal_dim:]
    free = [0, 1, 2, 4, 5]  # wrist_1 follows the coupling
    expected = scales[:, None] * np.clip(data["action"][:size], -1, 1)[:, free]
    target = state[:, task.goal_dim:][:, free] + expected  # where unclipped steps lead
    limits = POSITION_LIMITS[free]
    inside = np.all((target > limits[:, 0]) & (target < limits[:, 1]), axis=1)
    assert inside.mean() > 0.2 and scales.min() < 0.5  # near-goal steps were scaled down
    np.testing.assert_allclose(change[inside][:, free], expected[inside], atol=2e-6)  # float32


def test_presets_resolve_below_config_flags_and_set(tmp_path: Path) -> None:
    from pccl_agent.config import PRESETS, ConfigError, preset_overrides, preset_set_items

    args = train.build_parser().parse_args(["--preset", "precise"])
    precise = train.resolve_config(args)
    assert precise.task.step_scaling == "goal_distance"
    assert precise.task.goal_error_features and precise.task.goal_error_units == "direction"
    assert precise.task.step_gain == 0.25 and precise.curriculum.em == 0.02
    assert precise.task.dense_shape == "log"
    assert precise.task.wrist_coupling_rule == precise.goals.wrist_coupling_rule == "planar"
    assert precise.train.epochs == 1500 and precise.curriculum.decay_epochs == 500
    assert precise.curriculum.e0 == 0.15  # the paper's dense start stays
    # any-pose is what train trains without flags; the paper's recipe is one flag away
    any_pose = train.resolve_config(train.build_parser().parse_args(["--preset", "any-pose"]))
    assert train.resolve_config(train.build_parser().parse_args([])).to_dict() == \
        any_pose.to_dict()
    assert not any_pose.task.wrist_coupling and not any_pose.goals.wrist_coupling
    assert any_pose.task.ik_step_features and any_pose.curriculum.em == 0.01
    assert any_pose.train.epochs == 600 and any_pose.curriculum.decay_epochs == 200
    assert any_pose.task.aim_fraction == 0.6
    paper = train.resolve_config(train.build_parser().parse_args(["--preset", "paper"]))
    assert paper.task.step_scaling == "fixed" and paper.curriculum.em == 0.05
    assert paper.train.epochs == 3000 and paper.to_dict() != precise.to_dict()
    cfg = tmp_path / "c.yaml"
    cfg.write_text("curriculum: {em: 0.03}\n")
    layered = train.resolve_config(train.build_parser().parse_args(
        ["--preset", "precise", "--config", str(cfg), "--set", "task.step_gain=2.0"]))
    assert layered.curriculum.em == 0.03 and layered.task.step_gain == 2.0
    assert layered.task.step_scaling == "goal_distance"
    # the --set form resolves to the same config, and so does the ablation row it came from
    via_set = train.resolve_config(train.build_parser().parse_args(
        ["--preset", "paper",
         *[arg for item in preset_set_items("precise") for arg in ("--set", item)]]))
    assert via_set.to_dict() == precise.to_dict()
    from pccl_agent.config import preset_epochs, scaled_decay_epochs
    from pccl_agent.research.experiments import RESUME_SETS, RunSpec
    from pccl_agent.research.recipes import ABLATIONS, RECIPE_ROWS

    for preset, rows in RECIPE_ROWS.items():
        for reward, row in rows.items():
            row_reward, curriculum, sets = ABLATIONS[row]
            assert (row_reward, curriculum) == (reward, "pccl")
            # The row as the experiment runner trains it at the preset's budget (which also
            # scales the curriculum's decay), against the preset with the same seed and dir.
            spec = RunSpec(row, reward, curriculum, seed=0, epochs=preset_epochs(preset),
                           eval_every=50, sets=sets)
            from_row = train.resolve_config(train.build_parser().parse_args(
                spec.train_args(tmp_path / "run"))).to_dict()
            from_preset = train.resolve_config(train.build_parser().parse_args(
                ["--preset", preset, "--reward", reward, "--transport", "inproc", "--seed",
                 "0", "--eval-every", "50", "--run-dir", str(tmp_path / "run"),
                 "--no-progress",  # no epochs, no decay; the runner's checkpointing
                 *[arg for item in RESUME_SETS for arg in ("--set", item)]])).to_dict()
            assert from_preset["train"]["epochs"] == preset_epochs(preset)
            # decay scaled the same way (sparse 1250 of 1500 epochs, dense 500)
            assert from_preset["curriculum"]["decay_epochs"] == scaled_decay_epochs(
                reward, preset_epochs(preset))
            if reward == "sparse":
                assert from_preset["curriculum"]["e0"] == 0.25
            # the per-reward parts: the log penalty for dense, the bounded target for sparse
            assert (from_preset["task"]["dense_shape"] == "log") == (reward == "dense")
            assert from_preset["ddpg"]["clip_target_q"] == (reward == "sparse")
            assert from_row == from_preset, row
    assert train.resolve_config(train.build_parser().parse_args(
        ["--preset", "precise", "--decay-epochs", "700"])).curriculum.decay_epochs == 700
    # SAC has no bounded target: the sparse preset's clip is refused with what to do about it
    sac = ["--preset", "precise", "--reward", "sparse", "--set", "ddpg.algorithm=sac"]
    with pytest.raises(ConfigError, match=r"add --set ddpg\.clip_target_q=false"):
        train.resolve_config(train.build_parser().parse_args(sac))
    assert train.resolve_config(train.build_parser().parse_args(
        [*sac, "--set", "ddpg.clip_target_q=false"])).ddpg.algorithm == "sac"
    assert set(PRESETS) == {"paper", "precise", "any-pose"}
    with pytest.raises(ConfigError, match="unknown preset"):
        preset_overrides("fastest")


def test_an_unknown_preset_is_refused_by_the_parser(capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        train.main(["--preset", "fastest"])
    assert exc.value.code == 2 and "fastest" in capsys.readouterr().err


def test_a_free_wrist_may_chase_the_papers_coupled_goals_but_not_the_reverse(
        tmp_path: Path, capsys) -> None:
    free = train.resolve_config(train.build_parser().parse_args(
        ["--preset", "paper", "--set", "task.wrist_coupling=false"]))
    assert not free.task.wrist_coupling and free.goals.wrist_coupling  # paper's goals
    assert train.main(["--transport", "inproc", *TINY, *LOOSE, "--run-dir",
                       str(tmp_path / "free"), "--set", "task.wrist_coupling=false"]) == 0
    assert load_checkpoint(tmp_path / "free" / "checkpoint.pt")["epoch"] == 3
    # a coupled arm cannot reach goals whose wrist_1 is free: refused before anything runs
    assert train.main(["--transport", "inproc", *TINY, "--run-dir", str(tmp_path / "bad"),
                       "--set", "goals.wrist_coupling=false"]) == 2
    err = capsys.readouterr().err
    assert "task.wrist_coupling" in err and "goals.wrist_coupling" in err
    assert not (tmp_path / "bad").exists()
