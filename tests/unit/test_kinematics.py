"""One UR5e description, three independent FKs that must agree.

- Pinocchio (UR5eKinematics, from the shipped URDF) against the 50 reference vectors of
  ``tests/data/ur5e_fk_reference.csv`` (tool0 in ``base_link``, UR's nominal DH).
- Pinocchio against ``ur_analytic_ik`` (UR's DH in C++, pose in REP-199 ``base``;
  ``base_link = Rz(pi) * base``) on random joint vectors.
- Pinocchio against MuJoCo (the simulator's compiled model, body ``tool0``): the
  one-description rule says both come from the same file, so they agree to rounding.
- The joint limits of the URDF and of the MuJoCo model are the contract's.
"""

from __future__ import annotations

import csv
import math
import os
from pathlib import Path

import mujoco
import numpy as np
import pytest
import ur_analytic_ik

from pccl_msgs_py.contract import JOINT_NAMES, PAPER_INITIAL_POSE, POSITION_LIMITS, ContractError
from pccl_sim_bridge.kinematics import HEIGHT_CHECK_FRAMES, UR5eKinematics, canonical_quat_xyzw
from pccl_sim_bridge.simulator import SimConfig, UR5eSim

REFERENCE_CSV = Path(__file__).parents[1] / "data" / "ur5e_fk_reference.csv"
POS_TOL_M = 1e-6
ROT_TOL_RAD = 1e-6
RZ_PI = np.diag([-1.0, -1.0, 1.0])
"""Rotation of REP-199 ``base`` in REP-103 ``base_link`` (180 degrees about z)."""


def load_reference() -> list[dict[str, float | str]]:
    """Rows of the reference CSV (lines starting with '#' are comments)."""
    with REFERENCE_CSV.open() as fh:
        lines = [line for line in fh if not line.startswith("#")]
    rows = []
    for row in csv.DictReader(lines):
        rows.append({k: (v if k == "label" else float(v)) for k, v in row.items()})
    return rows


REFERENCE = load_reference()


def quat_xyzw_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion in xyzw order (independent of Pinocchio)."""
    x, y, z, w = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def rotation_angle(r_ref: np.ndarray, r: np.ndarray) -> float:
    """Geodesic angle (rad) of R_ref^T R, robust near 0 (via the sine and cosine parts)."""
    rel = r_ref.T @ r
    cos = (np.trace(rel) - 1.0) / 2.0
    sin = np.linalg.norm([rel[2, 1] - rel[1, 2], rel[0, 2] - rel[2, 0],
                          rel[1, 0] - rel[0, 1]]) / 2.0
    return math.atan2(sin, cos)


@pytest.fixture(scope="module")
def kin() -> UR5eKinematics:
    return UR5eKinematics()


@pytest.fixture(scope="module")
def sim() -> UR5eSim:
    return UR5eSim(SimConfig(mode="kinematic"))


def random_q(n: int, seed: int) -> np.ndarray:
    """Random joint vectors (n, 6) across the whole contract range."""
    rng = np.random.default_rng(seed)
    return rng.uniform(POSITION_LIMITS[:, 0], POSITION_LIMITS[:, 1], size=(n, 6))


def test_reference_file_has_fifty_rows() -> None:
    assert len(REFERENCE) == 50
    assert len({row["label"] for row in REFERENCE}) == 50


@pytest.mark.parametrize("row", REFERENCE, ids=[str(r["label"]) for r in REFERENCE])
def test_pinocchio_matches_reference_vectors(kin: UR5eKinematics, row: dict) -> None:
    q = np.array([row[name] for name in JOINT_NAMES])
    ref_pos = np.array([row["x_bl"], row["y_bl"], row["z_bl"]])
    ref_rot = quat_xyzw_to_matrix(np.array([row[f"q{c}_bl"] for c in "xyzw"]))
    pose = kin.fk(q)
    assert np.max(np.abs(pose.position - ref_pos)) <= POS_TOL_M
    assert rotation_angle(ref_rot, pose.rotation) <= ROT_TOL_RAD
    # The published quaternion is the rotation's, with the documented sign (qw >= 0).
    assert pose.quat_xyzw[3] >= 0.0
    assert abs(np.linalg.norm(pose.quat_xyzw) - 1.0) < 1e-12
    assert rotation_angle(quat_xyzw_to_matrix(pose.quat_xyzw), pose.rotation) < 1e-9


def test_reference_base_columns_are_rz_pi_of_base_link() -> None:
    """The CSV's own convention check: base_link = Rz(pi) * base (catches a wrong column)."""
    for row in REFERENCE:
        base = np.array([row["x"], row["y"], row["z"]])
        base_link = np.array([row["x_bl"], row["y_bl"], row["z_bl"]])
        np.testing.assert_allclose(RZ_PI @ base, base_link, atol=1e-12)
        r_base = quat_xyzw_to_matrix(np.array([row[f"q{c}"] for c in "xyzw"]))
        r_bl = quat_xyzw_to_matrix(np.array([row[f"q{c}_bl"] for c in "xyzw"]))
        assert rotation_angle(RZ_PI @ r_base, r_bl) < 1e-9


def test_pinocchio_matches_ur_analytic_ik(kin: UR5eKinematics) -> None:
    for q in random_q(500, seed=1):
        t_base = np.asarray(ur_analytic_ik.ur5e.forward_kinematics(*q.tolist()))
        ref_pos = RZ_PI @ t_base[:3, 3]
        ref_rot = RZ_PI @ t_base[:3, :3]
        pose = kin.fk(q)
        assert np.max(np.abs(pose.position - ref_pos)) <= 1e-9, q
        assert rotation_angle(ref_rot, pose.rotation) <= 1e-9, q


def test_mujoco_and_pinocchio_agree(kin: UR5eKinematics, sim: UR5eSim) -> None:
    model, data = sim.model, mujoco.MjData(sim.model)
    tool = model.body("tool0").id
    assert tuple(model.joint(i).name for i in range(model.njnt)) == JOINT_NAMES
    for q in random_q(300, seed=2):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        pose = kin.fk(q)
        np.testing.assert_allclose(data.xpos[tool], pose.position, rtol=0, atol=1e-9)
        np.testing.assert_allclose(data.xmat[tool].reshape(3, 3), pose.rotation, rtol=0,
                                   atol=1e-9)


def test_mujoco_and_pinocchio_agree_on_checked_link_heights(kin: UR5eKinematics,
                                                            sim: UR5eSim) -> None:
    """The goal sampler's table check uses Pinocchio frames; MuJoCo bodies must agree."""
    model, data = sim.model, mujoco.MjData(sim.model)
    ids = [model.body(name).id for name in HEIGHT_CHECK_FRAMES]
    for q in random_q(100, seed=3):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        np.testing.assert_allclose(data.xpos[ids, 2], kin.frame_heights(q), rtol=0, atol=1e-9)


def test_canonical_quaternion_sign(kin: UR5eKinematics) -> None:
    for q in random_q(200, seed=4):
        rot = kin.fk(q).rotation
        quat = canonical_quat_xyzw(rot)
        assert quat[3] >= 0.0
        assert rotation_angle(quat_xyzw_to_matrix(quat), rot) < 1e-9


def test_fk_batch_matches_fk(kin: UR5eKinematics) -> None:
    qs = random_q(20, seed=5)
    positions, quats = kin.fk_batch(qs)
    for q, p, quat in zip(qs, positions, quats, strict=True):
        pose = kin.fk(q)
        np.testing.assert_array_equal(p, pose.position)
        np.testing.assert_array_equal(quat, pose.quat_xyzw)


def test_urdf_joint_limits_are_the_contract(kin: UR5eKinematics) -> None:
    np.testing.assert_allclose(kin.position_limits, POSITION_LIMITS, rtol=0, atol=1e-12)


def test_mujoco_joint_ranges_are_the_contract(sim: UR5eSim) -> None:
    model = sim.model
    assert np.all(model.jnt_limited[:6])
    np.testing.assert_allclose(model.jnt_range[:6], POSITION_LIMITS, rtol=0, atol=1e-12)
    # The servos cannot be commanded outside the limits either.
    np.testing.assert_allclose(model.actuator_ctrlrange[:6], POSITION_LIMITS, rtol=0,
                               atol=1e-12)


@pytest.mark.parametrize("bad", [np.full(6, np.nan), np.zeros(5), [0, 0, 0, 0, 0, np.inf]])
def test_fk_refuses_invalid_joint_vectors(kin: UR5eKinematics, bad) -> None:
    with pytest.raises(ContractError):
        kin.fk(np.asarray(bad, dtype=np.float64))


def _rss_mib() -> float:
    with open(f"/proc/{os.getpid()}/status") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    raise RuntimeError("no VmRSS")


def test_fk_does_not_leak_memory() -> None:
    """pin.Quaternion(matrix) leaked ~80 B a call (Pinocchio 4.1.0): sim_node grew 8 MiB per
    100k steps. 60k FK calls would grow RSS by ~4.6 MiB with that leak; now it stays flat."""
    kin = UR5eKinematics()
    q = np.array(PAPER_INITIAL_POSE)
    for _ in range(20_000):  # warm-up: allocator pools, numpy caches
        kin.fk(q)
    before = _rss_mib()
    for _ in range(60_000):
        kin.fk(q)
        canonical_quat_xyzw(np.eye(3))
    assert _rss_mib() - before < 2.0
