"""Goal sampler: seeded, above the table, inside the box, and the paper's wrist coupling."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from pccl_agent.task.goals import (
    DEFAULT_SAMPLING_LOWER,
    DEFAULT_SAMPLING_UPPER,
    GoalSampler,
    GoalSamplerConfig,
    grasp_goals,
)
from pccl_agent.task.wrist import couple_wrist, on_first_branch, paper_wrist_1
from pccl_msgs_py.contract import PAPER_INITIAL_POSE, POSITION_LIMITS
from pccl_sim_bridge.kinematics import HEIGHT_CHECK_FRAMES, UR5eKinematics

PI = math.pi
N_GOALS = 300


@pytest.fixture(scope="module")
def kin() -> UR5eKinematics:
    return UR5eKinematics()


def draw(sampler: GoalSampler, n: int = N_GOALS) -> list:
    return [sampler.sample() for _ in range(n)]


def test_same_seed_same_goals(kin: UR5eKinematics) -> None:
    a = draw(GoalSampler(kinematics=kin, seed=42), 50)
    b = draw(GoalSampler(kinematics=kin, seed=42), 50)
    for ga, gb in zip(a, b, strict=True):
        np.testing.assert_array_equal(ga.joint_positions, gb.joint_positions)
        np.testing.assert_array_equal(ga.position, gb.position)
        np.testing.assert_array_equal(ga.quat_xyzw, gb.quat_xyzw)
    c = draw(GoalSampler(kinematics=kin, seed=43), 50)
    assert not np.array_equal(a[0].joint_positions, c[0].joint_positions)


def test_default_kinematics_gives_the_same_goals(kin: UR5eKinematics) -> None:
    a = GoalSampler(seed=1).sample()
    b = GoalSampler(kinematics=kin, seed=1).sample()
    np.testing.assert_array_equal(a.joint_positions, b.joint_positions)


@pytest.mark.parametrize(("table_height", "clearance"), [(0.0, 0.05), (0.2, 0.0), (-0.1, 0.3)])
def test_goals_clear_the_table(kin: UR5eKinematics, table_height: float,
                               clearance: float) -> None:
    config = GoalSamplerConfig(table_height=table_height, min_clearance=clearance)
    sampler = GoalSampler(config, kinematics=kin, seed=7)
    floor = table_height + clearance
    for goal in draw(sampler):
        heights = kin.frame_heights(goal.joint_positions)
        assert heights.shape == (len(HEIGHT_CHECK_FRAMES),)
        assert np.all(heights >= floor), (goal.joint_positions, heights)
        assert goal.position[2] >= floor  # tool0 is one of the checked frames


def test_sampler_rejects_poses_below_the_table(kin: UR5eKinematics) -> None:
    """The check is real: without it a good share of the box would be under the table."""
    rng = np.random.default_rng(0)
    q = couple_wrist(rng.uniform(DEFAULT_SAMPLING_LOWER, DEFAULT_SAMPLING_UPPER, (500, 6)))
    sampler = GoalSampler(kinematics=kin)
    valid = np.array([sampler.is_valid(qi) for qi in q])
    assert 0.05 < 1 - valid.mean() < 0.95
    for qi in q[~valid][:20]:
        assert np.min(kin.frame_heights(qi)) < sampler.config.min_clearance


@pytest.mark.parametrize("coupling", [True, False])
def test_goals_inside_the_sampling_box(kin: UR5eKinematics, coupling: bool) -> None:
    lower = (-1.0, -2.5, -2.0, -0.5, 0.3, -3.0)
    upper = (1.0, -0.5, 2.0, 0.5, 1.2, 3.0)
    config = GoalSamplerConfig(sampling_lower=lower, sampling_upper=upper,
                               wrist_coupling=coupling)
    free = [0, 1, 2, 4, 5] if coupling else [0, 1, 2, 3, 4, 5]
    for goal in draw(GoalSampler(config, kinematics=kin, seed=3)):
        q = goal.joint_positions
        assert np.all(q[free] >= np.array(lower)[free]), q
        assert np.all(q[free] <= np.array(upper)[free]), q
        if coupling:
            assert q[3] == paper_wrist_1(q[1], q[2])  # within the limits: no clamping here
        pose = kin.fk(q)
        np.testing.assert_array_equal(goal.position, pose.position)
        np.testing.assert_array_equal(goal.quat_xyzw, pose.quat_xyzw)


def test_default_goals_are_coupled_and_spread(kin: UR5eKinematics) -> None:
    goals = draw(GoalSampler(kinematics=kin, seed=5))
    q = np.array([g.joint_positions for g in goals])
    np.testing.assert_array_equal(q[:, 3], couple_wrist(q)[:, 3])
    lower, upper = np.array(DEFAULT_SAMPLING_LOWER), np.array(DEFAULT_SAMPLING_UPPER)
    free = [0, 1, 2, 4, 5]
    assert np.all(q[:, free] >= lower[free]) and np.all(q[:, free] <= upper[free])
    # Uniform-ish: every free joint covers most of its range.
    span = q[:, free].max(axis=0) - q[:, free].min(axis=0)
    assert np.all(span >= 0.8 * (upper[free] - lower[free]))


# -- the paper's wrist coupling -------------------------------------------------------------
@pytest.mark.parametrize(("lift", "elbow", "expected", "branch"), [
    # otherwise-branch: |pi/2 + lift| + elbow < pi -> -elbow - lift
    (-PI / 2, 0.0, PI / 2, "otherwise"),
    (-1.0, 0.5, 0.5, "otherwise"),  # |0.5708| + 0.5 = 1.0708 < pi
    (-2.0, -1.0, 3.0, "otherwise"),  # 0.4292 - 1.0 < pi
    (0.0, 1.5, -1.5, "otherwise"),  # 1.5708 + 1.5 = 3.0708 < pi
    # first branch: |pi/2 + lift| + elbow >= pi -> -pi - lift
    (0.0, 2.0, -PI, "first"),  # 1.5708 + 2.0 >= pi
    (-PI, 1.6, 0.0, "first"),  # 1.5708 + 1.6 = 3.1708 >= pi
    (-0.5, 2.5, -PI + 0.5, "first"),  # 1.0708 + 2.5 >= pi
    (0.0, PI / 2, -PI, "first"),  # exactly pi: '>=' takes the first branch
])
def test_paper_wrist_1_both_branches(lift: float, elbow: float, expected: float,
                                     branch: str) -> None:
    condition = abs(PI / 2 + lift) + elbow >= PI
    assert condition == (branch == "first")
    value = paper_wrist_1(lift, elbow)
    assert isinstance(value, float)
    assert value == pytest.approx(expected, abs=1e-15)
    if branch == "otherwise":
        assert lift + elbow + value == pytest.approx(0.0, abs=1e-15)  # tool roll fixed


def test_paper_wrist_1_vectorised() -> None:
    lift = np.array([-PI / 2, 0.0, -1.0])
    elbow = np.array([0.0, 2.0, 0.5])
    out = paper_wrist_1(lift, elbow)
    assert isinstance(out, np.ndarray)
    np.testing.assert_allclose(out, [PI / 2, -PI, 0.5], atol=1e-15)


def test_paper_initial_pose_is_on_the_otherwise_branch() -> None:
    q = np.array(PAPER_INITIAL_POSE)
    lift, elbow = q[1], q[2]
    assert abs(PI / 2 + lift) + elbow < PI
    assert paper_wrist_1(lift, elbow) == q[3] == -elbow - lift
    np.testing.assert_array_equal(couple_wrist(q), q)


def test_on_first_branch_is_where_the_coupling_takes_its_first_branch(
        kin: UR5eKinematics) -> None:
    """Uncoupled draws from the box: wrist_1 = -pi - lift exactly where the predicate holds
    (the two branches agree only on a measure-zero set); ~9 % of the box is there."""
    rng = np.random.default_rng(3)
    q = rng.uniform(DEFAULT_SAMPLING_LOWER, DEFAULT_SAMPLING_UPPER, size=(20_000, 6))
    first = on_first_branch(q)
    assert first.dtype == bool and first.shape == (20_000,)
    wrist = paper_wrist_1(q[:, 1], q[:, 2])
    np.testing.assert_allclose(wrist[first], -PI - q[first, 1], atol=1e-15)
    np.testing.assert_allclose(wrist[~first], -q[~first, 2] - q[~first, 1], atol=1e-15)
    assert 0.06 < first.mean() < 0.12
    assert on_first_branch(q[0]) is bool(first[0])  # one vector: a plain bool
    assert on_first_branch(PAPER_INITIAL_POSE) is False


def test_sample_with_accept_draws_only_accepted_valid_goals(kin: UR5eKinematics) -> None:
    sampler = GoalSampler(kinematics=kin, seed=5)
    goals = [sampler.sample(accept=on_first_branch) for _ in range(40)]
    for goal in goals:
        assert on_first_branch(goal.joint_positions)
        assert sampler.is_valid(goal.joint_positions)
        pose = kin.fk(goal.joint_positions)
        np.testing.assert_allclose(goal.position, pose.position, atol=1e-12)
    assert len({tuple(g.joint_positions) for g in goals}) == 40


def test_sample_with_a_refusing_accept_names_it(kin: UR5eKinematics) -> None:
    def never(_q: np.ndarray) -> bool:
        return False

    sampler = GoalSampler(GoalSamplerConfig(max_tries=30), kinematics=kin)
    with pytest.raises(RuntimeError, match=r"no valid goal in 30 draws.*refused by never"):
        sampler.sample(accept=never)


def test_couple_wrist_sets_only_wrist_1_and_copies() -> None:
    q = np.array([0.3, -1.0, 0.5, 2.9, -0.7, 1.1])
    out = couple_wrist(q)
    assert out[3] == pytest.approx(0.5)
    np.testing.assert_array_equal(np.delete(out, 3), np.delete(q, 3))
    assert q[3] == 2.9  # input untouched
    batch = np.stack([q, np.array(PAPER_INITIAL_POSE)])
    np.testing.assert_allclose(couple_wrist(batch)[:, 3], [0.5, PI / 2])


@pytest.mark.parametrize(("lift", "elbow", "clamped"), [
    (2 * PI, 0.0, -2 * PI),  # first branch: -pi - 2pi = -3pi -> lower limit
    (-2 * PI, -3.0, 2 * PI),  # otherwise: 3 + 2pi -> upper limit
])
def test_couple_wrist_clamps_to_the_limits(lift: float, elbow: float, clamped: float) -> None:
    raw = paper_wrist_1(lift, elbow)
    assert raw < POSITION_LIMITS[3, 0] or raw > POSITION_LIMITS[3, 1]
    q = np.array([0.0, lift, elbow, 0.0, 0.0, 0.0])
    assert couple_wrist(q)[3] == clamped
    narrow = POSITION_LIMITS.copy()
    narrow[3] = [-1.0, 1.0]
    assert couple_wrist(np.array([0.0, -1.0, 0.5, 0.0, 0.0, 0.0]), narrow)[3] == 0.5
    assert couple_wrist(np.array([0.0, 0.0, 2.0, 0.0, 0.0, 0.0]), narrow)[3] == -1.0


# -- configuration -------------------------------------------------------------------------
INVALID = [
    ("sampling_lower", {"sampling_lower": (0.0,) * 5}),
    ("sampling_lower", {"sampling_lower": (0.0, float("nan"), 0.0, 0.0, 0.0, 0.0)}),
    ("sampling_upper", {"sampling_upper": (0.0,) * 7}),
    ("sampling_upper", {"sampling_upper": (float("inf"),) * 6}),
    ("sampling_lower must be <= sampling_upper",
     {"sampling_lower": (1.0,) * 6, "sampling_upper": (0.0,) * 6}),
    ("inside the joint limits", {"sampling_upper": (PI, 0.0, 3.5, PI, PI, PI)}),
    ("inside the joint limits", {"sampling_lower": (-7.0, -PI, -1.0, -PI, -PI, -PI)}),
    ("table_height", {"table_height": float("nan")}),
    ("min_clearance", {"min_clearance": float("inf")}),
    ("max_tries", {"max_tries": 0}),
]


@pytest.mark.parametrize(("text", "overrides"), INVALID,
                         ids=[f"{i}-{t.split()[0]}" for i, (t, _) in enumerate(INVALID)])
def test_invalid_config_raises(kin: UR5eKinematics, text: str, overrides: dict) -> None:
    config = dataclasses.replace(GoalSamplerConfig(), **overrides)
    with pytest.raises(ValueError, match=text):
        config.validate()
    with pytest.raises(ValueError, match=text):
        GoalSampler(config, kinematics=kin)


def test_impossible_box_raises_after_max_tries(kin: UR5eKinematics) -> None:
    config = GoalSamplerConfig(table_height=5.0, max_tries=20)  # table above the reach
    sampler = GoalSampler(config, kinematics=kin)
    with pytest.raises(RuntimeError, match="no valid goal in 20 draws"):
        sampler.sample()


def test_default_config_is_valid() -> None:
    GoalSamplerConfig().validate()


# -- top-down and side goals (the any-pose task) --------------------------------------------
def _approach_axes(goals, kinematics) -> np.ndarray:
    return np.stack([kinematics.fk(g.joint_positions).rotation[:, 2] for g in goals])


def _free_config(**fields) -> GoalSamplerConfig:
    return GoalSamplerConfig(wrist_coupling=False, **fields)


def test_top_down_goals_point_the_tool_down_and_are_reached_by_their_joints() -> None:
    kin = UR5eKinematics()
    config = _free_config(top_down_fraction=1.0)
    sampler = GoalSampler(config, kin, seed=3)
    goals = [sampler.sample() for _ in range(60)]
    axes = _approach_axes(goals, kin)
    assert np.all(axes[:, 2] <= -math.cos(config.approach_cone) + 1e-9)
    lower, upper = np.array(config.sampling_lower), np.array(config.sampling_upper)
    for g in goals:
        pose = kin.fk(g.joint_positions)
        np.testing.assert_allclose(pose.position, g.position, atol=1e-12)
        assert np.all(g.joint_positions >= lower - 1e-9)
        assert np.all(g.joint_positions <= upper + 1e-9)
        assert sampler.is_valid(g.joint_positions)


def test_side_goals_approach_horizontally_and_away_from_the_base() -> None:
    kin = UR5eKinematics()
    config = _free_config(side_fraction=1.0)
    sampler = GoalSampler(config, kin, seed=4)
    goals = [sampler.sample() for _ in range(60)]
    axes = _approach_axes(goals, kin)
    assert np.all(np.abs(axes[:, 2]) <= math.sin(config.approach_cone) + 1e-9)
    radial = np.stack([g.position[:2] / np.linalg.norm(g.position[:2]) for g in goals])
    horizontal = axes[:, :2] / np.linalg.norm(axes[:, :2], axis=1, keepdims=True)
    assert np.all(np.sum(radial * horizontal, axis=1) >= math.cos(math.pi / 4) - 1e-9)


def test_a_mix_draws_each_kind_in_its_share_and_uniform_goals_rarely_point_down() -> None:
    kin = UR5eKinematics()
    sampler = GoalSampler(_free_config(top_down_fraction=0.4, side_fraction=0.3), kin, seed=5)
    axes = _approach_axes([sampler.sample() for _ in range(300)], kin)
    down = np.mean(axes[:, 2] <= -math.cos(math.radians(15.0)) + 1e-9)
    assert 0.3 <= down <= 0.5  # 0.4 asked for (binomial SD 0.03), plus what uniform gives
    uniform = GoalSampler(_free_config(), kin, seed=5)
    plain = _approach_axes([uniform.sample() for _ in range(300)], kin)
    assert np.mean(plain[:, 2] <= -math.cos(math.radians(15.0))) < 0.1


@pytest.mark.parametrize("fields, match", [
    ({"top_down_fraction": 0.7, "side_fraction": 0.5}, "sum"),
    ({"side_fraction": -0.1}, ">= 0"),
    ({"approach_cone": 2.0}, "approach_cone"),
])
def test_bad_approach_settings_are_refused(fields: dict, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        _free_config(**fields).validate()


def test_approach_goals_need_the_wrist_coupling_off() -> None:
    with pytest.raises(ValueError, match="wrist_coupling false"):
        GoalSamplerConfig(top_down_fraction=0.5).validate()


def test_grasp_goals_are_count_top_down_then_count_side_poses_seeded() -> None:
    kin = UR5eKinematics()
    goals = grasp_goals(5, seed=2, kinematics=kin)
    assert list(goals) == ["top-down", "side"] and all(len(g) == 5 for g in goals.values())
    down, side = (_approach_axes(goals[k], kin)[:, 2] for k in ("top-down", "side"))
    cone = GoalSamplerConfig().approach_cone
    assert np.all(down <= -math.cos(cone) + 1e-9)
    assert np.all(np.abs(side) <= math.sin(cone) + 1e-9)
    again = grasp_goals(5, seed=2, kinematics=kin)
    for approach, approach_goals in goals.items():
        for a, b in zip(approach_goals, again[approach], strict=True):
            np.testing.assert_array_equal(a.joint_positions, b.joint_positions)
