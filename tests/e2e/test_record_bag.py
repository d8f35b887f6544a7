"""``--record-bag`` end to end: evaluate and train write rosbag2 MCAP recordings that
``rosbags`` reads back as the contract's messages, consistent with what the command printed;
a bad path is one line and exit code 2 (``viewer --bag``'s own: test_viewer_app.py)."""

from __future__ import annotations

import json
import subprocess
import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader

from pccl_agent.apps import evaluate
from pccl_msgs_py.exit_codes import EXIT_OK, EXIT_USAGE
from pccl_sim_bridge.kinematics import UR5eKinematics

RECORD = (Path(__file__).resolve().parents[2] / "docs" / "results" / "runs"
          / "paper-precise-v2-1500ep" / "dense-pccl-s0")


def run(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", *args], capture_output=True, text=True,
                          timeout=timeout)


def read(bag: Path) -> list[tuple[str, int, object]]:
    """(topic, bag time, message) of every message, read by rosbags as any tool would."""
    with AnyReader([bag]) as reader:
        return [(c.topic, t, reader.deserialize(raw, c.msgtype))
                for c, t, raw in reader.messages()]


def test_evaluate_records_an_mcap_of_its_episodes(tmp_path: Path,
                                                  capsys: pytest.CaptureFixture) -> None:
    bag = tmp_path / "eval-bag"
    rc = evaluate.main(["--checkpoint", str(RECORD), "--episodes", "2", "--ladder", "none",
                        "--json", str(tmp_path / "eval.json"), "--record-bag", str(bag)])
    assert rc == EXIT_OK
    assert f"viewer --bag {bag}" in capsys.readouterr().out
    assert len(list(bag.glob("*.mcap"))) == 1
    messages = read(bag)
    types = {topic: type(msg).__name__ for topic, _, msg in messages}
    assert types["/joint_states"] == "sensor_msgs__msg__JointState"
    assert types["/pccl/ee_pose"] == types["/pccl/goal"] == "geometry_msgs__msg__PoseStamped"
    assert types["/pccl/joint_increment"] == "sensor_msgs__msg__JointState"
    assert types["/pccl/epsilon"] == "std_msgs__msg__Float64"
    assert types["/pccl/reach_result"] == "diagnostic_msgs__msg__DiagnosticStatus"

    report = json.loads((tmp_path / "eval.json").read_text())["results"][0]
    results = [msg for topic, _, msg in messages if topic == "/pccl/reach_result"]
    values = [{kv.key: kv.value for kv in r.values} for r in results]
    assert len(results) == 2
    assert sum(v["success"] == "true" for v in values) == report["successes"]
    assert np.mean([float(v["position_error_m"]) for v in values]) == pytest.approx(
        report["mean_pos_err"], abs=1e-12)
    counts = Counter(topic for topic, _, _ in messages)
    steps = sum(int(v["steps"]) for v in values)
    assert counts["/joint_states"] == counts["/pccl/ee_pose"] == steps + 2
    assert counts["/pccl/joint_increment"] == steps

    # Each tool pose is the FK of the joint state with the same stamp, as on the contract.
    kinematics = UR5eKinematics()
    joints = {t: np.asarray(m.position) for topic, t, m in messages if topic == "/joint_states"}
    for topic, t, msg in messages:
        if topic == "/pccl/ee_pose":
            p = msg.pose.position
            assert msg.header.frame_id == "base_link"
            assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == t
            np.testing.assert_allclose([p.x, p.y, p.z], kinematics.fk(joints[t]).position,
                                       atol=1e-9)
    times = [t for _, t, _ in messages]
    assert times == sorted(times)


def test_train_records_its_evaluations_on_several_arms(tmp_path: Path) -> None:
    bag = tmp_path / "train-bag"
    proc = run("pccl_agent.apps.train", "--transport", "inproc", "--epochs", "2",
               "--eval-every", "1", "--eval-goals", "3", "--episodes-per-epoch", "2",
               "--buffer-size", "2000", "--run-dir", str(tmp_path / "run"), "--no-progress",
               "--set", "ddpg.hidden=[16,16]", "--set", "ddpg.updates_per_epoch=1",
               "--set", "train.tensorboard=false", "--set", "train.num_arms=2",
               "--record-bag", str(bag))
    assert proc.returncode == EXIT_OK, proc.stderr
    assert "recorded 6 evaluation episodes" in proc.stderr
    messages = read(bag)
    goals = [(m.pose.position.x, m.pose.position.y) for topic, _, m in messages
             if topic == "/pccl/goal"]
    assert len(goals) == 6 and goals[:3] == goals[3:]  # the same fixed goals, in order
    results = [m for topic, _, m in messages if topic == "/pccl/reach_result"]
    assert len(results) == 6


def test_a_recording_never_lands_on_another(tmp_path: Path,
                                            capsys: pytest.CaptureFixture) -> None:
    taken = tmp_path / "taken"
    taken.mkdir()
    (taken / "x").write_text("mine")
    rc = evaluate.main(["--checkpoint", str(RECORD), "--episodes", "1",
                        "--record-bag", str(taken)])
    assert rc == EXIT_USAGE
    assert capsys.readouterr().err.strip().splitlines() == [
        f"evaluate: {taken} already exists and is not an empty folder: name a new folder "
        "for the recording"]
    assert [p.name for p in taken.iterdir()] == ["x"]
