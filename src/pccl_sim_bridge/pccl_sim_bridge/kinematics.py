"""UR5e forward kinematics with Pinocchio, from the shipped URDF.

FK is the arm's answer to "where is tool0": the arm nodes publish it and the goal sampler
turns sampled joint angles into goal poses. No MuJoCo here: the agent imports this module.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from pccl_msgs_py.contract import JOINT_NAMES, TOOL_FRAME, validate_joint_vector
from pccl_sim_bridge.description import ur5e_urdf_path

HEIGHT_CHECK_FRAMES: tuple[str, ...] = ("forearm_link", "wrist_1_link", "wrist_2_link",
                                        "wrist_3_link", "tool0")
"""Frames whose height the goal sampler checks against the table plane."""


@dataclass(frozen=True)
class Pose:
    """A tool pose in ``base_link``: position (3,) m, unit quaternion xyzw (4,), qw >= 0."""

    position: np.ndarray
    quat_xyzw: np.ndarray
    rotation: np.ndarray  # (3, 3)


def canonical_quat_xyzw(rotation: np.ndarray) -> np.ndarray:
    """Unit quaternion (4,) xyzw of a rotation matrix, sign fixed so that qw >= 0.

    Not ``pin.Quaternion(rotation)``: in Pinocchio 4.1.0 that constructor leaks ~80 bytes a
    call (measured: +7.7 MiB per 100k calls, which made sim_node grow 8 MiB per 100k
    steps); ``SE3ToXYZQUAT`` gives the same quaternion and stays flat.
    """
    quat = pin.SE3ToXYZQUAT(pin.SE3(np.asarray(rotation, dtype=np.float64), _ZERO3))[3:]
    return -quat if quat[3] < 0 else quat


_ZERO3 = np.zeros(3)


class UR5eKinematics:
    """FK of tool0 (and the links) in ``base_link`` for UR joint vectors."""

    def __init__(self, urdf_path: Path | None = None, tool_frame: str = TOOL_FRAME) -> None:
        self.model = pin.buildModelFromUrdf(str(urdf_path or ur5e_urdf_path()))
        self.data = self.model.createData()
        model_joints = [self.model.names[i] for i in range(1, self.model.njoints)]
        if tuple(model_joints) != JOINT_NAMES:
            raise ValueError(f"URDF joints {model_joints} are not the UR joints {JOINT_NAMES}")
        if not self.model.existFrame(tool_frame):
            raise ValueError(f"URDF has no frame '{tool_frame}'")
        self._tool_id = self.model.getFrameId(tool_frame)
        self._height_ids = [self.model.getFrameId(f) for f in HEIGHT_CHECK_FRAMES]

    @property
    def position_limits(self) -> np.ndarray:
        """(6, 2) joint limits as the URDF states them."""
        return np.stack([self.model.lowerPositionLimit, self.model.upperPositionLimit], axis=1)

    def fk(self, q: np.ndarray) -> Pose:
        """Pose of the tool frame for joint angles ``q`` (6,) rad."""
        q = validate_joint_vector(q, "joint angles")
        pin.framesForwardKinematics(self.model, self.data, q)
        placement = self.data.oMf[self._tool_id]
        xyz_quat = pin.SE3ToXYZQUAT(placement)  # see canonical_quat_xyzw: no leak
        quat = xyz_quat[3:]
        return Pose(xyz_quat[:3], -quat if quat[3] < 0 else quat, placement.rotation.copy())

    def fk_batch(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Positions (N, 3) and quaternions xyzw (N, 4) for joint angles ``q`` (N, 6)."""
        q = np.asarray(q, dtype=np.float64).reshape(-1, len(JOINT_NAMES))
        positions = np.empty((len(q), 3))
        quats = np.empty((len(q), 4))
        for i, qi in enumerate(q):
            pose = self.fk(qi)
            positions[i], quats[i] = pose.position, pose.quat_xyzw
        return positions, quats

    def frame_placements(self, q: np.ndarray, frames: tuple[str, ...]
                         ) -> list[tuple[np.ndarray, np.ndarray]]:
        """(position (3,), rotation (3, 3)) in ``base_link`` of each named URDF frame (a
        link or a joint) at joint angles ``q`` (6,) rad: what a drawing of the arm needs."""
        pin.framesForwardKinematics(self.model, self.data, validate_joint_vector(q))
        out = []
        for name in frames:
            if not self.model.existFrame(name):
                raise ValueError(f"URDF has no frame '{name}'")
            placement = self.data.oMf[self.model.getFrameId(name)]
            out.append((placement.translation.copy(), placement.rotation.copy()))
        return out

    def frame_heights(self, q: np.ndarray) -> np.ndarray:
        """Heights (len(HEIGHT_CHECK_FRAMES),) m above base_link of the checked frames."""
        pin.framesForwardKinematics(self.model, self.data, validate_joint_vector(q))
        return np.array([self.data.oMf[i].translation[2] for i in self._height_ids])
