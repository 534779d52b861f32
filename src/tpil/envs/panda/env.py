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
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from gymnasium import spaces

from tpil.envs._quiet import pybullet as p
from tpil.envs.base import MultiViewEnv
from tpil.envs.cameras import CameraSpec, EgoCamera, TPVRig
from tpil.envs.panda.rigs import RIGS, RandomRig
from tpil.envs.panda.robot import (
    LIFT_SUCCESS,
    OBJECT_HALF,
    TRAY_CENTER,
    TRAY_FLOOR_TOP,
    PandaRobot,
)
from tpil.envs.panda.scene import PandaScene
from tpil.envs.sim import Sim

FPV_CAMERA = EgoCamera(offset=(0.07, 0.0, 0.0), forward=(-0.18, 0.0, 1.0), up=(1.0, 0.0, 0.0), fov=80.0)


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


class PandaPickEnv(MultiViewEnv[np.ndarray]):
    """Pick the object out of the tray and lift it 5 cm; observation is the FPV RGB image (H, W, 3) uint8.

    :param control: ``"ee"`` (end-effector displacement + gripper, default) or ``"joint"`` (the paper's
        forces on 11 joints in [-0.5, 0.5]).
    :param image_size: side of the square FPV/TPV images in pixels (at least 16).
    :param tpv_cameras: the third-person rig; default: the named ``rig``.
    :param rig: ``"train"`` (:func:`~tpil.envs.panda.rigs.default_tpv_rig`, the cameras of the datasets
        models train on), ``"unseen"`` (:func:`~tpil.envs.panda.rigs.unseen_tpv_rig`, 9 other poses, for
        testing generalisation to new views) or ``"random"`` (9 poses drawn anew at every reset from
        :class:`~tpil.envs.panda.rigs.RandomRig`).
    :param random_rig: ``rig="random"``'s distribution, as :meth:`RandomRig.from_dict` takes it (default:
        :class:`RandomRig`'s).
    :param max_steps: episode length; the episode is truncated after it.
    :param object_range: half-width in metres of the square, centred in the tray, where the object starts.
    :param ee_step: metres per step of end-effector motion at |action| = 1 (``"ee"`` mode).
    :param terminate_on_success: end the episode as soon as the object is lifted.
    :param auto_grasp: (``"ee"`` mode) the gripper closes by itself, and stays closed, once the grasp point
        is within 2 cm of the object: a task-design lever that makes the pick learnable by PPO in 1e5 steps
        (BENCHMARKS.md, "The learnability ladder"); off by default and in the datasets.
    :param observation: ``"fpv"`` (the hand camera's image) or ``"state"``: the privileged 7-d vector
        (hand position, object position, finger width) and no rendering; for the PPO ceiling only.
    :param low_poly: render the arm with its collision meshes (about 18x faster than the stock visuals).
    :param render_mode: ``"rgb_array"`` makes :meth:`render` return the first TPV camera at ``render_size``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 24}
    tpv_rig: str = "fixed"  # the same 9 cameras for every trajectory; "per-trajectory" with rig="random"
    # demonstrations end 6 frames after the first success (lift >= 5 cm): the expert's lift is complete ~5
    # frames after it, so at most 2 of ~28 frames show the cube held still (a full 50-step episode had 22)
    demo_after_success: ClassVar[int | None] = 6
    rigs: ClassVar[tuple[str, ...]] = (*RIGS, "random")

    def __init__(
        self,
        control: str = "ee",
        image_size: int = 64,
        tpv_cameras: tuple[CameraSpec, ...] | None = None,
        rig: str = "train",
        random_rig: dict[str, Any] | None = None,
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
        self._init_common(image_size, max_steps, terminate_on_success, render_mode, render_size)
        if control not in ("ee", "joint"):
            raise ValueError(f"control must be 'ee' or 'joint', got {control!r}")
        if observation not in ("fpv", "state"):
            raise ValueError(f"observation must be 'fpv' or 'state', got {observation!r}")
        self.observation = observation
        self.control = control
        if rig not in self.rigs:
            raise ValueError(f"rig must be one of {', '.join(self.rigs)}, got {rig!r}")
        self.rig_name = rig
        self.random_rig = RandomRig.from_dict(random_rig or {}) if rig == "random" else None
        if self.random_rig is not None and tpv_cameras is None:
            self.tpv_rig = "per-trajectory"
            tpv_cameras = self.random_rig.draw(np.random.default_rng(0))  # until the first reset draws
        self.tpv_cameras = RIGS[rig]() if tpv_cameras is None else tuple(tpv_cameras)
        self.object_range = float(object_range)
        self.ee_step = float(ee_step)
        self.auto_grasp = auto_grasp
        self._latched = False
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
        self._continuous = 0.0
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
        self._start_progress(float(np.linalg.norm(ee - np.asarray(pos))))
        if self.tpv_rig == "per-trajectory":  # drawn last: the object's pose is the fixed rigs' for a seed
            assert self.random_rig is not None
            self.tpv_cameras = self.random_rig.draw(self.np_random)
            self.rig = TPVRig(self.tpv_cameras)
        state = self.state(progress=True)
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
        state = self.state(progress=True)
        reward = -10.0 * state.distance + 20.0 * min(state.lift_height, 0.1) + 10.0 * float(state.is_success)
        terminated = bool(self.terminate_on_success and state.is_success)
        truncated = self._steps >= self.max_steps
        return self._obs(state), float(reward), terminated, truncated, self._info(state)

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return self.rig.render(self.sim, self.render_size, [0])[0]

    # --- cameras ------------------------------------------------------------------------------------
    def render_fpv(self, size: int | None = None) -> np.ndarray:
        """The hand camera's image, (S, S, 3) uint8."""
        pos, orn = self.robot.hand_pose()
        view = self.fpv_camera.view_matrix(pos, orn)
        return self.sim.render(view, self._fpv_projection, size or self.image_size)

    # --- state --------------------------------------------------------------------------------------
    def _distance(self) -> float:
        """From the grasp point to the object's centre (m)."""
        ee, _ = self.robot.ee_pose()
        obj = self.sim.client.getBasePositionAndOrientation(self.scene.object)[0]
        return float(np.linalg.norm(ee - np.asarray(obj, dtype=np.float64)))

    def positions(self) -> np.ndarray:
        """The hand's and the cube's positions now (metres), one vector."""
        s = self.state()
        return np.concatenate([s.ee_position, s.object_position])

    def state(self, progress: bool = False) -> PandaState:
        """The privileged state now; ``progress``: first record this step's distance in the continuous
        reward (what ``reset`` and ``step`` do, once a step)."""
        c = self.sim.client
        ee, _ = self.robot.ee_pose()
        obj_pos, obj_orn = c.getBasePositionAndOrientation(self.scene.object)
        obj = np.asarray(obj_pos, dtype=np.float64)
        q, _ = self.robot.joint_state()
        distance = float(np.linalg.norm(ee - obj))
        if progress:
            self._continuous = self._progress(distance)
        lift = float(obj[2] - self._rest_z)
        return PandaState(
            ee_position=ee,
            object_position=obj,
            object_orientation=np.asarray(obj_orn, dtype=np.float64),
            joint_positions=q,
            finger_width=float(q[7] + q[8]),
            distance=distance,
            lift_height=lift,
            is_success=lift >= LIFT_SUCCESS,
            continuous_reward=self._continuous,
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
