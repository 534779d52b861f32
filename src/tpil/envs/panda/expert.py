"""Oracle experts: scripted policies with privileged state that act in their env's own action space."""

from __future__ import annotations

from dataclasses import replace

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


class _ShiftedHand:
    """The env as an expert sees it with its hand ``offset`` metres from where it really is: the expert
    then drives the real hand along its own path displaced by ``offset``."""

    def __init__(self, env: PandaPickEnv, offset: np.ndarray) -> None:
        self._env, self._offset = env, offset
        self.control, self.ee_step = env.control, env.ee_step
        self.robot = self

    def state(self) -> object:
        s = self._env.state()
        return replace(s, ee_position=s.ee_position - self._offset)

    def ee_pose(self) -> tuple[np.ndarray, tuple[float, ...]]:
        ee, orn = self._env.robot.ee_pose()
        return ee - self._offset, orn


class DisplacedExpert(PandaPickExpert):
    """The expert's path with the hand ``offset`` metres off it (end-effector control): it approaches,
    descends, closes and lifts beside the cube, never within the 2 cm auto-grasp reach of it, so frames
    like the expert's without the task done.

    :param recover_after: wander and recover instead: the hand is off the path for at most this many
        steps of the approach, then the expert takes over from where the hand is and does the task.
    """

    def __init__(self, env: PandaPickEnv, offset: tuple[float, float, float] = (0.04, 0.0, 0.0),
                 recover_after: int | None = None) -> None:  # fmt: skip
        self._real = env
        self._shifted = _ShiftedHand(env, np.asarray(offset, dtype=np.float64))
        self.recover_after = recover_after
        super().__init__(env)  # its reset() puts the shifted hand in place

    def reset(self) -> None:
        super().reset()
        self._t = 0
        self.env = self._shifted  # type: ignore[assignment]

    def act(self) -> np.ndarray:
        if self.recover_after is not None and (self._t >= self.recover_after or self.phase != "approach"):
            self.env = self._real
        self._t += 1
        return super().act()


def displaced_expert(env: PandaPickEnv, offset: tuple[float, float, float],
                     recover_after: int | None = None) -> DisplacedExpert | None:  # fmt: skip
    """The expert with its hand ``offset`` metres off its path (wandering off and back with
    ``recover_after``), or None in joint mode, where the hand cannot be placed."""
    if env.control != "ee":
        return None
    return DisplacedExpert(env, offset, recover_after)


class StallingExpert(PandaPickExpert):
    """The expert for its first ``steps`` steps, then still, with the gripper as it was."""

    def __init__(self, env: PandaPickEnv, steps: int) -> None:
        super().__init__(env)
        self.steps = int(steps)

    def reset(self) -> None:
        super().reset()
        self._t = 0

    def act(self) -> np.ndarray:
        self._t += 1
        if self._t <= self.steps:
            self._last = super().act()
            return self._last
        still = np.zeros_like(self._last)
        still[3:] = self._last[3:]  # hold the gripper command
        return still


class EmptyLiftExpert(PandaPickExpert):
    """The hand straight to where the expert's lift ends (above the cube, at the lift height), the gripper
    closed on nothing: the demonstration's end without the grasp."""

    def act(self) -> np.ndarray:
        s = self.env.state()
        goal = np.array([s.object_position[0], s.object_position[1], self.LIFT_HEIGHT])
        delta = np.clip((goal - s.ee_position) / self.env.ee_step, -self.speed, self.speed)
        return np.concatenate([delta, [1.0]]).astype(np.float32)


def off_path_experts(env: PandaPickEnv, demo_length: int) -> dict[str, PandaPickExpert]:
    """Behaviours that look like the expert's without doing the task (end-effector control only; none in
    joint mode): the reward check's off-path behaviours. ``demo_length``: the demonstration's frames (the
    stalling expert stops at half of them)."""
    if env.control != "ee":
        return {}
    return {
        "off path: hand 4 cm beside the expert's": DisplacedExpert(env),
        "off path: expert stops halfway": StallingExpert(env, max(1, demo_length // 2)),
        "off path: empty gripper at the lift point": EmptyLiftExpert(env),
    }
