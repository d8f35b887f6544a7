"""``render`` (the Fig. 1 picture): which steps are shown, the recorded reach, the PNG and
the command kept in it, and every refusal with its exit code. The end-to-end render of a
trained run is in tests/e2e/test_experiments.py."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from pccl_agent.apps import render
from pccl_agent.apps.render import COMMAND_KEY, Reach, frames_to_show, record_reach
from pccl_agent.task.goals import GoalSampler
from pccl_agent.training.policy import load_policy
from pccl_msgs_py.contract import PAPER_INITIAL_POSE
from pccl_msgs_py.exit_codes import EXIT_INTERRUPTED, EXIT_UNAVAILABLE, EXIT_USAGE
from pccl_sim_bridge.inproc_arm import InProcessArm
from pccl_sim_bridge.sim_config import SimConfig


@pytest.mark.parametrize(("n", "shown"), [
    (1, [0]), (2, [0, 1]), (3, [0, 1, 2]), (4, [0, 1, 2, 3]), (5, [0, 1, 3, 4]),
    (10, [0, 3, 6, 9]), (101, [0, 33, 67, 100])])
def test_the_panels_are_the_start_two_steps_between_and_the_end(n: int, shown: list[int]
                                                                 ) -> None:
    assert frames_to_show(n) == shown


def test_render_frames_show_the_arm_and_the_goal() -> None:
    q0 = np.asarray(PAPER_INITIAL_POSE)
    joints = np.stack([q0, q0 + 0.4])
    goal = np.array([0.3, 0.3, 0.4, 0.0, 0.0, 0.0, 1.0])
    far_goal = np.array([-0.4, -0.3, 0.2, 0.0, 0.0, 0.0, 1.0])
    a, b = render.render_frames(Reach(joints, goal, False, 0.1, 0.1), [0, 1], 96, 72)
    (c,) = render.render_frames(Reach(joints, far_goal, False, 0.1, 0.1), [0], 96, 72)
    assert a.shape == (72, 96, 3) and a.dtype == np.uint8
    assert np.abs(a.astype(int) - b.astype(int)).sum() > 0  # the arm moved
    assert np.abs(a.astype(int) - c.astype(int)).sum() > 0  # the goal marker moved


def test_a_recorded_reach_keeps_every_joint_vector_from_the_reset(untrained_run: Path
                                                                  ) -> None:
    policy = load_policy(untrained_run)
    arm = InProcessArm(SimConfig(mode="kinematic"))
    goal = GoalSampler(policy.config.goals, seed=0).sample()
    reach = record_reach(policy, arm, goal, 1e-6)
    assert not reach.success and reach.joints.shape == (policy.config.task.max_steps + 1, 6)
    np.testing.assert_allclose(reach.joints[0], PAPER_INITIAL_POSE, atol=1e-12)
    np.testing.assert_array_equal(reach.goal7, np.concatenate([goal.position, goal.quat_xyzw]))
    d_pos, d_orient = policy.task.distances(policy.task.pose7(arm.step(np.zeros(6))),
                                            reach.goal7)
    assert (reach.final_pos_err, reach.final_orient_err) == (float(d_pos), float(d_orient))
    again = record_reach(policy, arm, goal, 1e-6)  # greedy, from the reset: the same reach
    np.testing.assert_array_equal(again.joints, reach.joints)


def test_the_png_keeps_its_caption_and_the_command(tmp_path: Path) -> None:
    images = [np.full((20, 30, 3), v, dtype=np.uint8) for v in (0, 128)]
    out = tmp_path / "deep" / "fig.png"
    render.compose(images, ["a", "b"], "the caption", out, "python -m x --y 1")
    with Image.open(out) as png:
        assert png.text["Description"] == "the caption"
        assert png.text[COMMAND_KEY] == "python -m x --y 1"
        assert png.text["Software"] == "pccl_agent.apps.render"
    render.compose(images[:1], ["only"], "c", tmp_path / "one.png")  # one panel, no command
    with Image.open(tmp_path / "one.png") as png:
        assert COMMAND_KEY not in png.text


@pytest.mark.parametrize(("args", "text"), [
    (("--size", "big"), "--size must look like 480x400"),
    (("--size", "8x400"), "between 16 and 4096"),
    (("--size", "480x5000"), "between 16 and 4096"),
    (("--epsilon", "-1"), "--epsilon must be > 0"),
    (("--epsilon", "nan"), "--epsilon must be > 0"),
    (("--seed", "-1"), "must be >= 0"),
    (("--goal-index", "-2"), "must be >= 0"),
    (("--search", "0"), "--search >= 1"),
])
def test_bad_arguments_exit_2_before_anything_loads(args: tuple[str, ...], text: str,
                                                    capsys: pytest.CaptureFixture[str],
                                                    tmp_path: Path) -> None:
    assert render.main(["--checkpoint", str(tmp_path), *args]) == EXIT_USAGE
    err = capsys.readouterr().err
    assert err.startswith("render: ") and text in err


def test_a_folder_without_a_policy_exits_2(capsys: pytest.CaptureFixture[str],
                                           tmp_path: Path) -> None:
    assert render.main(["--checkpoint", str(tmp_path)]) == EXIT_USAGE
    assert "render: cannot load the policy" in capsys.readouterr().err


def test_a_render_writes_the_figure_and_the_command_that_made_it(
        untrained_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "fig.png"
    argv = ["--checkpoint", str(untrained_run), "--out", str(out), "--goal-index", "1",
            "--size", "64x48", "--epsilon", "1e-6"]
    assert render.main(argv) == 0
    printed = capsys.readouterr().out
    assert printed.startswith(f"wrote {out}: ")
    assert "goal 1 NOT reached at epsilon 1e-06" in printed
    assert "(epoch 3)" in printed
    with Image.open(out) as png:
        assert png.text[COMMAND_KEY] == " ".join(["python", "-m", "pccl_agent.apps.render",
                                                  *argv])


def test_no_gl_context_exits_3(untrained_run: Path, tmp_path: Path,
                               monkeypatch: pytest.MonkeyPatch,
                               capsys: pytest.CaptureFixture[str]) -> None:
    def no_gl(*args, **kwargs):
        raise RuntimeError("no OpenGL context for offscreen rendering (test)")

    monkeypatch.setattr(render, "render_frames", no_gl)
    assert render.main(["--checkpoint", str(untrained_run), "--out", str(tmp_path / "f.png"),
                        "--goal-index", "0"]) == EXIT_UNAVAILABLE == render.EXIT_NO_GL
    assert "render: no OpenGL context" in capsys.readouterr().err
    assert not (tmp_path / "f.png").exists()


def test_an_interrupt_is_one_line_and_exit_130(monkeypatch: pytest.MonkeyPatch,
                                               capsys: pytest.CaptureFixture[str]) -> None:
    def interrupted(argv):
        raise KeyboardInterrupt

    monkeypatch.setattr(render, "_render", interrupted)
    assert render.main([]) == EXIT_INTERRUPTED == 130
    assert capsys.readouterr().err == "render: interrupted\n"
