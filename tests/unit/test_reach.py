"""The reach task's math: distances, success, rewards, encodings and the wrist coupling."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pccl_agent.task.reach import ReachTask, TaskConfig
from pccl_agent.task.rotations import geodesic_angle, quat_to_rpy, rpy_to_quat
from pccl_agent.task.wrist import paper_wrist_1
from pccl_msgs_py.arm import ArmState
from pccl_msgs_py.contract import MAX_STEP_RAD, PAPER_INITIAL_POSE
from pccl_sim_bridge.kinematics import UR5eKinematics

IDENTITY = np.array([0.0, 0.0, 0.0, 1.0])


def pose7(position, quat=IDENTITY) -> np.ndarray:
    return np.concatenate([np.asarray(position, float), np.asarray(quat, float)])


def quat_about_z(angle: float) -> np.ndarray:
    return np.array([0.0, 0.0, math.sin(angle / 2), math.cos(angle / 2)])


def random_quats(rng: np.random.Generator, n: int) -> np.ndarray:
    q = rng.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


# -- distances and success -----------------------------------------------------------------
def test_distances_are_euclidean_and_geodesic() -> None:
    task = ReachTask()
    d_pos, d_orient = task.distances(pose7([0.3, 0.4, 0.0]), pose7([0, 0, 0], quat_about_z(0.2)))
    assert d_pos == pytest.approx(0.5, abs=1e-15)
    assert d_orient == pytest.approx(0.2, abs=1e-12)


def test_geodesic_matches_pinocchio_log3() -> None:
    rng = np.random.default_rng(0)
    q1, q2 = random_quats(rng, 200), random_quats(rng, 200)
    for a, b, angle in zip(q1, q2, geodesic_angle(q1, q2), strict=True):
        ra = pin.Quaternion(a[3], *a[:3]).toRotationMatrix()
        rb = pin.Quaternion(b[3], *b[:3]).toRotationMatrix()
        assert angle == pytest.approx(np.linalg.norm(pin.log3(ra.T @ rb)), abs=1e-9)
    assert np.all(geodesic_angle(q1, q1) == 0.0)
    assert np.all(geodesic_angle(q1, -q1) == 0.0)  # q and -q are one rotation


def test_euler_distance_is_the_wrapped_rpy_difference() -> None:
    task = ReachTask(TaskConfig(orientation_distance="euler"))
    a = pose7([0, 0, 0], rpy_to_quat(np.array([3.1, 0.0, 0.0])))
    b = pose7([0, 0, 0], rpy_to_quat(np.array([-3.1, 0.0, 0.0])))
    _, d_orient = task.distances(a, b)
    assert d_orient == pytest.approx(2 * math.pi - 6.2, abs=1e-9)  # wrapped, not 6.2


def test_success_needs_both_distances_within_epsilon_inclusive() -> None:
    task = ReachTask()
    goal = pose7([0, 0, 0])
    _, ok = task.compute_reward(pose7([0.05, 0, 0]), goal, 0.05)
    assert bool(ok)  # <= epsilon is a success (the paper: eps >= dist)
    _, ok = task.compute_reward(pose7([0.01, 0, 0], quat_about_z(0.06)), goal, 0.05)
    assert not bool(ok)  # position fine, orientation not
    _, ok = task.compute_reward(pose7([0.06, 0, 0], quat_about_z(0.01)), goal, 0.05)
    assert not bool(ok)


# -- rewards -------------------------------------------------------------------------------
def test_dense_reward_is_one_or_the_weighted_distance() -> None:
    task = ReachTask(TaskConfig(reward="dense"))
    reward, ok = task.compute_reward(pose7([0.3, 0, 0], quat_about_z(0.1)), pose7([0, 0, 0]),
                                     0.05)
    assert not bool(ok)
    assert float(reward) == pytest.approx(-(0.5 * 0.3 + 0.5 * 0.1), abs=1e-12)
    reward, _ = task.compute_reward(pose7([0.01, 0, 0]), pose7([0, 0, 0]), 0.05)
    assert float(reward) == 1.0


def test_sparse_reward_is_one_or_the_energy_penalty() -> None:
    task = ReachTask(TaskConfig(reward="sparse"))
    reward, _ = task.compute_reward(pose7([0.3, 0, 0]), pose7([0, 0, 0]), 0.05)
    assert float(reward) == -0.02
    reward, _ = task.compute_reward(pose7([0.01, 0, 0]), pose7([0, 0, 0]), 0.05)
    assert float(reward) == 1.0


def test_log_dense_penalty_is_scale_free_and_steeper_near_the_goal() -> None:
    task = ReachTask(TaskConfig(dense_shape="log"))
    reward, ok = task.compute_reward(pose7([0.03, 0, 0]), pose7([0, 0, 0]), 0.02)
    assert not ok and float(reward) == pytest.approx(-0.5 * math.log(1 + 0.03 / 0.02))
    closer, _ = task.compute_reward(pose7([0.021, 0, 0]), pose7([0, 0, 0]), 0.02)
    linear = ReachTask()
    lin_far, _ = linear.compute_reward(pose7([0.03, 0, 0]), pose7([0, 0, 0]), 0.02)
    lin_closer, _ = linear.compute_reward(pose7([0.021, 0, 0]), pose7([0, 0, 0]), 0.02)
    assert float(closer - reward) > 20 * float(lin_closer - lin_far)  # 3 -> 2.1 cm counts
    same, _ = task.compute_reward(pose7([0.3, 0, 0]), pose7([0, 0, 0]), 0.2)
    assert float(same) == pytest.approx(float(reward))  # the same at every scale
    reward, ok = task.compute_reward(pose7([0.01, 0, 0]), pose7([0, 0, 0]), 0.02)
    assert ok and float(reward) == 1.0
    with pytest.raises(ValueError, match="dense_shape"):
        ReachTask(TaskConfig(dense_shape="quadratic"))


@pytest.mark.parametrize("reward", ["dense", "sparse", "dense-log"])
@pytest.mark.parametrize("distance", ["geodesic", "euler"])
def test_vectorized_reward_equals_the_per_step_reward(reward: str, distance: str) -> None:
    """Replay relabelling uses the batch path; rollouts the scalar one: they must agree."""
    shape = "log" if reward == "dense-log" else "linear"
    task = ReachTask(TaskConfig(reward=reward.split("-")[0], orientation_distance=distance,
                                dense_shape=shape))
    rng = np.random.default_rng(1)
    n = 300
    achieved = np.concatenate([rng.uniform(-0.1, 0.1, (n, 3)), random_quats(rng, n)], 1)
    desired = achieved.copy()
    desired[:, :3] += rng.normal(0, 0.03, (n, 3))
    desired[:, 3:] = random_quats(rng, n) * 0.02 + achieved[:, 3:]
    desired[:, 3:] /= np.linalg.norm(desired[:, 3:], axis=1, keepdims=True)
    eps = rng.uniform(0.01, 0.15, n)
    batch_r, batch_ok = task.compute_reward(achieved, desired, eps)
    assert batch_r.shape == (n,) and batch_ok.any() and not batch_ok.all()
    for i in range(n):
        r, ok = task.compute_reward(achieved[i], desired[i], eps[i])
        assert float(r) == pytest.approx(float(batch_r[i]), abs=1e-12)
        assert bool(ok) == bool(batch_ok[i])


# -- encodings -----------------------------------------------------------------------------
def test_rpy_convention_matches_pinocchio() -> None:
    rng = np.random.default_rng(2)
    for q in random_quats(rng, 200):
        rotation = pin.Quaternion(q[3], *q[:3]).toRotationMatrix()
        np.testing.assert_allclose(quat_to_rpy(q), pin.rpy.matrixToRpy(rotation), atol=1e-9)


@pytest.mark.parametrize("encoding", ["rpy", "quat"])
def test_encode_decode_round_trip_incl_gimbal_lock(encoding: str) -> None:
    task = ReachTask(TaskConfig(encoding=encoding))
    kin = UR5eKinematics()
    rng = np.random.default_rng(3)
    qs = [PAPER_INITIAL_POSE, *rng.uniform(-math.pi, math.pi, (100, 6))]
    for q in qs:  # the paper's start pose has pitch = pi/2 exactly
        pose = kin.fk(q)
        p7 = pose7(pose.position, pose.quat_xyzw)
        vec = task.encode_pose(p7)
        assert vec.shape == (task.goal_dim,)
        back = task.decode_pose(vec)
        assert geodesic_angle(back[3:], p7[3:]) < 1e-9
        np.testing.assert_array_equal(back[:3], p7[:3])


def test_observation_is_state_goal_epsilon() -> None:
    task = ReachTask()
    assert (task.state_dim, task.goal_dim, task.obs_dim) == (12, 6, 19)
    state = ArmState(np.arange(6.0), np.array([1.0, 2.0, 3.0]), IDENTITY, 1)
    state_vec = task.state_vector(state)
    np.testing.assert_array_equal(state_vec[:3], [1, 2, 3])
    np.testing.assert_array_equal(state_vec[6:], np.arange(6.0))
    obs = task.observation(state_vec, np.full(6, 7.0), 0.05)
    assert obs.shape == (19,) and obs[-1] == 0.05
    np.testing.assert_array_equal(obs[12:18], np.full(6, 7.0))


# -- actions and the wrist coupling ----------------------------------------------------------
@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-5, 5, allow_nan=False), min_size=6, max_size=6),
       st.lists(st.floats(-3.0, 3.0, allow_nan=False), min_size=6, max_size=6),
       st.booleans())
def test_increments_never_exceed_one_step(action, joints, coupled) -> None:
    task = ReachTask(TaskConfig(wrist_coupling=coupled))
    increment = task.action_to_increment(np.array(action), np.array(joints))
    assert np.all(np.abs(increment) <= MAX_STEP_RAD + 1e-12)
    if not coupled:
        np.testing.assert_allclose(increment, np.clip(action, -1, 1) * MAX_STEP_RAD)


def test_coupling_sets_wrist_1_from_shoulder_lift_and_elbow() -> None:
    task = ReachTask()
    q = np.array(PAPER_INITIAL_POSE)
    action = np.array([0.2, 0.3, -0.1, 0.9, 0.0, 0.0])  # the 4th value is ignored
    increment = task.action_to_increment(action, q)
    target = q + increment
    assert target[3] == pytest.approx(paper_wrist_1(target[1], target[2]), abs=1e-12)
    assert target[3] == pytest.approx(-target[1] - target[2], abs=1e-12)  # 'otherwise' branch
    np.testing.assert_allclose(increment[[0, 1, 2, 4, 5]],
                               action[[0, 1, 2, 4, 5]] * MAX_STEP_RAD)


def test_invalid_task_config_names_the_field() -> None:
    for kwargs, name in (({"reward": "shaped"}, "reward"),
                         ({"encoding": "euler"}, "encoding"),
                         ({"position_weight": 0.7}, "position_weight"),
                         ({"max_steps": 0}, "max_steps"),
                         ({"action_scale": 1.0}, "action_scale")):
        with pytest.raises(ValueError, match=name):
            ReachTask(TaskConfig(**kwargs))


@pytest.mark.parametrize("encoding", ["rpy", "quat"])
def test_goal_error_features_are_the_error_in_units_of_epsilon(encoding: str) -> None:
    from pccl_agent.task.rotations import rpy_to_quat

    task = ReachTask(TaskConfig(encoding=encoding, goal_error_features=True))
    plain = ReachTask(TaskConfig(encoding=encoding))
    assert task.obs_dim == plain.obs_dim + 6
    rng = np.random.default_rng(0)
    for _ in range(50):
        tool = np.concatenate([rng.uniform(-0.5, 0.5, 3), rpy_to_quat(rng.uniform(-3, 3, 3))])
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = rng.uniform(0, 0.3)
        turn = np.concatenate([axis * np.sin(angle / 2), [np.cos(angle / 2)]])
        goal_q = quat_mul(turn, tool[3:])  # the goal is the tool turned by angle about axis
        offset = rng.uniform(-0.05, 0.05, 3)
        goal = np.concatenate([tool[:3] + offset, goal_q])
        state_vec = np.concatenate([task.encode_pose(tool), rng.uniform(-1, 1, 6)])
        goal_vec = task.encode_pose(goal)
        error = task.goal_error(state_vec, goal_vec)
        np.testing.assert_allclose(error[:3], offset, atol=1e-12)
        np.testing.assert_allclose(error[3:], axis * angle, atol=1e-9)
        eps = 0.02
        obs = task.observation(state_vec, goal_vec, eps)
        np.testing.assert_array_equal(obs[:plain.obs_dim],
                                      plain.observation(state_vec, goal_vec, eps))
        np.testing.assert_allclose(obs[plain.obs_dim:], np.clip(error / eps, -20, 20))
        # success at eps is exactly "both feature norms <= 1" (geodesic distance)
        d_pos, d_orient = task.distances(tool, goal)
        assert np.linalg.norm(error[:3]) == pytest.approx(d_pos, abs=1e-12)
        assert np.linalg.norm(error[3:]) == pytest.approx(d_orient, abs=1e-9)
    batch = task.observation(np.tile(state_vec, (4, 1)), np.tile(goal_vec, (4, 1)),
                             np.full(4, 0.02))
    np.testing.assert_allclose(batch, np.tile(obs, (4, 1)))


@pytest.mark.parametrize("encoding", ["rpy", "quat"])
@pytest.mark.parametrize("units", ["epsilon", "direction"])
def test_per_step_observation_equals_the_batch_observation(encoding: str, units: str) -> None:
    """Rollouts build one observation at a time in plain floats; replay rebuilds them in
    batches with ufuncs: the two must agree, also at the goal and half a turn away."""
    from pccl_agent.task.rotations import rpy_to_quat

    task = ReachTask(TaskConfig(encoding=encoding, goal_error_features=True,
                                goal_error_units=units))
    rng = np.random.default_rng(4)
    n = 200
    tools = np.concatenate([rng.uniform(-0.5, 0.5, (n, 3)), random_quats(rng, n)], 1)
    goals = np.concatenate([rng.uniform(-0.5, 0.5, (n, 3)), random_quats(rng, n)], 1)
    goals[:20] = tools[:20]  # zero error
    goals[20:40, 3:] = -tools[20:40, 3:]  # the same rotation, other sign
    goals[40:60, 3:] = np.array([quat_mul(rpy_to_quat(np.array([np.pi, 0.0, 0.0])), q)
                                 for q in tools[40:60, 3:]])  # half a turn
    states = np.concatenate([task.encode_pose(tools), rng.uniform(-3, 3, (n, 6))], 1)
    goal_vecs = task.encode_pose(goals)
    eps = rng.uniform(0.005, 0.2, n)
    batch = task.observation(states, goal_vecs, eps)
    for i in range(n):
        np.testing.assert_allclose(task.observation(states[i], goal_vecs[i], eps[i]),
                                   batch[i], rtol=0, atol=1e-9)
    for q in random_quats(rng, 50):  # and the per-step rpy -> quaternion conversion
        rpy = quat_to_rpy(q)
        np.testing.assert_allclose(rpy_to_quat(rpy), rpy_to_quat(rpy[None])[0], atol=1e-15)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of xyzw quaternions (test helper, written independently)."""
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz])


# -- goal-distance step scaling and scale-free goal-error features --------------------------
def test_direction_features_are_the_unit_error_and_its_log_ratio_to_epsilon() -> None:
    task = ReachTask(TaskConfig(goal_error_features=True, goal_error_units="direction"))
    plain = ReachTask()
    assert task.obs_dim == plain.obs_dim + 7
    tool = pose7([0.4, 0.1, 0.3])
    state_vec = np.concatenate([task.encode_pose(tool), np.zeros(6)])
    direction = np.array([0.6, 0.0, 0.8])
    for distance in (0.5, 0.02, 0.002):  # the same direction at three scales
        goal_vec = task.encode_pose(pose7(tool[:3] + distance * direction))
        features = task.observation(state_vec, goal_vec, 0.02)[plain.obs_dim:]
        np.testing.assert_allclose(features[:6], [0.6, 0.0, 0.8, 0.0, 0.0, 0.0], atol=1e-12)
        assert features[6] == pytest.approx(math.log(distance / 0.02))
    # at the goal itself: a zero direction and the clip, never a NaN
    at_goal = task.observation(state_vec, task.encode_pose(tool), 0.02)[plain.obs_dim:]
    assert np.all(np.isfinite(at_goal)) and at_goal[6] == -20.0


def test_goal_distance_steps_shrink_with_the_error_and_stay_within_bounds() -> None:
    cfg = TaskConfig(step_scaling="goal_distance", step_gain=1.5, min_step=1e-3)
    task = ReachTask(cfg)
    goal = pose7([0.4, 0.1, 0.3])
    for offset, expected in ((0.1, 0.15), (0.01, 0.015), (1e-5, 1e-3), (2.0, MAX_STEP_RAD)):
        tool = pose7([0.4 + offset, 0.1, 0.3])
        assert task.step_scale(tool, goal) == pytest.approx(expected)
    tool = pose7([0.41, 0.1, 0.3], quat_about_z(0.02))  # d_pos 0.01 + d_orient 0.02
    assert task.step_scale(tool, goal) == pytest.approx(1.5 * 0.03)
    action = np.array([1.0, -1.0, 0.5, 0.0, -0.25, 1.0])
    increment = task.action_to_increment(action, np.zeros(6), tool, goal)
    np.testing.assert_allclose(np.delete(increment, 3), 0.045 * np.delete(action, 3))
    # the fixed (paper) scaling ignores the poses; goal_distance refuses to guess them
    fixed = ReachTask().action_to_increment(action, np.zeros(6), tool, goal)
    np.testing.assert_allclose(fixed[[0, 1, 2, 4, 5]], MAX_STEP_RAD * action[[0, 1, 2, 4, 5]])
    with pytest.raises(ValueError, match="needs the tool pose and the goal"):
        task.action_to_increment(action, np.zeros(6))


@given(action=st.lists(st.floats(-5, 5), min_size=6, max_size=6),
       offset=st.floats(0, 3), angle=st.floats(0, math.pi))
@settings(max_examples=200, deadline=None)
def test_goal_distance_increments_never_exceed_the_scaled_step(action, offset, angle) -> None:
    task = ReachTask(TaskConfig(step_scaling="goal_distance"))
    goal = pose7([0.3, 0.2, 0.4])
    tool = pose7([0.3 + offset, 0.2, 0.4], quat_about_z(angle))
    scale = task.step_scale(tool, goal)
    assert 1e-3 <= scale <= MAX_STEP_RAD
    increment = task.action_to_increment(np.array(action), np.array(PAPER_INITIAL_POSE),
                                         tool, goal)
    assert np.all(np.abs(increment) <= scale + 1e-12)


@pytest.mark.parametrize("field, value", [("step_scaling", "adaptive"), ("step_gain", 0.0),
                                          ("step_gain", float("nan")), ("min_step", 0.0),
                                          ("min_step", 1.0), ("goal_error_units", "metres")])
def test_invalid_step_scaling_fields_are_named(field: str, value) -> None:
    with pytest.raises(ValueError, match=field):
        TaskConfig(**{field: value}).validate()


def test_sparse_reward_does_not_read_the_dense_shape() -> None:
    """`--preset precise --reward sparse` keeps dense_shape=log; it must change nothing."""
    rng = np.random.default_rng(4)
    n = 200
    achieved = np.concatenate([rng.uniform(-0.1, 0.1, (n, 3)), random_quats(rng, n)], 1)
    desired = achieved.copy()
    desired[:, :3] += rng.normal(0, 0.03, (n, 3))
    eps = rng.uniform(0.01, 0.15, n)
    linear = ReachTask(TaskConfig(reward="sparse")).compute_reward(achieved, desired, eps)
    log = ReachTask(TaskConfig(reward="sparse", dense_shape="log")).compute_reward(
        achieved, desired, eps)
    assert linear[1].any() and not linear[1].all()
    np.testing.assert_array_equal(linear[0], log[0])
    np.testing.assert_array_equal(linear[1], log[1])


# -- the damped-least-squares step as an input ---------------------------------------------
def jacobian_task(step_scaling: str = "goal_distance") -> ReachTask:
    return ReachTask(TaskConfig(wrist_coupling=False, step_scaling=step_scaling,
                                step_gain=0.25, jacobian_step_features=True))


def test_jacobian_step_features_add_six_inputs_in_action_range() -> None:
    plain = ReachTask(TaskConfig(wrist_coupling=False))
    task = jacobian_task()
    assert task.obs_dim == plain.obs_dim + 6
    rng = np.random.default_rng(5)
    joints = rng.uniform(-3, 3, (50, 6))
    kin = UR5eKinematics()
    tools = np.array([np.concatenate([p.position, p.quat_xyzw])
                      for p in map(kin.fk, joints)])
    goals = np.concatenate([rng.uniform(-0.5, 0.5, (50, 3)), random_quats(rng, 50)], 1)
    states = np.concatenate([task.encode_pose(tools), joints], 1)
    batch = task.observation(states, task.encode_pose(goals), np.full(50, 0.02))
    features = batch[:, -6:]
    assert np.all(np.abs(features) <= 1.0)
    for i in range(50):  # the per-step path is the batch path
        np.testing.assert_allclose(task.observation(states[i], task.encode_pose(goals[i]),
                                                    0.02), batch[i], atol=1e-9)


def follow_feature(task: ReachTask, start: np.ndarray, desired7: np.ndarray, steps: int,
                   feature) -> tuple[np.ndarray, np.ndarray]:
    """Take ``feature(state, goal_vec)`` as the action for ``steps`` steps on the kinematic
    model (the task's own increments); the final joints and tool pose (7,)."""
    kin = UR5eKinematics()
    goal_vec = task.encode_pose(desired7)
    q = np.array(start, dtype=np.float64)
    for _ in range(steps):
        pose = kin.fk(q)
        tool7 = np.concatenate([pose.position, pose.quat_xyzw])
        action = feature(np.concatenate([task.encode_pose(tool7), q]), goal_vec)
        q = q + task.action_to_increment(action, q, tool7, desired7)
    pose = kin.fk(q)
    return q, np.concatenate([pose.position, pose.quat_xyzw])


@pytest.mark.parametrize("step_scaling", ["fixed", "goal_distance"])
def test_following_the_jacobian_step_converges_on_a_nearby_goal(step_scaling: str) -> None:
    """Taking the feature as the action (the task's own increments, the FK of the arm)
    closes a 5 cm / 0.1 rad error to under 1 mm / 1 mrad: the input says what it claims."""
    task = jacobian_task(step_scaling)
    kin = UR5eKinematics()
    start = np.array([0.2, -1.4, 1.5, -1.7, -1.5, 0.3])
    goal_pose = kin.fk(start + np.array([0.05, 0.04, -0.06, 0.05, 0.03, -0.04]))
    desired7 = np.concatenate([goal_pose.position, goal_pose.quat_xyzw])
    _, tool7 = follow_feature(task, start, desired7, 60,
                              lambda state, goal: task.observation(state, goal, 0.01)[-6:])
    d_pos, d_orient = task.distances(tool7, desired7)
    assert d_pos < 1e-3 and d_orient < 1e-3


def test_jacobian_damping_must_be_positive() -> None:
    with pytest.raises(ValueError, match="jacobian_damping"):
        TaskConfig(jacobian_damping=0.0).validate()


def test_with_the_wrist_coupled_the_step_leaves_wrist_1_to_the_coupling() -> None:
    """The coupled arm drives five joints: the step asks nothing of wrist_1 and, taken as
    the action, closes the error to a goal the coupled arm can reach."""
    from pccl_agent.task.wrist import couple_wrist

    task = ReachTask(TaskConfig(wrist_coupling=True, wrist_coupling_rule="planar",
                                step_scaling="goal_distance", step_gain=0.25,
                                jacobian_step_features=True))
    kin = UR5eKinematics()
    start = couple_wrist(np.array([0.2, -1.4, 1.5, 0.0, -1.5, 0.3]), rule="planar")
    goal_joints = couple_wrist(start + np.array([0.06, 0.05, -0.07, 0.0, 0.04, -0.05]),
                               rule="planar")
    goal_pose = kin.fk(goal_joints)
    desired7 = np.concatenate([goal_pose.position, goal_pose.quat_xyzw])
    q = start.copy()
    for _ in range(60):
        pose = kin.fk(q)
        tool7 = np.concatenate([pose.position, pose.quat_xyzw])
        state = np.concatenate([task.encode_pose(tool7), q])
        action = task.observation(state, task.encode_pose(desired7), 0.01)[-6:]
        assert abs(action[3]) < 1e-9
        q = q + task.action_to_increment(action, q, tool7, desired7)
    pose = kin.fk(q)
    d_pos, d_orient = task.distances(np.concatenate([pose.position, pose.quat_xyzw]),
                                     desired7)
    assert d_pos < 1e-3 and d_orient < 1e-3


# -- the step to the goal's nearest IK solution as an input --------------------------------
def ik_task(**fields: object) -> ReachTask:
    return ReachTask(TaskConfig(wrist_coupling=False, ik_step_features=True, **fields))


def test_ik_step_features_add_six_inputs_and_the_per_step_path_is_the_batch_path() -> None:
    plain = ReachTask(TaskConfig(wrist_coupling=False))
    task = ik_task()
    assert task.obs_dim == plain.obs_dim + 6
    both = ik_task(jacobian_step_features=True)
    assert both.obs_dim == plain.obs_dim + 12
    rng = np.random.default_rng(6)
    kin = UR5eKinematics()
    joints = rng.uniform(-3, 3, (40, 6))
    goal_joints = rng.uniform(-3, 3, (40, 6))
    tools = np.array([np.concatenate([p.position, p.quat_xyzw]) for p in map(kin.fk, joints)])
    goals = np.array([np.concatenate([p.position, p.quat_xyzw])
                      for p in map(kin.fk, goal_joints)])
    states = np.concatenate([task.encode_pose(tools), joints], 1)
    batch = task.observation(states, task.encode_pose(goals), np.full(40, 0.02))
    assert np.all(np.abs(batch[:, -6:]) <= 1.0) and np.any(batch[:, -6:] != 0.0)
    for i in range(40):
        np.testing.assert_allclose(task.observation(states[i], task.encode_pose(goals[i]),
                                                    0.02), batch[i], atol=1e-9)


def test_ik_step_is_zero_at_the_goal_and_reaches_a_far_goal() -> None:
    """Taken as the action, the input reaches a goal the damped local step cannot (wrist_3
    turned by 3 rad, wrist_2 flipped sign, a quarter turn of the base) to 0.1 mm / 0.1 mrad
    on the kinematic model, and is zero once there."""
    task = ik_task()
    kin = UR5eKinematics()
    start = np.array(PAPER_INITIAL_POSE)
    goal_joints = start + np.array([1.6, -0.3, 0.4, 0.5, -2.8, 3.0])
    goal_pose = kin.fk(goal_joints)
    desired7 = np.concatenate([goal_pose.position, goal_pose.quat_xyzw])
    goal_vec = task.encode_pose(desired7)
    q, tool7 = follow_feature(task, start, desired7, 12, task.ik_step)
    d_pos, d_orient = task.distances(tool7, desired7)
    assert d_pos < 1e-4 and d_orient < 1e-4
    state = np.concatenate([task.encode_pose(tool7), q])
    np.testing.assert_allclose(task.ik_step(state, goal_vec), 0.0, atol=1e-6)


def test_ik_step_features_need_the_free_wrist() -> None:
    with pytest.raises(ValueError, match="ik_step_features needs wrist_coupling false"):
        TaskConfig(wrist_coupling=True, ik_step_features=True).validate()


def test_state_and_goal_are_the_leading_parts_of_the_uvfa_input() -> None:
    task = ik_task(goal_error_features=True, goal_error_units="direction")
    rng = np.random.default_rng(7)
    tool = pose7(rng.normal(0, 0.3, 3), random_quats(rng, 1)[0])
    state = np.concatenate([task.encode_pose(tool), rng.uniform(-2, 2, 6)])
    goal = task.encode_pose(pose7(rng.normal(0, 0.3, 3), random_quats(rng, 1)[0]))
    got_state, got_goal = task.state_and_goal(task.observation(state, goal, 0.02))
    np.testing.assert_array_equal(got_state, state)
    np.testing.assert_array_equal(got_goal, goal)
