"""Oracle experts: scripted policies with privileged state that act in their env's own action space."""

from __future__ import annotations

import numpy as np

from tpil.envs.panda.env import PandaPickEnv
from tpil.envs.panda.robot import JOINT_TORQUE_SCALE


class PandaPickExpert:
    """Approach, descend, grasp, lift: inverse kinematics on the true object pose.

    Phases advance on the privileged state (end effector within ``tol`` of the phase's waypoint, or a fixed
    number of steps for closing the gripper). In ``"ee"`` mode the action is the clipped displacement to the
    waypoint; in ``"joint"`` mode it is a PD torque towards the IK solution, expressed in the paper's 11-d
    layout.

    :param speed: fraction of the env's ``ee_step`` used per step (< 1 gives a slower, smoother demo).
    """

    APPROACH_HEIGHT = 0.10
    LIFT_HEIGHT = 0.15
    CLOSE_STEPS = 4
    KP = 150.0
    KD = 20.0

    def __init__(self, env: PandaPickEnv, speed: float = 0.3, tol: float = 0.01) -> None:
        self.env = env
        self.speed = speed
        self.tol = tol
        self.reset()

    def reset(self) -> None:
        self.phase = "approach"
        self._closing = 0
        self._grasp_at = np.zeros(3)

    def _waypoint(self) -> tuple[np.ndarray, bool]:
        """The current phase's target position and gripper command, advancing the phase when reached."""
        s = self.env.state()
        ee, obj = s.ee_position, s.object_position
        if self.phase == "approach":
            goal = obj + np.array([0.0, 0.0, self.APPROACH_HEIGHT])
            if np.linalg.norm(goal - ee) < self.tol * 2:
                self.phase = "descend"
            return goal, False
        if self.phase == "descend":
            goal = obj + np.array([0.0, 0.0, 0.003])
            if np.linalg.norm(goal - ee) < self.tol:
                self.phase = "close"
                self._grasp_at = goal.copy()
            return goal, False
        if self.phase == "close":
            self._closing += 1
            if self._closing >= self.CLOSE_STEPS:
                self.phase = "lift"
            return self._grasp_at, True
        xy = self._grasp_at[:2]
        return np.array([xy[0], xy[1], self.LIFT_HEIGHT]), True

    def act(self) -> np.ndarray:
        goal, close = self._waypoint()
        env = self.env
        ee, _ = env.robot.ee_pose()
        if env.control == "ee":
            delta = (goal - ee) / env.ee_step
            delta = np.clip(delta, -self.speed, self.speed)
            return np.concatenate([delta, [1.0 if close else -1.0]]).astype(np.float32)
        # joint mode: PD towards the IK solution of a waypoint a bounded step away
        step = goal - ee
        n = float(np.linalg.norm(step))
        if n > 0.03:
            step = step * (0.03 / n)
        q, qd = env.robot.joint_state()
        q_star = env.robot.inverse_kinematics(ee + step, rest=q[:7], iterations=20)
        # computed torque: the inertia-weighted PD acceleration, without gravity (the env adds it)
        qdd = np.zeros(9)
        qdd[:7] = self.KP * (q_star - q[:7]) - self.KD * qd[:7]
        c = env.sim.client
        full = np.asarray(c.calculateInverseDynamics(env.robot.body, q.tolist(), qd.tolist(), qdd.tolist()))
        grav = np.asarray(c.calculateInverseDynamics(env.robot.body, q.tolist(), [0.0] * 9, [0.0] * 9))
        tau = (full - grav)[:7] + 2.0 * qd[:7]  # cancel the env's joint damping
        a = np.zeros(11)
        a[:7] = tau / (2.0 * JOINT_TORQUE_SCALE)
        a[9:11] = -0.5 if close else 0.5
        return np.clip(a, -0.5, 0.5).astype(np.float32)
