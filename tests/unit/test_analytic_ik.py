"""Closed-form UR5e IK (analytic_ik) against the project's own FK (Pinocchio, shipped URDF).

Round trip FK -> IK -> FK on random joint vectors and on the 50 reference vectors: every
returned solution must reach the pose, and the joint vector we started from must be among
them (modulo 2pi). Singular configurations must give finite, de-duplicated answers; an
unreachable pose none; bad inputs a ValueError. ``ur_analytic_ik`` (UR's DH in C++) gives an
independent count of solutions.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest
import ur_analytic_ik

from pccl_msgs_py.contract import JOINT_NAMES, POSITION_LIMITS
from pccl_sim_bridge.analytic_ik import (
    DH_D,
    BranchCache,
    fk_dh,
    ik_branches,
    ik_solutions,
    ik_within_limits,
    nearest_ik_within_limits,
    quat_xyzw_to_matrix,
    wrap_to_pi,
)
from pccl_sim_bridge.kinematics import UR5eKinematics

REFERENCE_CSV = Path(__file__).parents[1] / "data" / "ur5e_fk_reference.csv"
POSE_TOL = 1e-9
"""Position error (m) and rotation-matrix difference (Frobenius norm) a solution may have."""
JOINT_TOL = 1e-6
"""How close (rad, modulo 2pi) the original joints must be found. Looser than POSE_TOL on
purpose: near the elbow/shoulder double roots the angles are only defined to ~sqrt(eps)
(acos of an argument at +-1); the pose itself stays exact."""
RZ_PI = np.diag([-1.0, -1.0, 1.0, 1.0])
"""DH/REP-199 ``base`` in ``base_link`` (the offset analytic_ik documents)."""


@pytest.fixture(scope="module")
def kin() -> UR5eKinematics:
    return UR5eKinematics()


def random_q(n: int, seed: int) -> np.ndarray:
    """Joint vectors (n, 6) uniform inside the contract's limits."""
    rng = np.random.default_rng(seed)
    return rng.uniform(POSITION_LIMITS[:, 0], POSITION_LIMITS[:, 1], size=(n, 6))


def pose_errors(kin: UR5eKinematics, sols: np.ndarray, position: np.ndarray,
                rotation: np.ndarray) -> np.ndarray:
    """(k, 2) Pinocchio FK errors of each solution: position norm (m), rotation diff norm."""
    out = np.empty((len(sols), 2))
    for i, q in enumerate(sols):
        pose = kin.fk(q)
        out[i] = (np.linalg.norm(pose.position - position),
                  np.linalg.norm(pose.rotation - rotation))
    return out


def joint_distance(sols: np.ndarray, q: np.ndarray) -> float:
    """Smallest max-joint distance (rad, modulo 2pi) from ``q`` to a row of ``sols``."""
    if len(sols) == 0:
        return math.inf
    return float(np.abs(wrap_to_pi(sols - q)).max(axis=1).min())


def assert_within(sols: np.ndarray, limits: np.ndarray = POSITION_LIMITS) -> None:
    assert np.all(sols >= limits[:, 0]) and np.all(sols <= limits[:, 1]), sols


def load_reference() -> list[dict[str, float | str]]:
    with REFERENCE_CSV.open() as fh:
        lines = [line for line in fh if not line.startswith("#")]
    return [{k: (v if k == "label" else float(v)) for k, v in row.items()}
            for row in csv.DictReader(lines)]


REFERENCE = load_reference()


def test_dh_fk_matches_pinocchio(kin: UR5eKinematics) -> None:
    """The IK's own forward model (with the measured frame offsets) is the project's FK."""
    qs = random_q(500, seed=11)
    t = fk_dh(qs)
    for q, ti in zip(qs, t, strict=True):
        pose = kin.fk(q)
        assert np.abs(ti[:3, 3] - pose.position).max() < 1e-12
        assert np.abs(ti[:3, :3] - pose.rotation).max() < 1e-12


def test_random_round_trip(kin: UR5eKinematics) -> None:
    max_pos = max_rot = max_joint = 0.0
    for q in random_q(500, seed=20250614):
        pose = kin.fk(q)
        sols = ik_solutions(pose.position, pose.quat_xyzw)
        assert sols.ndim == 2 and sols.shape[1] == 6 and 1 <= len(sols) <= 8, (q, sols.shape)
        assert np.all(np.isfinite(sols))
        assert np.all(sols > -math.pi) and np.all(sols <= math.pi)  # principal values
        err = pose_errors(kin, sols, pose.position, pose.rotation)
        max_pos, max_rot = max(max_pos, err[:, 0].max()), max(max_rot, err[:, 1].max())
        dist = joint_distance(sols, q)
        max_joint = max(max_joint, dist)
        assert dist < JOINT_TOL, (q, sols)

        within = ik_within_limits(pose.position, pose.quat_xyzw)
        assert len(within) == len(sols)
        assert_within(within)
        nearest = ik_within_limits(pose.position, pose.quat_xyzw, nearest_to=q)
        assert_within(nearest)
        assert np.abs(nearest[0] - q).max() < JOINT_TOL, (q, nearest[0])  # exact, not mod 2pi
    assert max_pos <= POSE_TOL and max_rot <= POSE_TOL, (max_pos, max_rot)
    assert max_joint < JOINT_TOL


def test_solution_count_matches_ur_analytic_ik(kin: UR5eKinematics) -> None:
    """An independent closed form (UR's DH, pose in DH base) finds as many solutions."""
    for q in random_q(300, seed=5):
        pose = kin.fk(q)
        t_bl = np.eye(4)
        t_bl[:3, :3], t_bl[:3, 3] = pose.rotation, pose.position
        ref = ur_analytic_ik.ur5e.inverse_kinematics(RZ_PI @ t_bl)
        assert len(ik_solutions(pose.position, pose.quat_xyzw)) == len(ref), q


@pytest.mark.parametrize("row", REFERENCE, ids=[str(r["label"]) for r in REFERENCE])
def test_reference_vectors_solve(kin: UR5eKinematics, row: dict) -> None:
    q = np.array([row[name] for name in JOINT_NAMES])
    position = np.array([row["x_bl"], row["y_bl"], row["z_bl"]])
    quat = np.array([row[f"q{c}_bl"] for c in "xyzw"])
    sols = ik_solutions(position, quat, wrist_3_if_singular=q[5])
    assert 1 <= len(sols) <= 8
    err = pose_errors(kin, sols, position, quat_xyzw_to_matrix(quat))
    assert err.max() <= POSE_TOL, err
    assert joint_distance(sols, q) < JOINT_TOL, (q, sols)


SINGULAR = {
    "wrist_2_zero": [0.3, -1.0, 1.2, -0.5, 0.0, 0.7],
    "wrist_2_pi": [0.3, -1.0, 1.2, -0.5, math.pi, 0.7],
    "wrist_2_tiny": [0.3, -1.0, 1.2, -0.5, 1e-12, 0.7],
    "elbow_straight": [0.3, -1.0, 0.0, -0.5, 1.0, 0.7],
    "elbow_folded": [0.3, -1.0, math.pi, -0.5, 1.0, 0.7],
    "wrist_centre_over_shoulder": [0.4, -math.pi / 2, 0.0, -1.0, 0.8, 0.3],
    "upright_all_three": [-math.pi / 2, -math.pi / 2, 0.0, -math.pi / 2, 0.0, 0.0],
    "elbow_and_wrist": [0.3, -1.0, 0.0, -0.5, 0.0, -2.5],
}


@pytest.mark.parametrize("q", list(SINGULAR.values()), ids=list(SINGULAR))
def test_singular_configurations_give_finite_unique_solutions(kin: UR5eKinematics,
                                                              q: list[float]) -> None:
    q = np.array(q)
    pose = kin.fk(q)
    sols = ik_solutions(pose.position, pose.quat_xyzw)
    assert 1 <= len(sols) < 8 and np.all(np.isfinite(sols))
    err = pose_errors(kin, sols, pose.position, pose.rotation)
    assert err.max() <= POSE_TOL, err
    pairwise = np.abs(wrap_to_pi(sols[:, None] - sols[None])).max(axis=-1)
    assert np.all(pairwise[~np.eye(len(sols), dtype=bool)] > 1e-9)  # double roots once
    # With a reference, wrist_3 at the wrist singularity comes from it: the start is found.
    nearest = ik_within_limits(pose.position, pose.quat_xyzw, nearest_to=q)
    assert_within(nearest)
    assert np.abs(nearest[0] - q).max() < JOINT_TOL, (q, nearest)


def test_wrist_singularity_uses_the_given_wrist_3(kin: UR5eKinematics) -> None:
    q = np.array(SINGULAR["wrist_2_zero"])
    pose = kin.fk(q)
    for wrist_3 in (0.0, 1.0, -2.0):
        sols = ik_solutions(pose.position, pose.quat_xyzw, wrist_3_if_singular=wrist_3)
        singular = np.abs(np.sin(sols[:, 4])) < 1e-9
        assert singular.any() and np.allclose(sols[singular, 5], wrist_3)
        assert pose_errors(kin, sols, pose.position, pose.rotation).max() <= POSE_TOL


@pytest.mark.parametrize("position", [[2.0, 0.0, 0.5], [0.0, -2.0, 0.0], [0.0, 0.0, 1.5]])
def test_unreachable_pose_gives_no_solution(position: list[float]) -> None:
    quat = np.array([0.0, 0.0, 0.0, 1.0])
    assert ik_solutions(np.array(position), quat).shape == (0, 6)
    assert ik_within_limits(np.array(position), quat, nearest_to=np.zeros(6)).shape == (0, 6)


def test_wrist_centre_on_the_shoulder_axis_is_unreachable() -> None:
    """The wrist centre is always d4 off the pan axis: on the axis there is no solution."""
    quat = np.array([0.3, -0.2, 0.5, 0.6]) / np.linalg.norm([0.3, -0.2, 0.5, 0.6])
    position = np.array([0.0, 0.0, 0.4]) + DH_D[5] * quat_xyzw_to_matrix(quat)[:, 2]
    assert ik_solutions(position, quat).shape == (0, 6)


def test_quaternion_sign_does_not_matter(kin: UR5eKinematics) -> None:
    pose = kin.fk(random_q(1, seed=3)[0])
    np.testing.assert_array_equal(ik_solutions(pose.position, pose.quat_xyzw),
                                  ik_solutions(pose.position, -pose.quat_xyzw))


def test_within_limits_respects_narrow_limits(kin: UR5eKinematics) -> None:
    limits = np.array(POSITION_LIMITS)
    limits[0] = (0.0, math.pi)  # shoulder_pan: one half-turn only
    limits[2] = (0.0, math.pi)  # elbow: one sign only
    for q in random_q(50, seed=8):
        pose = kin.fk(q)
        all_sols = ik_solutions(pose.position, pose.quat_xyzw)
        within = ik_within_limits(pose.position, pose.quat_xyzw, nearest_to=q, limits=limits)
        assert_within(within, limits)
        for row in within:  # a representative of a real solution, nothing invented
            assert joint_distance(all_sols, row) < 1e-12
        turn = np.mod(all_sols[:, [0, 2]], 2 * math.pi)  # where in [0, 2pi) each sits
        fits = (turn <= math.pi + 1e-9) | (turn >= 2 * math.pi - 1e-9)
        assert len(within) == int(fits.all(axis=1).sum())


def test_nearest_to_picks_the_nearest_2pi_equivalent(kin: UR5eKinematics) -> None:
    q = np.array([-5.0, 4.0, 2.5, -6.0, 5.5, -4.5])  # outside (-pi, pi] where allowed
    pose = kin.fk(q)
    assert joint_distance(ik_solutions(pose.position, pose.quat_xyzw), q) < JOINT_TOL
    nearest = ik_within_limits(pose.position, pose.quat_xyzw, nearest_to=q)
    np.testing.assert_allclose(nearest[0], q, atol=JOINT_TOL)
    dist = np.abs(nearest - q).max(axis=1)
    assert np.all(np.diff(dist) >= 0)  # nearest first


GOOD_POS = np.array([0.4, 0.2, 0.3])
GOOD_QUAT = np.array([0.0, 1.0, 0.0, 0.0])


@pytest.mark.parametrize(("position", "quat", "match"), [
    ([np.nan, 0.2, 0.3], GOOD_QUAT, "position has non-finite"),
    ([np.inf, 0.2, 0.3], GOOD_QUAT, "position has non-finite"),
    (GOOD_POS, [0.0, np.nan, 0.0, 0.0], "quat_xyzw has non-finite"),
    ([0.4, 0.2], GOOD_QUAT, r"position must have shape \(3,\)"),
    ([[0.4, 0.2, 0.3]], GOOD_QUAT, r"position must have shape \(3,\)"),
    (GOOD_POS, [0.0, 1.0, 0.0], r"quat_xyzw must have shape \(4,\)"),
    (GOOD_POS, [0.0, 2.0, 0.0, 0.0], "unit quaternion"),
    (GOOD_POS, [0.0, 0.0, 0.0, 0.0], "unit quaternion"),
])
def test_bad_inputs_raise(position: object, quat: object, match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ik_solutions(np.asarray(position, dtype=float), np.asarray(quat, dtype=float))
    with pytest.raises(ValueError, match=match):
        ik_within_limits(np.asarray(position, dtype=float), np.asarray(quat, dtype=float))


@pytest.mark.parametrize(("nearest_to", "limits", "match"), [
    (np.zeros(5), POSITION_LIMITS, "nearest_to must be"),
    (np.full(6, np.nan), POSITION_LIMITS, "nearest_to must be"),
    (None, np.zeros((6, 3)), "limits must be"),
])
def test_bad_reference_or_limits_raise(nearest_to: np.ndarray | None, limits: np.ndarray,
                                       match: str) -> None:
    with pytest.raises(ValueError, match=match):
        ik_within_limits(GOOD_POS, GOOD_QUAT, nearest_to=nearest_to, limits=limits)


# -- the batched form ----------------------------------------------------------------------
def poses_of(kin: UR5eKinematics, q: np.ndarray) -> np.ndarray:
    """tool0 poses (n, 4, 4) of joint vectors q (n, 6), by Pinocchio."""
    out = np.tile(np.eye(4), (len(q), 1, 1))
    for i, pose in enumerate(map(kin.fk, q)):
        out[i, :3, :3] = quat_xyzw_to_matrix(pose.quat_xyzw)
        out[i, :3, 3] = pose.position
    return out


def test_batched_branches_are_the_single_pose_solutions(kin: UR5eKinematics) -> None:
    """ik_branches over a batch gives, pose by pose, exactly ik_solutions' rows (before
    double roots are merged), in the same order."""
    q = random_q(200, seed=11)
    poses = poses_of(kin, q)
    branches, exists = ik_branches(poses, np.zeros(len(q)))
    assert branches.shape == (200, 8, 6) and exists.shape == (200, 8)
    for i in range(len(q)):
        pose = kin.fk(q[i])
        single = ik_solutions(pose.position, pose.quat_xyzw)
        mine = branches[i][exists[i]]
        assert len(mine) >= len(single) > 0
        for row in single:  # every single-pose solution is a branch of the batch
            assert np.min(np.abs(wrap_to_pi(mine - row)).max(axis=1)) < 1e-12


def test_batched_nearest_is_the_single_pose_nearest(kin: UR5eKinematics) -> None:
    q = random_q(200, seed=12)
    reference = random_q(200, seed=13)
    target, found = nearest_ik_within_limits(poses_of(kin, q), reference)
    assert found.all()
    for i in range(len(q)):
        pose = kin.fk(q[i])
        single = ik_within_limits(pose.position, pose.quat_xyzw, nearest_to=reference[i])
        np.testing.assert_allclose(target[i], single[0], atol=1e-12)
    assert_within(target)


def test_batched_nearest_of_the_arms_own_pose_is_where_it_is(kin: UR5eKinematics) -> None:
    """Seen from its own joints, a pose's nearest solution is those joints: a reached goal
    asks for no motion."""
    q = random_q(100, seed=14)
    target, found = nearest_ik_within_limits(poses_of(kin, q), q)
    assert found.all()
    np.testing.assert_allclose(target, q, atol=1e-7)


def test_batched_nearest_of_an_unreachable_pose_is_the_reference() -> None:
    far = np.eye(4)
    far[:3, 3] = [3.0, 0.0, 0.5]
    reference = np.array([[0.1, -1.2, 1.3, -1.5, -1.6, 0.2]])
    target, found = nearest_ik_within_limits(far[None], reference)
    assert not found[0]
    np.testing.assert_array_equal(target, reference)


def test_the_branch_cache_gives_exactly_the_uncached_answer(kin: UR5eKinematics) -> None:
    """Solved once per pose, then asked again from other joints (and with repeats and a
    wrist-singular pose in the batch): bit for bit what nearest_ik_within_limits says."""
    q = random_q(60, seed=15)
    q[7, 4] = 0.0  # wrist_2 = 0: the singular pose is solved afresh with the reference
    poses = poses_of(kin, q)[np.r_[0:60, 0:10]]  # ten poses twice in one batch
    cache = BranchCache(max_poses=1000)
    for seed in (16, 17):
        reference = random_q(len(poses), seed=seed)
        got = cache.nearest(poses, reference)
        want = nearest_ik_within_limits(poses, reference)
        np.testing.assert_array_equal(got[0], want[0])
        np.testing.assert_array_equal(got[1], want[1])
    assert len(cache) == 59  # every distinct pose but the singular one


def test_the_branch_cache_starts_again_when_full(kin: UR5eKinematics) -> None:
    cache = BranchCache(max_poses=10)
    poses = poses_of(kin, random_q(25, seed=18))
    for chunk in (poses[:8], poses[8:16], poses[16:]):
        cache.nearest(chunk, random_q(len(chunk), seed=19))
        assert len(cache) <= 10
