"""evaluate and load_policy: a tiny real run evaluated at a ladder of precisions, the
trainer's own evaluation reproduced, and unusable checkpoints refused with exit code 2 (a
crafted pickle included: it must not run)."""

from __future__ import annotations

import csv
import json
import math
import os
import pickle
import shutil
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from pccl_agent.apps import evaluate, train
from pccl_agent.training.checkpoint import FORMAT, CheckpointError
from pccl_agent.training.policy import PolicyError, load_policy

EPISODES = 5


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Two epochs of a small-network inproc run, evaluated every epoch on 3 goals."""
    path = tmp_path_factory.mktemp("run") / "run"
    rc = train.main(["--preset", "paper", "--transport", "inproc", "--epochs", "2",
                     "--episodes-per-epoch", "2",
                     "--eval-every", "1", "--eval-goals", "3", "--buffer-size", "2000",
                     "--run-dir", str(path), "--no-progress",
                     "--set", "ddpg.hidden=[32,32]", "--set", "ddpg.updates_per_epoch=4",
                     "--set", "train.tensorboard=false"])
    assert rc == 0
    return path


def run_eval(*args: str) -> int:
    return evaluate.main(list(args))


def test_evaluate_reports_each_precision(run_dir: Path, tmp_path: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "eval.json"
    assert run_eval("--checkpoint", str(run_dir), "--episodes", str(EPISODES),
                    "--ladder", "0.02,0.10", "--json", str(out)) == 0
    table = capsys.readouterr().out
    assert "success" in table and "*  0.0500" in table  # e_m is the headline, marked
    report = json.loads(out.read_text())
    assert report["episodes"] == EPISODES and report["epoch"] == 2
    assert report["epsilon"] == report["final_precision"] == 0.05
    assert report["arm_mode"] == "kinematic" and report["position_noise_std"] == 0.0
    rungs = report["results"]
    assert [r["epsilon"] for r in rungs] == [0.02, 0.05, 0.10]
    for r in rungs:
        assert r["episodes"] == EPISODES
        assert 0 <= r["successes"] <= EPISODES
        assert r["success_rate"] == r["successes"] / EPISODES
        for key in ("mean_pos_err", "median_pos_err"):
            assert 0.0 <= r[key] < 2.0
        for key in ("mean_orient_err", "median_orient_err"):
            assert 0.0 <= r[key] <= math.pi + 1e-9
        steps = r["mean_steps_to_success"]
        assert (steps is None) == (r["successes"] == 0)
        assert steps is None or 1 <= steps <= 100
    # One goal set serves every rung: a rung alone gives the numbers it gave in the ladder.
    assert run_eval("--checkpoint", str(run_dir), "--episodes", str(EPISODES),
                    "--epsilon", "0.1", "--ladder", "none", "--json", str(out)) == 0
    assert json.loads(out.read_text())["results"] == [rungs[2]]
    # The checkpoint file works as well as the folder; --epsilon joins the ladder.
    assert run_eval("--checkpoint", str(run_dir / "checkpoint.pt"), "--episodes", "2",
                    "--epsilon", "0.03", "--ladder", "0.02,0.1", "--json", str(out)) == 0
    again = json.loads(out.read_text())
    assert again["epsilon"] == 0.03
    assert [r["epsilon"] for r in again["results"]] == [0.02, 0.03, 0.1]


def test_evaluate_reproduces_the_trainers_evaluation(run_dir: Path, tmp_path: Path) -> None:
    """Seed, goals, arm and policy are the trainer's: its last eval row comes out again."""
    with (run_dir / "metrics.csv").open() as fh:
        last = list(csv.DictReader(fh))[-1]
    out = tmp_path / "eval.json"
    assert run_eval("--checkpoint", str(run_dir), "--episodes", "3", "--seed", "0",
                    "--ladder", "none", "--json", str(out)) == 0
    (rung,) = json.loads(out.read_text())["results"]
    assert rung["success_rate"] == pytest.approx(float(last["eval_success"]), abs=1e-12)
    assert rung["median_pos_err"] == pytest.approx(float(last["eval_pos_err"]), abs=1e-12)
    assert rung["median_orient_err"] == pytest.approx(float(last["eval_orient_err"]),
                                                      abs=1e-12)


def test_load_policy_acts_like_the_checkpointed_agent(run_dir: Path) -> None:
    policy = load_policy(run_dir)
    assert policy.epoch == 2 and policy.final_precision == 0.05
    state = torch.load(run_dir / "checkpoint.pt", weights_only=True)
    actor = state["agent"]["actor"]
    assert all(torch.equal(v, policy.agent.actor.state_dict()[k]) for k, v in actor.items())
    rng = np.random.default_rng(0)
    state_vec = rng.normal(size=policy.task.state_dim)
    goal_vec = rng.normal(size=policy.task.goal_dim)
    action = policy.act(state_vec, goal_vec, 0.05)
    assert action.shape == (6,) and np.all(np.abs(action) <= 1.0)
    obs = policy.task.observation(state_vec, goal_vec, 0.05)
    np.testing.assert_array_equal(action, policy.agent.act(obs))


class _RunsCode:
    """A pickle payload that runs a shell command when unpickled."""

    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self) -> tuple:
        return os.system, (f"touch {self.marker}",)


def _bad_checkpoint(kind: str, good: Path, target: Path, marker: Path) -> None:
    if kind == "truncated":
        data = good.read_bytes()
        target.write_bytes(data[: len(data) // 2])
    elif kind == "random-bytes":
        target.write_bytes(np.random.default_rng(0).bytes(4096))
    elif kind == "empty":
        target.write_bytes(b"")
    elif kind == "foreign-torch-file":
        torch.save({"weights": torch.zeros(3)}, target)
    elif kind == "raw-pickle-runs-code":
        target.write_bytes(pickle.dumps(_RunsCode(marker), protocol=2))
    elif kind == "torch-file-runs-code":
        torch.save({"format": FORMAT, "agent": _RunsCode(marker)}, target)
    else:
        raise AssertionError(kind)


BAD_KINDS = ("truncated", "random-bytes", "empty", "foreign-torch-file",
             "raw-pickle-runs-code", "torch-file-runs-code")


@pytest.mark.parametrize("kind", ["raw-pickle-runs-code", "torch-file-runs-code"])
def test_the_code_payload_is_live(kind: str, run_dir: Path, tmp_path: Path) -> None:
    """The attacks below are real: loaded unsafely (weights_only=False), they do run."""
    marker = tmp_path / "ran"
    _bad_checkpoint(kind, run_dir / "checkpoint.pt", tmp_path / "evil.pt", marker)
    if kind == "raw-pickle-runs-code":
        pickle.loads((tmp_path / "evil.pt").read_bytes())
    else:
        torch.load(tmp_path / "evil.pt", weights_only=False)
    assert marker.exists()


@pytest.mark.parametrize("kind", BAD_KINDS)
def test_unusable_checkpoints_exit_2(kind: str, run_dir: Path, tmp_path: Path,
                                     capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad"
    bad.mkdir()
    shutil.copy(run_dir / "config.yaml", bad / "config.yaml")
    marker = tmp_path / "pwned"
    _bad_checkpoint(kind, run_dir / "checkpoint.pt", bad / "checkpoint.pt", marker)
    assert run_eval("--checkpoint", str(bad), "--episodes", "1") == 2
    err = capsys.readouterr().err
    assert "evaluate: cannot load the policy" in err and str(bad / "checkpoint.pt") in err
    assert not marker.exists(), "loading a checkpoint ran code"
    with pytest.raises(CheckpointError):
        load_policy(bad)
    assert not marker.exists()


def test_missing_checkpoint_or_config_exit_2(run_dir: Path, tmp_path: Path,
                                             capsys: pytest.CaptureFixture[str]) -> None:
    assert run_eval("--checkpoint", str(tmp_path / "nowhere")) == 2
    assert "no checkpoint at" in capsys.readouterr().err
    lone = tmp_path / "lone"
    lone.mkdir()
    shutil.copy(run_dir / "checkpoint.pt", lone / "checkpoint.pt")
    assert run_eval("--checkpoint", str(lone)) == 2
    assert "config.yaml" in capsys.readouterr().err
    (lone / "config.yaml").write_text("task: {encoding: [oops]}\n")
    assert run_eval("--checkpoint", str(lone)) == 2
    assert "task.encoding" in capsys.readouterr().err


def test_a_network_of_another_task_is_refused(run_dir: Path, tmp_path: Path,
                                              capsys: pytest.CaptureFixture[str]) -> None:
    other = tmp_path / "other"
    other.mkdir()
    shutil.copy(run_dir / "checkpoint.pt", other / "checkpoint.pt")
    config = yaml.safe_load((run_dir / "config.yaml").read_text())
    config["task"]["encoding"] = "quat"  # one more goal and state dimension
    (other / "config.yaml").write_text(yaml.safe_dump(config))
    with pytest.raises(PolicyError, match="obs_dim"):
        load_policy(other)
    assert run_eval("--checkpoint", str(other)) == 2
    assert "another task config" in capsys.readouterr().err
    config["task"]["encoding"] = "rpy"
    config["ddpg"]["hidden"] = [64, 64]
    (other / "config.yaml").write_text(yaml.safe_dump(config))
    with pytest.raises(PolicyError, match="hidden"):
        load_policy(other)


@pytest.mark.parametrize("args", [
    ("--epsilon", "0"), ("--epsilon", "-0.05"), ("--epsilon", "nan"),
    ("--ladder", "0.02,0"), ("--ladder", "0.02,abc"), ("--episodes", "0"),
    ("--position-noise-std", "-1"), ("--seed", "-1"),
])
def test_bad_arguments_exit_2(args: tuple[str, ...], run_dir: Path,
                              capsys: pytest.CaptureFixture[str]) -> None:
    assert run_eval("--checkpoint", str(run_dir), *args) == 2
    assert capsys.readouterr().err.startswith("evaluate: ")


def test_help_explains_the_options(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exc:
        run_eval("--help")
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for flag in ("--checkpoint", "--episodes", "--epsilon", "--ladder", "--arm-mode",
                 "--position-noise-std", "--seed", "--json", "e_m"):
        assert flag in text


def test_with_sensor_noise_success_is_judged_on_the_true_pose() -> None:
    """The policy stops when it believes it is there; the verdict uses where it is."""
    from types import SimpleNamespace

    from pccl_agent.apps.evaluate import evaluate_policy
    from pccl_agent.task.goals import Goal
    from pccl_agent.task.reach import ReachTask, TaskConfig
    from pccl_msgs_py.contract import PAPER_INITIAL_POSE
    from pccl_sim_bridge.inproc_arm import InProcessArm
    from pccl_sim_bridge.kinematics import UR5eKinematics
    from pccl_sim_bridge.simulator import SimConfig

    class StandStill:  # never moves: the true error stays exactly 3 cm
        def act(self, obs, explore=False, rng=None):
            return np.zeros(6, dtype=np.float32)

    task = ReachTask(TaskConfig(wrist_coupling=False, max_steps=30))
    start = UR5eKinematics().fk(np.asarray(PAPER_INITIAL_POSE))
    goal = Goal(np.asarray(PAPER_INITIAL_POSE), start.position + np.array([0.03, 0.0, 0.0]),
                start.quat_xyzw)
    policy = SimpleNamespace(task=task, agent=StandStill())
    noisy = InProcessArm(SimConfig(mode="kinematic", position_noise_std=0.05, seed=1))
    (rung,) = evaluate_policy(policy, [goal] * 20, noisy, [0.05])
    assert rung.success_rate == 1.0  # 3 cm <= 5 cm: true successes stay successes
    (rung,) = evaluate_policy(policy, [goal] * 20, noisy, [0.02])
    assert rung.success_rate == 0.0  # never truly within 2 cm, however the readings jump
    assert rung.mean_pos_err == pytest.approx(0.03, abs=1e-9)
    np.testing.assert_allclose(noisy.true_tool_pose7()[:3], start.position, atol=1e-12)
    reported = noisy.step(np.zeros(6))
    assert np.linalg.norm(reported.ee_position - start.position) > 1e-3  # readings are noisy


def test_failure_diagnosis_accounts_for_every_goal(run_dir: Path, capsys) -> None:
    """benchmarks/diagnose_failures.py: success + at rest + moving = the goals asked for,
    and its successes agree with evaluate's on the same goal stream."""
    import importlib.util

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "diagnose_failures.py"
    spec = importlib.util.spec_from_file_location("diagnose_failures", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    assert module.main(["--checkpoint", str(run_dir), "--epsilon", "0.3", "--episodes",
                        "6"]) == 0
    rows = {line.split("|")[1].strip(): int(line.split("|")[2])
            for line in capsys.readouterr().out.splitlines()
            if line.startswith("| ") and line.split("|")[2].strip().isdigit()}
    assert sum(rows.values()) == 6 and set(rows) == {
        "success", "failed, at rest", "failed, at rest at a joint limit", "failed, still moving"}
    json_path = run_dir / "diag_eval.json"
    assert evaluate.main(["--checkpoint", str(run_dir), "--episodes", "6", "--epsilon", "0.3",
                          "--ladder", "", "--json", str(json_path)]) == 0
    results = json.loads(json_path.read_text())["results"]
    assert [r["successes"] for r in results if r["epsilon"] == 0.3] == [rows["success"]]
    assert module.main(["--checkpoint", str(run_dir), "--epsilon", "2"]) == 2


def test_failure_diagnosis_descent_tells_a_near_miss_from_an_unreachable_goal() -> None:
    """A coupled goal 0.1 rad away in joint space is reachable by local descent; a goal
    3 m from the base is not, coupled or free."""
    import importlib.util

    from pccl_agent.task.goals import GoalSampler
    from pccl_agent.task.reach import ReachTask, TaskConfig
    from pccl_sim_bridge.kinematics import UR5eKinematics

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "diagnose_failures.py"
    spec = importlib.util.spec_from_file_location("diagnose_failures", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    kinematics = UR5eKinematics()
    goal = GoalSampler(kinematics=kinematics, seed=3).sample()
    desired7 = np.concatenate([goal.position, goal.quat_xyzw])
    near = goal.joint_positions + np.array([0.1, -0.1, 0.1, 0.0, 0.1, -0.1])
    far7 = desired7.copy()
    far7[:3] = [3.0, 0.0, 0.5]
    for coupled in (True, False):
        task = ReachTask(TaskConfig(wrist_coupling=coupled))
        assert module.descent_reaches(kinematics, task, near, desired7, 0.01)
        assert not module.descent_reaches(kinematics, task, near, far7, 0.01)


def test_failure_diagnosis_counts_branch_crossings_and_wrist_lag() -> None:
    """A path that steps the elbow across the first-branch boundary and back crosses it
    twice; a wrist on its coupled angle lags by 0, one 0.3 rad off by 0.3."""
    import importlib.util

    from pccl_agent.task.wrist import couple_wrist, on_first_branch

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "diagnose_failures.py"
    spec = importlib.util.spec_from_file_location("diagnose_failures", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    lift = -0.8
    boundary = np.pi - abs(np.pi / 2 + lift)  # the elbow angle where the branch flips
    joints = couple_wrist(np.array([[0.0, lift, e, 0.0, 0.0, 0.0]
                                    for e in (boundary - 0.1, boundary + 0.1,
                                              boundary - 0.1, boundary - 0.2)]))
    assert on_first_branch(joints).tolist() == [False, True, False, False]
    assert module.branch_crossings(joints) == 2
    np.testing.assert_allclose(module.wrist_lag(joints), 0.0, atol=1e-12)
    joints[2, 3] += 0.3
    assert module.wrist_lag(joints)[2] == pytest.approx(0.3)
