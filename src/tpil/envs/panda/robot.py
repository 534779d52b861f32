"""The Franka Panda arm: loading (low-poly visuals), inverse kinematics and its two control modes."""

from __future__ import annotations

import math
import os
from typing import Any

import numpy as np
import pybullet_data

from tpil.envs._quiet import pybullet as p
from tpil.envs.base import cached_file
from tpil.envs.sim import Sim

ARM_JOINTS = (0, 1, 2, 3, 4, 5, 6)
FINGER_JOINTS = (9, 10)
HAND_LINK = 8
GRASP_LINK = 11  # panda_grasptarget: between the finger tips
ARM_EFFORT = np.array([87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0])
JOINT_TORQUE_SCALE = np.array([40.0, 40.0, 40.0, 40.0, 8.0, 8.0, 8.0])  # N m at |action| = 0.5
FINGER_FORCE_SCALE = 20.0  # N at |action| = 0.5
FINGER_OPEN = 0.04
DOWN = p.getQuaternionFromEuler((math.pi, 0.0, 0.0))  # hand z axis pointing at the desk

TRAY_CENTER = (0.5, 0.0)
TRAY_FLOOR_TOP = 0.01  # z of the tray floor's upper face (the desk top is z = 0)
OBJECT_HALF = 0.02
HOME_EE = (0.5, 0.0, 0.25)
LIFT_SUCCESS = 0.05  # metres above the tray floor


# Colours of the low-poly rig (the collision meshes carry none).
_LINK_COLOURS = {
    -1: (0.85, 0.85, 0.88, 1),
    0: (0.85, 0.85, 0.88, 1),
    1: (0.85, 0.85, 0.88, 1),
    2: (0.85, 0.85, 0.88, 1),
    3: (0.85, 0.85, 0.88, 1),
    4: (0.85, 0.85, 0.88, 1),
    5: (0.25, 0.25, 0.28, 1),
    6: (0.85, 0.85, 0.88, 1),
    8: (0.25, 0.25, 0.28, 1),
    9: (0.15, 0.15, 0.15, 1),
    10: (0.15, 0.15, 0.15, 1),
}


def _low_poly_urdf() -> str:
    """Write (once per process) a copy of the stock Panda URDF whose visuals are its collision meshes.

    The stock visual meshes cost about 30 ms per 64x64 TinyRenderer frame; the collision meshes under 2 ms.
    """
    root = os.path.join(pybullet_data.getDataPath(), "franka_panda")
    with open(os.path.join(root, "panda.urdf")) as f:
        text = f.read()
    text = text.replace("package://meshes/visual/", "package://meshes/collision/")
    text = text.replace("package://meshes/", os.path.join(root, "meshes") + os.sep)

    def write(path: str) -> None:
        with open(path, "w") as f:
            f.write(text)

    return cached_file(f"tpil-panda-lowpoly-{os.getuid()}-{len(text)}.urdf", write)


class PandaRobot:
    """The arm: loading, resetting, both control modes, and end-effector state."""

    def __init__(self, sim: Sim, low_poly: bool = True, home: np.ndarray | None = None) -> None:
        self.sim = sim
        c = sim.client
        if low_poly:
            urdf = _low_poly_urdf()
        else:
            urdf = os.path.join(pybullet_data.getDataPath(), "franka_panda", "panda.urdf")
        self.body = int(c.loadURDF(urdf, basePosition=(0, 0, 0), useFixedBase=True))
        if low_poly:
            for link, rgba in _LINK_COLOURS.items():
                c.changeVisualShape(self.body, link, rgbaColor=rgba)
                sim.add_cullable(self.body, link, rgba)  # the hand camera sees 2-3 of the 11 links
        for j in FINGER_JOINTS:
            c.changeDynamics(self.body, j, lateralFriction=1.5, spinningFriction=0.003)
        rest = [0.0, -0.3, 0.0, -2.3, 0.0, 2.0, math.pi / 4]
        for j, q in zip(ARM_JOINTS, rest, strict=True):
            c.resetJointState(self.body, j, q)
        self.home = self.inverse_kinematics(np.asarray(HOME_EE), rest, 200) if home is None else home.copy()

    def inverse_kinematics(
        self, position: np.ndarray, rest: list[float] | np.ndarray | None = None, iterations: int = 20
    ) -> np.ndarray:
        c = self.sim.client
        kwargs: dict[str, Any] = {}
        if rest is not None:
            ll = [-2.9, -1.8, -2.9, -3.0, -2.9, -0.08, -2.9, 0, 0]
            ul = [2.9, 1.8, 2.9, -0.07, 2.9, 3.8, 2.9, 0.04, 0.04]
            kwargs = {
                "lowerLimits": ll,
                "upperLimits": ul,
                "jointRanges": [u - lo for u, lo in zip(ul, ll, strict=True)],
                "restPoses": list(rest) + [FINGER_OPEN, FINGER_OPEN],
            }
        q = c.calculateInverseKinematics(
            self.body, GRASP_LINK, position.tolist(), DOWN, maxNumIterations=iterations, **kwargs
        )
        return np.asarray(q[:7], dtype=np.float64)

    def reset(self, finger: float = FINGER_OPEN) -> None:
        c = self.sim.client
        for j, q in zip(ARM_JOINTS, self.home, strict=True):
            c.resetJointState(self.body, j, float(q))
        for j in FINGER_JOINTS:
            c.resetJointState(self.body, j, finger)
        self.arm_target = self.home.copy()

    def joint_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Positions and velocities of the 7 arm joints and 2 fingers, shape (9,) each."""
        states = self.sim.client.getJointStates(self.body, ARM_JOINTS + FINGER_JOINTS)
        return (
            np.array([s[0] for s in states], dtype=np.float64),
            np.array([s[1] for s in states], dtype=np.float64),
        )

    def ee_pose(self) -> tuple[np.ndarray, tuple[float, ...]]:
        """World position of the grasp point between the finger tips, and the hand's orientation."""
        ls = self.sim.client.getLinkState(self.body, GRASP_LINK, computeForwardKinematics=True)
        return np.asarray(ls[4], dtype=np.float64), tuple(ls[5])

    def hand_pose(self) -> tuple[tuple[float, float, float], tuple[float, ...]]:
        ls = self.sim.client.getLinkState(self.body, HAND_LINK, computeForwardKinematics=True)
        x, y, z = ls[4]
        return (float(x), float(y), float(z)), tuple(ls[5])

    # --- end-effector control -------------------------------------------------------------------------
    def apply_ee(self, target: np.ndarray, close: bool) -> None:
        """Drive the arm to the joint solution of ``target`` (hand down) and the gripper open/closed."""
        c = self.sim.client
        q, _ = self.joint_state()
        self.arm_target = self.inverse_kinematics(target, rest=q[:7], iterations=20)
        c.setJointMotorControlArray(
            self.body,
            ARM_JOINTS,
            p.POSITION_CONTROL,
            targetPositions=self.arm_target.tolist(),
            forces=ARM_EFFORT.tolist(),
            positionGains=[0.3] * 7,
        )
        finger = 0.0 if close else FINGER_OPEN
        c.setJointMotorControlArray(
            self.body,
            FINGER_JOINTS,
            p.POSITION_CONTROL,
            targetPositions=[finger, finger],
            forces=[40.0, 40.0],
        )

    # --- joint torque control (the paper's action space) ----------------------------------------------
    def release_motors(self) -> None:
        """Switch the default velocity motors off so that torque control acts alone."""
        n = len(ARM_JOINTS + FINGER_JOINTS)
        self.sim.client.setJointMotorControlArray(
            self.body, ARM_JOINTS + FINGER_JOINTS, p.VELOCITY_CONTROL, forces=[0.0] * n
        )

    def apply_torques(self, action11: np.ndarray) -> None:
        """Apply the paper's 11-d joint forces for one physics step, on top of gravity compensation."""
        c = self.sim.client
        q, qd = self.joint_state()
        gravity = c.calculateInverseDynamics(self.body, q.tolist(), [0.0] * 9, [0.0] * 9)
        arm = np.asarray(gravity[:7]) + 2.0 * action11[:7] * JOINT_TORQUE_SCALE - 2.0 * qd[:7]
        arm = np.clip(arm, -ARM_EFFORT, ARM_EFFORT)
        fingers = 2.0 * action11[9:11] * FINGER_FORCE_SCALE
        c.setJointMotorControlArray(
            self.body, ARM_JOINTS + FINGER_JOINTS, p.TORQUE_CONTROL, forces=arm.tolist() + fingers.tolist()
        )
