"""Closed-form inverse kinematics of the UR5e: every joint vector that puts tool0 at a pose.

Why closed form: a UR arm has three parallel axes (shoulder_lift, elbow, wrist_1) and a
wrist offset, so all (up to 8) solutions follow from a few atan2/acos steps, exactly and in
microseconds; a numerical IK finds one solution near its seed and can miss the others. The
goal sampler and the tests can then ask "which configurations reach this pose?" directly.

Same model as ``kinematics.UR5eKinematics`` (Pinocchio on the shipped URDF), without ROS,
MuJoCo or Pinocchio: UR's nominal standard DH (``T_i = Rz(q_i) Tz(d_i) Tx(a_i) Rx(alpha_i)``,
no joint offsets), plus two fixed frame offsets between the DH chain and the URDF frames.
Those offsets were measured, not assumed: ``T_urdf @ inv(T_dh)`` and ``inv(Rz(pi) @ T_dh) @
T_urdf`` over random joint vectors (2000, uniform in the contract limits) gave

- ``base_link`` = Rz(pi) * DH base (ROS-I/REP-199: x and y flip sign), no translation;
- ``tool0`` = DH frame 6 (the identity: wrist_3_link -> tool0 composes to no rotation).

With them the DH chain equals Pinocchio's ``base_link -> tool0`` on the shipped URDF to
~1e-15 (measured over the same 2000 vectors), so the solutions are exact to rounding. (A URDF
built from ur_description's yaml would differ by ~2e-10: it rounds pi/2.)

Solution order (standard Hawkins-style derivation, written out in ``ik_solutions``):
shoulder_pan from the wrist centre, wrist_2 from the tool axis, wrist_3 from the tool
rotation, then shoulder_lift/elbow as a planar two-link arm, wrist_1 as the remainder.
"""

from __future__ import annotations

import math

import numpy as np

from pccl_msgs_py.contract import NUM_JOINTS, POSITION_LIMITS

DH_A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
"""Link lengths a_i (m), UR-published nominal UR5e."""
DH_D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
"""Link offsets d_i (m)."""
DH_ALPHA = np.array([math.pi / 2, 0.0, 0.0, math.pi / 2, -math.pi / 2, 0.0])
"""Link twists alpha_i (rad)."""

BASE_LINK_FROM_DH_BASE = np.diag([-1.0, -1.0, 1.0, 1.0])
"""Fixed transform (4, 4) of the DH base frame in ``base_link``: Rz(pi), measured (see top)."""
TOOL0_FROM_DH_FLANGE = np.eye(4)
"""Fixed transform (4, 4) of tool0 in DH frame 6: the identity, measured (see top)."""

QUAT_NORM_TOL = 1e-6
"""How far from 1 a quaternion's norm may be: looser would hide a wrong or unnormalised input."""
ROUNDING_TOL = 1e-9
"""acos/asin arguments this far outside [-1, 1] are rounding at a boundary, not unreachable."""
SINGULAR_SIN_TOL = 1e-10
"""|sin(wrist_2)| below this is the wrist singularity: wrist_3 and wrist_1 axes coincide."""
DUPLICATE_TOL = 1e-9
"""Solutions closer than this (rad, modulo 2pi) are one solution (a double root)."""
RESIDUAL_TOL = 1e-6
"""A candidate whose own DH FK misses the pose by more (m or rotation-matrix norm) is
dropped: it can only come from clipping a boundary argument, and a wrong answer is worse
than a missing one."""
LIMIT_TOL = 1e-9
"""A representative this far past a joint limit is rounding at the limit: clipped, not lost."""


def dh_link_transforms(theta: np.ndarray, a: float, d: float, alpha: float) -> np.ndarray:
    """Standard DH transforms (..., 4, 4) for joint angles ``theta`` (...,) of one link."""
    c, s = np.cos(theta), np.sin(theta)
    ca, sa = math.cos(alpha), math.sin(alpha)
    out = np.zeros((*np.shape(theta), 4, 4))
    out[..., 0, :] = np.stack([c, -s * ca, s * sa, a * c], axis=-1)
    out[..., 1, :] = np.stack([s, c * ca, -c * sa, a * s], axis=-1)
    out[..., 2, 1], out[..., 2, 2], out[..., 2, 3] = sa, ca, d
    out[..., 3, 3] = 1.0
    return out


def _rigid_inverse(t: np.ndarray) -> np.ndarray:
    """Inverse (..., 4, 4) of rigid transforms ``t`` (..., 4, 4), without a general solve."""
    rot_t = np.swapaxes(t[..., :3, :3], -1, -2)
    out = np.zeros_like(t)
    out[..., :3, :3] = rot_t
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", rot_t, t[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def wrap_to_pi(angles: np.ndarray) -> np.ndarray:
    """Angles wrapped into (-pi, pi], the principal representative of each joint angle."""
    wrapped = np.mod(np.asarray(angles) + math.pi, 2.0 * math.pi) - math.pi
    return np.where(wrapped <= -math.pi, wrapped + 2.0 * math.pi, wrapped)


def quat_xyzw_to_matrix(quat_xyzw: np.ndarray) -> np.ndarray:
    """Rotation matrix (3, 3) of a unit quaternion in ROS order (x, y, z, w)."""
    x, y, z, w = np.asarray(quat_xyzw, dtype=np.float64) / np.linalg.norm(quat_xyzw)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def fk_dh(q: np.ndarray) -> np.ndarray:
    """tool0 in ``base_link`` (..., 4, 4) for joint vectors ``q`` (..., 6), by the DH chain.

    The IK's own forward model, used to reject bad candidates; it agrees with
    ``UR5eKinematics.fk`` to ~2e-10 (the tests check it), so it needs no Pinocchio.
    """
    q = np.asarray(q, dtype=np.float64)
    t = np.broadcast_to(BASE_LINK_FROM_DH_BASE, (*q.shape[:-1], 4, 4))
    for i in range(NUM_JOINTS):  # a chain: each link needs the previous product
        t = t @ dh_link_transforms(q[..., i], DH_A[i], DH_D[i], DH_ALPHA[i])
    return t @ TOOL0_FROM_DH_FLANGE


def _validated_pose(position: np.ndarray, quat_xyzw: np.ndarray) -> np.ndarray:
    """The pose as a (4, 4) transform, or ValueError saying what is wrong with the input."""
    pos = np.asarray(position, dtype=np.float64)
    quat = np.asarray(quat_xyzw, dtype=np.float64)
    if pos.shape != (3,):
        raise ValueError(f"position must have shape (3,), got {pos.shape}")
    if quat.shape != (4,):
        raise ValueError(f"quat_xyzw must have shape (4,) in x, y, z, w order, got {quat.shape}")
    if not np.all(np.isfinite(pos)):
        raise ValueError(f"position has non-finite values: {pos.tolist()}")
    if not np.all(np.isfinite(quat)):
        raise ValueError(f"quat_xyzw has non-finite values: {quat.tolist()}")
    norm = float(np.linalg.norm(quat))
    if abs(norm - 1.0) > QUAT_NORM_TOL:
        raise ValueError(f"quat_xyzw must be a unit quaternion (|q| = 1 within "
                         f"{QUAT_NORM_TOL:g}), got |q| = {norm:.9g}")
    pose = np.eye(4)
    pose[:3, :3] = quat_xyzw_to_matrix(quat)
    pose[:3, 3] = pos
    return pose


def _clip_unit(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``x`` clipped into [-1, 1], and a mask of where it was within rounding of that range."""
    return np.clip(x, -1.0, 1.0), np.abs(x) <= 1.0 + ROUNDING_TOL


def _pose_residual(q: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Per-solution max of position error (m) and rotation-matrix error norm: q (..., k, 6)
    against poses (..., 4, 4), giving (..., k)."""
    t = fk_dh(q)
    pose = np.asarray(pose)[..., None, :, :]
    pos_err = np.linalg.norm(t[..., :3, 3] - pose[..., :3, 3], axis=-1)
    rot_err = np.linalg.norm(t[..., :3, :3] - pose[..., :3, :3], axis=(-2, -1))
    return np.maximum(pos_err, rot_err)


def _unique_mod_2pi(q: np.ndarray) -> np.ndarray:
    """Rows of ``q`` (k, 6) with duplicates modulo 2pi removed, first occurrence kept."""
    if len(q) == 0:
        return q
    diff = np.abs(wrap_to_pi(q[:, None, :] - q[None, :, :])).max(axis=-1)  # (k, k)
    is_dup_of_earlier = np.tril(diff <= DUPLICATE_TOL, k=-1).any(axis=1)
    return q[~is_dup_of_earlier]


def ik_solutions(position: np.ndarray, quat_xyzw: np.ndarray, *,
                 wrist_3_if_singular: float = 0.0) -> np.ndarray:
    """All joint vectors (k, 6), k <= 8, that put tool0 at the pose, each in (-pi, pi].

    ``position`` (3,) m and ``quat_xyzw`` (4,) unit quaternion give tool0 in ``base_link``.
    Returns (0, 6) for an unreachable pose. Double roots (shoulder, elbow or wrist at a
    boundary) are returned once. At the wrist singularity (wrist_2 = 0 or pi: wrist_1 and
    wrist_3 axes coincide) only their combination is fixed; wrist_3 is then set to
    ``wrist_3_if_singular`` and wrist_1 absorbs the rest, so the answer stays finite and exact.
    Every returned row is checked by FK (``RESIDUAL_TOL``). Angles are the principal
    representatives; ``ik_within_limits`` picks the 2pi-equivalent that suits a caller.

    Raises ValueError for a non-finite input, a wrong shape or a non-unit quaternion.
    """
    pose_bl = _validated_pose(position, quat_xyzw)
    q, ok, _ = _ik_branches(pose_bl[None], np.array([wrist_3_if_singular], dtype=np.float64))
    return _unique_mod_2pi(q[0][ok[0]])


def ik_branches(poses_bl: np.ndarray, wrist_3_if_singular: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """The eight closed-form branches for a batch of tool0 poses: joints (B, 8, 6), each in
    (-pi, pi], and a mask (B, 8) of the branches that exist and reach their pose.

    ``poses_bl`` (B, 4, 4) are tool0 in ``base_link`` (not checked: ``ik_solutions`` is the
    checked single-pose entry); ``wrist_3_if_singular`` (B,) is wrist_3 where the wrist is
    singular. Batched so that a learner can ask for thousands of goals at once (the
    ``task.ik_step_features`` input); double roots are not merged here.
    """
    q, ok, _ = _ik_branches(poses_bl, wrist_3_if_singular)
    return q, ok


def _ik_branches(poses_bl: np.ndarray, wrist_3_if_singular: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``ik_branches``, and a mask (B,) of the poses with a singular branch (whose wrist_3,
    and so every joint but the first and fifth, came from ``wrist_3_if_singular``)."""
    poses_bl = np.asarray(poses_bl, dtype=np.float64)
    batch = poses_bl.shape[0]
    # Into the DH frames, where the closed form is written: T06 = B^-1 T_bl E^-1.
    t06 = _rigid_inverse(BASE_LINK_FROM_DH_BASE) @ poses_bl @ _rigid_inverse(TOOL0_FROM_DH_FLANGE)
    rot06, p06 = t06[:, :3, :3], t06[:, :3, 3]
    d1, a2, a3, d4, _, d6 = DH_D[0], DH_A[1], DH_A[2], DH_D[3], DH_D[4], DH_D[5]

    # 1. shoulder_pan. The wrist centre p05 (frame-5 origin, d6 back along the tool z axis)
    #    lies d4 off the arm plane: p05 . z1 = d4 with z1 = (sin q1, -cos q1, 0), i.e.
    #    r sin(q1 - psi) = d4. r < d4 (incl. the centre on the shoulder axis, r = 0) is out of
    #    reach; r = d4 is a double root.
    p05 = p06 - d6 * rot06[:, :, 2]
    r = np.hypot(p05[:, 0], p05[:, 1])
    reachable = r >= d4 * (1.0 - ROUNDING_TOL)
    psi = np.arctan2(p05[:, 1], p05[:, 0])
    phi = np.arctan2(d4, np.sqrt(np.maximum(r * r - d4 * d4, 0.0)))  # asin(d4 / r), clipped
    q1 = np.stack([psi + phi, psi + math.pi - phi], axis=-1)  # (B, 2)

    # 2. wrist_2. z1 seen from frame 6 is v = R06^T z1 = (s5 c6, -s5 s6, c5): two signs per
    #    shoulder branch. atan2(|v_xy|, v_z), not acos(v_z): acos loses half the digits near
    #    q5 = 0 (a 1e-16 rounding of v_z becomes a 1.5e-8 rad error, measured as 3e-8 m).
    z1 = np.stack([np.sin(q1), -np.cos(q1), np.zeros_like(q1)], axis=-1)  # (B, 2, 3)
    v = z1 @ rot06  # (B, 2, 3): rows are R06^T z1
    q5_abs = np.arctan2(np.hypot(v[..., 0], v[..., 1]), v[..., 2])
    q1 = np.repeat(q1, 2, axis=1)  # (B, 4) branches: (q1 +/-, q5 +/-)
    q5 = np.stack([q5_abs, -q5_abs], axis=-1).reshape(batch, 4)
    v = np.repeat(v, 2, axis=1)

    # 3. wrist_3 from v's x, y (divided by sin q5, sign kept). At the wrist singularity it is
    #    free: take the caller's value, and wrist_1 (step 5) takes up the rest.
    s5 = np.sin(q5)
    singular = np.abs(s5) < SINGULAR_SIN_TOL
    sign5 = np.where(s5 < 0.0, -1.0, 1.0)
    q6 = np.where(singular, np.asarray(wrist_3_if_singular, dtype=np.float64)[:, None],
                  np.arctan2(-v[..., 1] * sign5, v[..., 0] * sign5))

    # 4. shoulder_lift and elbow: T14 = A1^-1 T06 (A5 A6)^-1 holds joints 2..4 only, a planar
    #    two-link arm in frame 1's x-y plane: p14 = (a2 c2 + a3 c23, a2 s2 + a3 s23, d4).
    a1 = dh_link_transforms(q1, 0.0, d1, DH_ALPHA[0])
    a56 = dh_link_transforms(q5, 0.0, DH_D[4], DH_ALPHA[4]) @ dh_link_transforms(q6, 0.0, d6, 0.0)
    t14 = _rigid_inverse(a1) @ t06[:, None] @ _rigid_inverse(a56)  # (B, 4, 4, 4)
    px, py = t14[..., 0, 3], t14[..., 1, 3]
    c3, elbow_ok = _clip_unit((px**2 + py**2 - a2**2 - a3**2) / (2.0 * a2 * a3))
    q3_abs = np.arccos(c3)
    q3 = np.stack([q3_abs, -q3_abs], axis=-1).reshape(batch, 8)
    q1, q5, q6, px, py = (np.repeat(x, 2, axis=1) for x in (q1, q5, q6, px, py))
    rot14 = np.repeat(t14[..., :3, :3], 2, axis=1)
    elbow_ok = np.repeat(elbow_ok, 2, axis=1)
    q2 = np.arctan2(py, px) - np.arctan2(a3 * np.sin(q3), a2 + a3 * np.cos(q3))

    # 5. wrist_1: R14 = Rz(q2 + q3 + q4) Rx(pi/2), so its first column gives the sum.
    q234 = np.arctan2(rot14[..., 1, 0], rot14[..., 0, 0])
    q4 = q234 - q2 - q3

    q = wrap_to_pi(np.stack([q1, q2, q3, q4, q5, q6], axis=-1))
    ok = elbow_ok & reachable[:, None] & (_pose_residual(q, poses_bl) <= RESIDUAL_TOL)
    return q, ok, singular.any(axis=1)


def _representatives(q: np.ndarray, limits: np.ndarray) -> np.ndarray:
    """All 2pi-shifts of ``q`` (k, 6) that might fit ``limits``: (k, 6, n_shift)."""
    span = float(np.max(np.abs(limits)))
    n = math.ceil(span / (2.0 * math.pi)) + 1
    shifts = 2.0 * math.pi * np.arange(-n, n + 1)
    return q[..., None] + shifts


def ik_within_limits(position: np.ndarray, quat_xyzw: np.ndarray,
                     nearest_to: np.ndarray | None = None,
                     limits: np.ndarray = POSITION_LIMITS) -> np.ndarray:
    """IK solutions (k, 6) inside ``limits`` (6, 2), the 2pi-equivalent nearest a reference.

    A UR joint spans +-2pi, so most solutions have two in-limit values per joint; a caller
    that moves from ``nearest_to`` (6,) wants the one that is the shortest turn away, per
    joint, and the nearest whole solution first: rows are then sorted by their max joint
    distance to ``nearest_to`` (and wrist_3 at the wrist singularity is taken from it).
    Without a reference each joint takes the in-limit value nearest 0 (the principal one
    for the contract's limits), in ``ik_solutions`` order. A solution with a joint that has
    no in-limit value is dropped; values within ``LIMIT_TOL`` of a limit are clipped onto it.
    """
    limits = np.asarray(limits, dtype=np.float64)
    if limits.shape != (NUM_JOINTS, 2) or not np.all(np.isfinite(limits)):
        raise ValueError(f"limits must be a finite ({NUM_JOINTS}, 2) array, got {limits.shape}")
    if nearest_to is None:
        ref = np.zeros(NUM_JOINTS)
    else:
        ref = np.asarray(nearest_to, dtype=np.float64)
        if ref.shape != (NUM_JOINTS,) or not np.all(np.isfinite(ref)):
            raise ValueError(f"nearest_to must be a finite ({NUM_JOINTS},) joint vector, "
                             f"got shape {ref.shape}: {ref.tolist()}")
    wrist_3 = float(wrap_to_pi(ref[5]))
    q = ik_solutions(position, quat_xyzw, wrist_3_if_singular=wrist_3)
    chosen, keep = _nearest_representatives(q, ref, limits)
    chosen = chosen[keep]
    if nearest_to is not None:
        chosen = chosen[np.argsort(np.abs(chosen - ref).max(axis=1), kind="stable")]
    return chosen


def nearest_ik_within_limits(poses_bl: np.ndarray, nearest_to: np.ndarray,
                             limits: np.ndarray = POSITION_LIMITS
                             ) -> tuple[np.ndarray, np.ndarray]:
    """For each of B tool0 poses (B, 4, 4), the in-limit IK solution (B, 6) nearest its
    reference joints ``nearest_to`` (B, 6) (max joint distance, each joint the 2pi-turn
    nearest), and a mask (B,) of the poses that have one; where none, the reference itself.

    The batched form of ``ik_within_limits(...)[0]``: what a goal is in joint space, seen
    from where the arm is now. Inputs are not checked (the learner's own poses).
    """
    nearest_to = np.asarray(nearest_to, dtype=np.float64)
    q, exists = ik_branches(poses_bl, wrap_to_pi(nearest_to[:, 5]))
    return _pick_nearest(q, exists, nearest_to, limits)


def _pick_nearest(q: np.ndarray, exists: np.ndarray, nearest_to: np.ndarray,
                  limits: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Of branches ``q`` (B, 8, 6) where ``exists`` (B, 8), the in-limit one nearest
    ``nearest_to`` (B, 6) per row, and whether there was one (else the reference)."""
    chosen, keep = _nearest_representatives(q, nearest_to, np.asarray(limits, dtype=np.float64))
    score = np.where(exists & keep, np.abs(chosen - nearest_to[:, None]).max(axis=-1), np.inf)
    rows = np.arange(len(score))
    pick = np.argmin(score, axis=1)
    found = np.isfinite(score[rows, pick])
    return np.where(found[:, None], chosen[rows, pick], nearest_to), found


class BranchCache:
    """``nearest_ik_within_limits`` that solves each distinct pose once.

    A learner asks for the same goals over and over (every step of an episode, every
    transition of it drawn from replay) from ever-changing joints; a pose's branches do
    not depend on the joints, except at the wrist singularity, whose poses are solved
    afresh each time. Holds up to ``max_poses`` poses (then starts again), ~0.5 kB each.
    """

    def __init__(self, max_poses: int = 100_000) -> None:
        self.max_poses = max_poses
        self._branches: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def __len__(self) -> int:
        return len(self._branches)

    def nearest(self, poses_bl: np.ndarray, nearest_to: np.ndarray,
                limits: np.ndarray = POSITION_LIMITS) -> tuple[np.ndarray, np.ndarray]:
        """The same (joints (B, 6), found (B,)) as ``nearest_ik_within_limits``."""
        poses_bl = np.ascontiguousarray(poses_bl, dtype=np.float64)
        nearest_to = np.asarray(nearest_to, dtype=np.float64)
        keys = [pose.tobytes() for pose in poses_bl]
        new = list(dict.fromkeys(k for k in keys if k not in self._branches))
        fresh = np.zeros(len(keys), dtype=bool)
        if new:
            if len(self._branches) + len(new) > self.max_poses:
                self._branches.clear()
            where = {k: i for i, k in enumerate(keys)}
            rows = [where[k] for k in new]
            q, ok, singular = _ik_branches(poses_bl[rows], np.zeros(len(rows)))
            for j, key in enumerate(new):
                if not singular[j]:
                    self._branches[key] = (q[j], ok[j])
        q = np.empty((len(keys), 8, NUM_JOINTS))
        exists = np.zeros((len(keys), 8), dtype=bool)
        for i, key in enumerate(keys):
            cached = self._branches.get(key)
            if cached is None:
                fresh[i] = True
            else:
                q[i], exists[i] = cached
        if fresh.any():
            q[fresh], exists[fresh] = ik_branches(poses_bl[fresh],
                                                  wrap_to_pi(nearest_to[fresh, 5]))
        return _pick_nearest(q, exists, nearest_to, limits)


def _nearest_representatives(q: np.ndarray, ref: np.ndarray, limits: np.ndarray
                             ) -> tuple[np.ndarray, np.ndarray]:
    """Each solution of ``q`` (..., k, 6) with every joint moved to its in-limit 2pi-shift
    nearest ``ref`` (..., 6) and clipped onto the limits, and a mask (..., k) of the
    solutions where every joint has one."""
    cands = _representatives(q, limits)  # (..., k, 6, n_shift)
    lo, hi = limits[:, 0, None], limits[:, 1, None]
    fits = (cands >= lo - LIMIT_TOL) & (cands <= hi + LIMIT_TOL)
    dist = np.where(fits, np.abs(cands - ref[..., None, :, None]), np.inf)
    best = np.argmin(dist, axis=-1)[..., None]  # (..., k, 6, 1)
    chosen = np.take_along_axis(cands, best, axis=-1)[..., 0]
    keep = np.isfinite(np.take_along_axis(dist, best, axis=-1)[..., 0]).all(axis=-1)
    return np.clip(chosen, limits[:, 0], limits[:, 1]), keep
