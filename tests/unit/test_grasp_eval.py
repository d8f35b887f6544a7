"""research.grasp_eval: serve's reach loop on the grasp client's poses, judged on the true
tool pose; with the shipped policy on the kinematic arm every pose is reached."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from pccl_agent.research import grasp_eval


def test_the_shipped_policy_reaches_every_grasp_pose_on_the_kinematic_arm(
        tmp_path: Path) -> None:
    out = tmp_path / "grasp.json"
    assert grasp_eval.main(["--count", "3", "--arm", "kinematic", "--json", str(out)]) == 0
    report = json.loads(out.read_text())
    assert report["epsilon"] == 0.01 and report["aim_fraction"] == 0.6
    for mode in ("reset_each_goal", "chained"):
        for approach in ("top-down", "side"):
            r = report["results"][mode][approach]
            assert r["poses"] == 3 and r["reached"] == 3 == r["reached_on_readings"]


def test_on_the_standin_reached_is_judged_on_the_true_pose(untrained_run: Path,
                                                          tmp_path: Path) -> None:
    """An untrained policy at 1 mm: nothing is reached, and nothing is counted."""
    out = tmp_path / "grasp.json"
    assert grasp_eval.main(["--checkpoint", str(untrained_run), "--count", "1",
                            "--epsilon", "0.001", "--json", str(out)]) == 0
    results = json.loads(out.read_text())["results"]
    assert all(r["reached"] == 0 for mode in results.values() for r in mode.values())


@pytest.mark.parametrize("argv", [["--count", "0"], ["--epsilon", "nan"], ["--seed", "-1"],
                                  ["--checkpoint", "/no/such/run"]])
def test_bad_arguments_are_refused(argv: list[str], capsys: pytest.CaptureFixture[str]) -> None:
    assert grasp_eval.main(argv) == 2
    assert "grasp_eval:" in capsys.readouterr().err
