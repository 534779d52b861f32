"""``tpil/PandaPick-v0``: a Franka Panda on a desk picks one object out of a tray.

The observation is the image of a camera mounted on the hand (first-person view, FPV): it moves with the
end effector, so every action causes egomotion. Nine fixed third-person cameras (TPV) watch the desk; they are
rendered only on request (:meth:`PandaPickEnv.render_tpv`).

The split follows panda-gym: :class:`PandaScene` builds the world, :class:`PandaRobot` owns the arm and its
two control modes, the task logic (object placement, success, rewards) lives in :class:`PandaPickEnv`.

Control modes (``control=``):

* ``"ee"`` (default, the one PPO can learn in 1e5 steps): ``Box(-1, 1, (4,))``. Dimensions 0-2 move the
  end effector by up to ``ee_step`` metres along world x, y, z (the hand keeps pointing down); dimension 3
  closes the gripper when > 0 and opens it otherwise.
* ``"joint"`` (the paper's action space, section V-A-2): ``Box(-0.5, 0.5, (11,))``, forces on the joints
  0..10 of PyBullet's ``franka_panda/panda.urdf``: dims 0-6 are torques on ``panda_joint1..7`` (scaled
  by ``2 * JOINT_TORQUE_SCALE``, on top of gravity compensation), dims 7 and 8 belong to ``panda_joint8``
  and ``panda_hand_joint``, which are fixed joints in the URDF and so have no effect (kept so that the
  layout is the paper's 11 dimensions), dims 9 and 10 are forces on the two finger joints (scaled by
  ``2 * FINGER_FORCE_SCALE``).
"""

from __future__ import annotations

import math
import os
import tempfile
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import pybullet as p
import pybullet_data
from gymnasium import spaces

from tpil.envs.cameras import CameraSpec, EgoCamera, TPVRig, TPVRigViews, ring_rig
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


def default_tpv_rig() -> tuple[CameraSpec, ...]:
    """The 9 fixed third-person cameras shared by every trajectory: three rings of three around the tray."""
    target = (0.45, 0.0, 0.12)
    yaws = (30.0, 90.0, 150.0, 0.0, 60.0, 120.0, 180.0, 45.0, 135.0)
    pitches = (-20.0, -25.0, -20.0, -35.0, -40.0, -40.0, -35.0, -60.0, -60.0)
    distances = (1.05, 1.0, 1.05, 1.0, 0.95, 0.95, 1.0, 0.9, 0.9)
    return ring_rig(target, yaws, pitches, distances)


FPV_CAMERA = EgoCamera(offset=(0.07, 0.0, 0.0), forward=(-0.18, 0.0, 1.0), up=(1.0, 0.0, 0.0), fov=80.0)


def _low_poly_urdf() -> str:
    """Write (once per process) a copy of the stock Panda URDF whose visuals are its collision meshes.

    The stock visual meshes cost about 30 ms per 64x64 TinyRenderer frame; the collision meshes under 2 ms.
    """
    root = os.path.join(pybullet_data.getDataPath(), "franka_panda")
    with open(os.path.join(root, "panda.urdf")) as f:
        text = f.read()
    text = text.replace("package://meshes/visual/", "package://meshes/collision/")
    text = text.replace("package://meshes/", os.path.join(root, "meshes") + os.sep)
    path = os.path.join(tempfile.gettempdir(), f"tpil-panda-lowpoly-{os.getuid()}-{len(text)}.urdf")
    if not os.path.exists(path):
        tmp = f"{path}.{os.getpid()}.tmp"
        with open(tmp, "w") as f:
            f.write(text)
        os.replace(tmp, path)
    return path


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


class PandaScene:
    """Static world: desk and tray; plus the graspable object."""

    def __init__(self, sim: Sim) -> None:
        c = sim.client
        tx, ty = TRAY_CENTER
        # No floor below the desk: a screen-filling box costs TinyRenderer ~0.26 ms a 64x64 frame (measured)
        sim.create_box((0.55, 0.45, 0.02), (0.35, 0.0, -0.02), (0.62, 0.45, 0.28, 1))  # desk, top at z=0
        floor_half = TRAY_FLOOR_TOP / 2
        sim.create_box(
            (0.16, 0.16, floor_half), (tx, ty, floor_half), (0.3, 0.45, 0.7, 1), lateral_friction=1.0
        )
        wall_h, wall_t = 0.025, 0.005
        tray_rgba = (0.25, 0.38, 0.62, 1)
        for sx, sy, hx, hy in (
            (1, 0, wall_t, 0.16),
            (-1, 0, wall_t, 0.16),
            (0, 1, 0.16, wall_t),
            (0, -1, 0.16, wall_t),
        ):
            pos = (tx + sx * 0.16, ty + sy * 0.16, TRAY_FLOOR_TOP + wall_h)
            sim.create_box((hx, hy, wall_h), pos, tray_rgba)
        self.object = sim.create_box(
            (OBJECT_HALF, OBJECT_HALF, OBJECT_HALF),
            (tx, ty, TRAY_FLOOR_TOP + OBJECT_HALF),
            (0.9, 0.15, 0.1, 1),
            mass=0.05,
            lateral_friction=1.5,
        )
        c.changeDynamics(self.object, -1, spinningFriction=0.003, rollingFriction=0.0001)


@dataclass(frozen=True)
class PandaState:
    """Privileged per-step state (what the oracle expert sees and the dataset records)."""

    ee_position: np.ndarray  # (3,)
    object_position: np.ndarray  # (3,)
    object_orientation: np.ndarray  # (4,) quaternion xyzw
    joint_positions: np.ndarray  # (9,) 7 arm joints + 2 fingers
    finger_width: float
    distance: float
    lift_height: float
    is_success: bool
    continuous_reward: float


class PandaPickEnv(TPVRigViews, gym.Env[np.ndarray, np.ndarray]):
    """Pick the object out of the tray and lift it 5 cm; observation is the FPV RGB image (H, W, 3) uint8.

    :param control: ``"ee"`` (end-effector displacement + gripper, default) or ``"joint"`` (the paper's
        forces on 11 joints in [-0.5, 0.5]).
    :param image_size: side of the square FPV/TPV images in pixels (at least 16).
    :param tpv_cameras: the third-person rig; default :func:`default_tpv_rig` (9 cameras).
    :param max_steps: episode length; the episode is truncated after it.
    :param object_range: half-width in metres of the square, centred in the tray, where the object starts.
    :param ee_step: metres per step of end-effector motion at |action| = 1 (``"ee"`` mode).
    :param terminate_on_success: end the episode as soon as the object is lifted.
    :param auto_grasp: (``"ee"`` mode) the gripper closes by itself, and stays closed, once the grasp point
        is within 2 cm of the object: a task-design lever that makes the pick learnable by PPO in 1e5 steps
        (DESIGN.md); off by default and in the datasets.
    :param observation: ``"fpv"`` (the hand camera's image) or ``"state"``: the privileged 7-d vector
        (hand position, object position, finger width) and no rendering; for the PPO ceiling only.
    :param low_poly: render the arm with its collision meshes (about 18x faster than the stock visuals).
    :param render_mode: ``"rgb_array"`` makes :meth:`render` return the first TPV camera at ``render_size``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 24}
    tpv_rig = "fixed"  # the same 9 cameras for every trajectory
    # demonstrations end 6 frames after the first success (lift >= 5 cm): the expert's lift is complete ~5
    # frames after it, so at most 2 of ~28 frames show the cube held still (a full 50-step episode had 22)
    demo_after_success: int | None = 6

    def __init__(
        self,
        control: str = "ee",
        image_size: int = 64,
        tpv_cameras: tuple[CameraSpec, ...] | None = None,
        max_steps: int = 40,
        object_range: float = 0.05,
        ee_step: float = 0.05,
        terminate_on_success: bool = False,
        auto_grasp: bool = False,
        observation: str = "fpv",
        low_poly: bool = True,
        render_mode: str | None = None,
        render_size: int = 256,
    ) -> None:
        if control not in ("ee", "joint"):
            raise ValueError(f"control must be 'ee' or 'joint', got {control!r}")
        if image_size < 16:
            raise ValueError(f"image_size must be at least 16, got {image_size}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        if observation not in ("fpv", "state"):
            raise ValueError(f"observation must be 'fpv' or 'state', got {observation!r}")
        self.observation = observation
        self.control = control
        self.image_size = int(image_size)
        self.tpv_cameras = default_tpv_rig() if tpv_cameras is None else tuple(tpv_cameras)
        self.max_steps = int(max_steps)
        self.object_range = float(object_range)
        self.ee_step = float(ee_step)
        self.terminate_on_success = terminate_on_success
        self.auto_grasp = auto_grasp
        self._latched = False
        self.render_mode = render_mode
        self.render_size = int(render_size)
        self.fpv_camera = FPV_CAMERA

        self.observation_space: spaces.Box = spaces.Box(
            0, 255, (self.image_size, self.image_size, 3), dtype=np.uint8
        )
        if observation == "state":
            self.observation_space = spaces.Box(-np.inf, np.inf, (7,), dtype=np.float32)
        if control == "ee":
            self.action_space = spaces.Box(-1.0, 1.0, (4,), dtype=np.float32)
        else:
            self.action_space = spaces.Box(-0.5, 0.5, (11,), dtype=np.float32)
        self._act_low = np.asarray(self.action_space.low, dtype=np.float64)
        self._act_high = np.asarray(self.action_space.high, dtype=np.float64)

        self.low_poly = low_poly
        self.sim = Sim(timestep=1.0 / 240.0, substeps=10)
        self._build()
        self.rig = TPVRig(self.tpv_cameras)
        self._fpv_projection = self.fpv_camera.projection_matrix()
        self._rest_z = TRAY_FLOOR_TOP + OBJECT_HALF
        self._steps = 0
        self._d0 = 1.0
        self._best_d = 1.0
        self._fresh = True

    def _build(self) -> None:
        """(Re)create the world from nothing: every episode starts from the same physics state, with no
        contact caches or motor targets left over from the previous one (this is what makes seeded
        resets reproducible; restoreState alone was not, measured)."""
        home = getattr(self, "robot", None)
        self.sim.reset()
        with self.sim.no_rendering():
            self.scene = PandaScene(self.sim)
            self.robot = PandaRobot(self.sim, low_poly=self.low_poly, home=home.home if home else None)

    # --- gymnasium API ------------------------------------------------------------------------------
    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        c = self.sim.client
        if not self._fresh:
            self._build()
        self._fresh = False
        offset = self.np_random.uniform(-self.object_range, self.object_range, size=2)
        if options and "object_xy" in options:
            offset = np.asarray(options["object_xy"], dtype=np.float64) - np.asarray(TRAY_CENTER)
        yaw = float(self.np_random.uniform(-math.pi / 4, math.pi / 4))
        pos = (TRAY_CENTER[0] + offset[0], TRAY_CENTER[1] + offset[1], self._rest_z)
        c.resetBasePositionAndOrientation(self.scene.object, pos, p.getQuaternionFromEuler((0, 0, yaw)))
        c.resetBaseVelocity(self.scene.object, (0, 0, 0), (0, 0, 0))
        self.robot.reset()
        if self.control == "joint":
            self.robot.release_motors()
        else:
            self.robot.apply_ee(self.robot.ee_pose()[0], close=False)
        self._steps = 0
        self._latched = False
        ee, _ = self.robot.ee_pose()
        self._d0 = float(np.linalg.norm(ee - np.asarray(pos)))
        self._best_d = self._d0
        state = self.state()
        return self._obs(state), self._info(state)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        a = np.asarray(action, dtype=np.float64).reshape(self.action_space.shape)
        a = np.clip(a, self._act_low, self._act_high)
        if self.control == "ee":
            ee, _ = self.robot.ee_pose()
            close = bool(a[3] > 0.0)
            if self.auto_grasp:
                obj = np.asarray(self.sim.client.getBasePositionAndOrientation(self.scene.object)[0])
                self._latched = self._latched or float(np.linalg.norm(ee - obj)) < 0.02
                close = close or self._latched
            target = ee + self.ee_step * a[:3]
            lo = np.array([TRAY_CENTER[0] - 0.2, TRAY_CENTER[1] - 0.2, TRAY_FLOOR_TOP + 0.005])
            hi = np.array([TRAY_CENTER[0] + 0.2, TRAY_CENTER[1] + 0.2, 0.4])
            self.robot.apply_ee(np.clip(target, lo, hi), close=close)
            self.sim.step()
        else:
            for _ in range(self.sim.substeps):
                self.robot.apply_torques(a)
                self.sim.client.stepSimulation()
        self._steps += 1
        state = self.state()
        reward = -10.0 * state.distance + 20.0 * min(state.lift_height, 0.1) + 10.0 * float(state.is_success)
        terminated = bool(self.terminate_on_success and state.is_success)
        truncated = self._steps >= self.max_steps
        return self._obs(state), float(reward), terminated, truncated, self._info(state)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return self.rig.render(self.sim, self.render_size, [0])[0]

    def close(self) -> None:
        self.sim.close()

    # --- cameras ------------------------------------------------------------------------------------
    def render_fpv(self, size: int | None = None) -> np.ndarray:
        """The hand camera's image, (S, S, 3) uint8."""
        pos, orn = self.robot.hand_pose()
        view = self.fpv_camera.view_matrix(pos, orn)
        return self.sim.render(view, self._fpv_projection, size or self.image_size)

    # --- state --------------------------------------------------------------------------------------
    def state(self) -> PandaState:
        c = self.sim.client
        ee, _ = self.robot.ee_pose()
        obj_pos, obj_orn = c.getBasePositionAndOrientation(self.scene.object)
        obj = np.asarray(obj_pos, dtype=np.float64)
        q, _ = self.robot.joint_state()
        distance = float(np.linalg.norm(ee - obj))
        self._best_d = min(self._best_d, distance)
        lift = float(obj[2] - self._rest_z)
        closed = max(0.0, (self._d0 - self._best_d) / self._d0) if self._d0 > 0 else 0.0
        return PandaState(
            ee_position=ee,
            object_position=obj,
            object_orientation=np.asarray(obj_orn, dtype=np.float64),
            joint_positions=q,
            finger_width=float(q[7] + q[8]),
            distance=distance,
            lift_height=lift,
            is_success=lift >= LIFT_SUCCESS,
            continuous_reward=100.0 * min(1.0, closed),
        )

    def _obs(self, state: PandaState) -> np.ndarray:
        if self.observation == "state":
            return privileged_vector(state)
        return self.render_fpv()

    @staticmethod
    def _info(state: PandaState) -> dict[str, Any]:
        return {
            "is_success": state.is_success,
            "distance": state.distance,
            "continuous_reward": state.continuous_reward,
            "lift_height": state.lift_height,
            "proprio": np.append(state.ee_position, state.finger_width).astype(np.float32),
        }


def privileged_vector(state: PandaState) -> np.ndarray:
    """(hand x, y, z, object x, y, z, finger width), float32: what the oracle expert acts on."""
    return np.concatenate([state.ee_position, state.object_position, [state.finger_width]]).astype(np.float32)
