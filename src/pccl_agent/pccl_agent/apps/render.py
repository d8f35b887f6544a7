"""``render``: a picture like the paper's Fig. 1: a trained policy reaching one goal.

Runs the greedy policy of a run folder on the in-process simulator towards one goal and
renders, with MuJoCo's offscreen renderer, the initial pose, two intermediate steps and the
final step, the goal pose marked by a sphere and an RGB (x, y, z) axis triad, the tool's own
triad beside it. One PNG with the four panels side by side.

Headless machines need an OpenGL context: ``MUJOCO_GL`` defaults to ``egl`` here (Mesa's
EGL works without a display or GPU; on Debian/Ubuntu ``libegl1 libegl-mesa0``); set
``MUJOCO_GL=osmesa`` or ``glfw`` to use another backend.

Usage: python -m pccl_agent.apps.render --checkpoint runs/<run> --out docs/results/fig1.png
"""

from __future__ import annotations

import os

# Before the simulator (and so mujoco) is first imported: its GL backend is chosen then.
os.environ.setdefault("MUJOCO_GL", "egl")

import argparse
import math
import shlex
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from pccl_msgs_py.exit_codes import (
    EXIT_INTERRUPTED,
    EXIT_OK,
    EXIT_UNAVAILABLE,
    EXIT_USAGE,
    sigterm_as_interrupt,
)

EXIT_NO_GL = EXIT_UNAVAILABLE
"""No OpenGL context could be made (the shared table's 'unavailable' code)."""
COMMAND_KEY = "Comment"
"""The PNG text chunk that holds the command a figure was made by (``report`` reads it)."""


@dataclass
class Reach:
    """One recorded reach: joint angles after each step (row 0 = the reset pose)."""

    joints: np.ndarray  # (steps + 1, 6)
    goal7: np.ndarray  # (7,) position + quat xyzw
    success: bool
    final_pos_err: float
    final_orient_err: float


def record_reach(policy, arm, goal, epsilon: float) -> Reach:
    """The greedy policy's episode towards ``goal``, every joint vector kept."""
    from pccl_agent.training.rollout import reach_steps

    desired7 = np.concatenate([goal.position, goal.quat_xyzw])
    state = arm.reset()
    joints = [state.joint_positions.copy()]
    success = False
    for rec in reach_steps(policy.task, lambda obs: policy.agent.act(obs, explore=False),
                           arm, state, desired7, epsilon, policy.task.config.max_steps):
        joints.append(rec.next_state.joint_positions.copy())
        state, success = rec.next_state, rec.success
    d_pos, d_orient = (float(d) for d in policy.task.distances(policy.task.pose7(state),
                                                                desired7))
    return Reach(np.asarray(joints), desired7, success, d_pos, d_orient)


def parse_goal(text: str) -> Any:
    """'x,y,z,qx,qy,qz,qw' as a goal to reach (its joint angles unknown: NaN); ValueError
    for anything but seven finite numbers with a unit quaternion (within 1e-3)."""
    from pccl_agent.task.goals import Goal

    try:
        values = [float(v) for v in text.split(",")]
    except ValueError:
        raise ValueError(f"'{text}' is not seven comma-separated numbers") from None
    if len(values) != 7 or not all(math.isfinite(v) for v in values):
        raise ValueError(f"need seven finite numbers x,y,z,qx,qy,qz,qw, got '{text}'")
    quat = np.asarray(values[3:])
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f"the quaternion's norm is {norm:.4f}, not 1")
    return Goal(np.full(6, np.nan), np.asarray(values[:3]), quat / norm)


def frames_to_show(n_states: int) -> list[int]:
    """Indices of the initial state, two intermediate steps and the final step."""
    last = n_states - 1
    if last <= 0:
        return [0]
    picks = [0, max(1, round(last / 3)), max(1, round(2 * last / 3)), last]
    return sorted(set(picks))


def render_frames(reach: Reach, indices: list[int], width: int, height: int
                  ) -> list[np.ndarray]:
    """RGB images (height, width, 3) of the arm at ``reach.joints[i]`` for each index."""
    from pccl_agent.transports.inprocess import render_arm

    return render_arm(reach.joints[indices], reach.goal7, width, height)


def compose(images: list[np.ndarray], titles: list[str], caption: str, out: Path,
            command: str = "") -> None:
    """The panels side by side under ``caption``, as a PNG whose text chunks keep the
    caption and the ``command`` that made it (the report prints it beside the figure)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(images), figsize=(3.4 * len(images), 3.3),
                             constrained_layout=True)
    axes = np.atleast_1d(axes)
    for ax, image, title in zip(axes, images, titles, strict=True):
        ax.imshow(image)
        ax.set_title(title, fontsize=9)
        ax.axis("off")
    fig.suptitle(caption, fontsize=9)
    out.parent.mkdir(parents=True, exist_ok=True)
    metadata = {"Software": "pccl_agent.apps.render", "Description": caption}
    if command:
        metadata[COMMAND_KEY] = command
    fig.savefig(out, dpi=120, metadata=metadata)
    plt.close(fig)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="render", allow_abbrev=False, description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Exit codes: 0 written, 2 bad arguments or an unusable checkpoint/config, 3 no "
               "OpenGL context, 130 stopped by SIGINT/SIGTERM (docs/exit-codes.md).")
    p.add_argument("--checkpoint", required=True, metavar="RUN_DIR|FILE.pt",
                   help="a run folder (checkpoint.pt + config.yaml), a run record "
                        "(docs/results/runs/<grid>/<run>: policy.pt + config.yaml) or a "
                        "checkpoint file with config.yaml beside it")
    p.add_argument("--out", default="docs/results/fig1.png", help="PNG to write")
    p.add_argument("--epsilon", type=float, default=None,
                   help="precision of the reach (default: the run's e_m)")
    p.add_argument("--seed", type=int, default=0, help="goal seed (evaluation stream)")
    p.add_argument("--goal-index", type=int, default=None,
                   help="which goal of the stream (default: the first one the policy "
                        "reaches, else the first)")
    p.add_argument("--goal", metavar="X,Y,Z,QX,QY,QZ,QW", default=None,
                   help="reach this tool pose (base_link, m and a unit quaternion) instead "
                        "of one from the goal stream, e.g. a grasp pose a planner sent")
    p.add_argument("--min-steps", type=int, default=3,
                   help="prefer a reached goal that takes at least this many steps, so "
                        "the intermediate panels differ (default 3)")
    p.add_argument("--search", type=int, default=50,
                   help="goals tried when looking for a reached one (default 50)")
    p.add_argument("--size", default="480x400", metavar="WxH", help="panel size in pixels")
    return p


def main(argv: list[str] | None = None) -> int:
    """Render, turning Ctrl-C or SIGTERM into one line and the shared interrupt code.

    Returns:
        The exit status (``pccl_msgs_py.exit_codes``).
    """
    try:
        with sigterm_as_interrupt():
            return _render(argv)
    except KeyboardInterrupt:
        print("render: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED


def _render(argv: list[str] | None) -> int:
    """Parse, load, reach, render and write the PNG; the exit status."""
    args = build_parser().parse_args(argv)

    def fail(message: str, code: int = EXIT_USAGE) -> int:
        print(f"render: {message}", file=sys.stderr)
        return code

    try:
        width, height = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        return fail(f"--size must look like 480x400, got '{args.size}'")
    if not (16 <= width <= 4096 and 16 <= height <= 4096):
        return fail(f"--size must be between 16 and 4096 pixels a side, got {args.size}")
    if args.epsilon is not None and not (math.isfinite(args.epsilon) and args.epsilon > 0):
        return fail(f"--epsilon must be > 0, got {args.epsilon}")
    if args.seed < 0 or args.search < 1 or (args.goal_index is not None and args.goal_index < 0):
        return fail("--seed and --goal-index must be >= 0 and --search >= 1")
    try:
        given = None if args.goal is None else parse_goal(args.goal)
    except ValueError as exc:
        return fail(f"--goal: {exc}")

    from pccl_agent.task.goals import GoalSampler
    from pccl_agent.training.checkpoint import CheckpointError
    from pccl_agent.training.policy import load_policy
    from pccl_agent.training.trainer import EVAL_SEED_OFFSET
    from pccl_agent.transports.inprocess import inprocess_sim_config, make_inprocess_arm
    from pccl_sim_bridge.kinematics import UR5eKinematics

    try:
        policy = load_policy(args.checkpoint)
    except CheckpointError as exc:
        return fail(f"cannot load the policy: {exc}")
    epsilon = policy.config.final_precision if args.epsilon is None else args.epsilon
    kinematics = UR5eKinematics()
    sampler = GoalSampler(policy.config.goals, kinematics, seed=args.seed + EVAL_SEED_OFFSET)
    count = (args.goal_index + 1) if args.goal_index is not None else args.search
    goals = [sampler.sample() for _ in range(count)] if given is None else [given]
    arm = make_inprocess_arm(inprocess_sim_config("kinematic", seed=0), kinematics)
    try:
        if given is not None:
            index, reach = 0, record_reach(policy, arm, given, epsilon)
        elif args.goal_index is not None:
            index, reach = args.goal_index, record_reach(policy, arm, goals[-1], epsilon)
        else:
            index, reach = 0, None

            def rank(r: Reach) -> tuple[bool, bool]:
                return r.success, len(r.joints) - 1 >= args.min_steps

            for i, goal in enumerate(goals):
                candidate = record_reach(policy, arm, goal, epsilon)
                if reach is None or rank(candidate) > rank(reach):
                    index, reach = i, candidate
                if all(rank(candidate)):
                    break
    finally:
        arm.close()
    indices = frames_to_show(len(reach.joints))
    try:
        images = render_frames(reach, indices, width, height)
    except RuntimeError as exc:
        return fail(str(exc), EXIT_NO_GL)
    titles = ["initial pose" if i == 0 else f"step {i}" for i in indices]
    titles[-1] = f"final, step {indices[-1]}" if len(indices) > 1 else titles[-1]
    outcome = "reached" if reach.success else "NOT reached"
    run = policy.checkpoint_path.parent
    which = "the given goal" if given is not None else f"goal {index}"
    caption = (f"{run.parent.name}/{run.name} (epoch {policy.epoch}): {which} "
               f"{outcome} at epsilon {epsilon:g}; final error {100 * reach.final_pos_err:.1f} "
               f"cm / {reach.final_orient_err:.3f} rad. Goal: sphere + RGB axes; tool: small "
               "axes.")
    out = Path(args.out)
    argv = sys.argv[1:] if argv is None else argv
    compose(images, titles, caption, out, shlex.join(["python", "-m", "pccl_agent.apps.render",
                                                      *argv]))
    print(f"wrote {out}: {caption}")
    return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
