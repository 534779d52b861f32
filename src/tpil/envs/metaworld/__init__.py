"""Meta-World (``pip install 'tpil[metaworld]'``) through :class:`~tpil.envs.adapter.EnvAdapter`:
``tpil collect metaworld/TASK`` for each of its 50 v3 tasks, all of which have a scripted policy.

* First-person view: the wrist camera ``gripperPOV``. Third-person views: the five fixed cameras
  (``--rig train``), nine drawn per trajectory (``--rig random``) or named ones (``--rig corner,topview``).
* Object and goal positions are drawn per trajectory from the task's own ranges, seeded by the
  trajectory's seed (Meta-World's ``seeded_rand_vec``); the goal is observable to the scripted expert.
* Episodes last 150 steps (Meta-World's own limit is 500); the scripted experts of reach-v3,
  button-press-topdown-v3, drawer-open-v3 and pick-place-v3 finish in 36-95.
* Success is Meta-World's ``info["success"]``; the distance of the continuous reward is the gripper's to
  the goal (``reach``) or the gripper's to the object plus the object's to the goal (every other task).
* The reward of a step is Meta-World's own dense reward (``--reward env``, the ceiling).

Importing this module imports neither MuJoCo nor Meta-World; :func:`adapter` does, after choosing the
OpenGL backend (:mod:`tpil.envs.metaworld.gl`).
"""

from __future__ import annotations

import importlib.util
import warnings
from functools import cache
from typing import Any

import numpy as np

from tpil.envs.adapter import EnvAdapter
from tpil.envs.metaworld.cameras import FIXED_RIG, FPV_CAMERA, MOVING, MetaWorldCameras
from tpil.envs.metaworld.gl import INSTALL, check_rendering, import_mujoco
from tpil.errors import TpilError

MAX_STEPS = 150
RIGS = ("train", "random")
__all__ = ["FIXED_RIG", "FPV_CAMERA", "MAX_STEPS", "RIGS", "adapter", "tasks"]


def _import() -> Any:
    if importlib.util.find_spec("metaworld") is None:
        raise TpilError(f"Meta-World is not installed: {INSTALL}")
    import_mujoco()  # its OpenGL backend chosen first
    import metaworld

    return metaworld


def tasks() -> list[str]:
    """Meta-World's v3 tasks that have a scripted policy."""
    _import()
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS
    from metaworld.policies import ENV_POLICY_MAP

    return sorted(t for t in ALL_V3_ENVIRONMENTS if t in ENV_POLICY_MAP)


class TaskEnv:
    """Factory of one task's env: positions drawn per reset from the task's ranges with the env's own
    seeded generator, the goal in the observation."""

    def __init__(self, task: str) -> None:
        self.task = task

    def __call__(self) -> _Seeded:
        _import()  # in a worker process too: the OpenGL backend before MuJoCo
        from metaworld.env_dict import ALL_V3_ENVIRONMENTS

        env = ALL_V3_ENVIRONMENTS[self.task]()
        env._partially_observable = False
        del env.sawyer_observation_space  # a cached property: recomputed with the goal observable
        env._freeze_rand_vec, env.seeded_rand_vec, env._set_task_called = False, True, True
        return _Seeded(env)


class _Seeded:
    """Meta-World's ``reset`` ignores its seed (``env.seed`` sets it): this passes it on."""

    def __init__(self, env: Any) -> None:
        self.env = env
        self.action_space, self.observation_space = env.action_space, env.observation_space

    def __getattr__(self, name: str) -> Any:
        return getattr(self.env, name)

    def reset(self, *, seed: int | None = None, options: Any = None) -> Any:
        if seed is not None:
            self.env.seed(seed)
        return self.env.reset()

    def step(self, action: Any) -> Any:
        return self.env.step(np.clip(action, -1.0, 1.0))

    def close(self) -> None:
        self.env.close()


class ScriptedExpert:
    """Meta-World's scripted policy for the task, on the env's own observation."""

    def __init__(self, task: str) -> None:
        from metaworld.policies import ENV_POLICY_MAP

        # the policies warn at every step that their gains exceed the action range, which act() clips
        warnings.filterwarnings("ignore", message=r"Constant\(s\) may be too high", category=UserWarning)
        self.policy = ENV_POLICY_MAP[task]()  # type: ignore[abstract]

    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        return np.clip(self.policy.get_action(obs), -1.0, 1.0).astype(np.float32)


class _Parts:
    """The task-specific callables of the adapter (classes, not closures, so that they pickle)."""

    def __init__(self, task: str) -> None:
        self.task = task

    def expert(self, env: Any) -> ScriptedExpert:
        return ScriptedExpert(self.task)

    def success(self, env: Any, info: Any) -> bool:
        return bool(info.get("success", 0.0) > 0)

    def distance(self, env: Any) -> float:
        tcp, goal = np.asarray(env.tcp_center), np.asarray(env._target_pos)
        if self.task.startswith("reach"):
            return float(np.linalg.norm(tcp - goal))
        obj = np.asarray(env._get_pos_objects()[:3])
        return float(np.linalg.norm(tcp - obj) + np.linalg.norm(obj - goal))

    def proprio(self, env: Any) -> np.ndarray:
        """The hand's position and the gripper's opening (0 closed, 1 open): the first four entries of
        Meta-World's own observation."""
        return np.asarray(env._get_curr_obs_combined_no_goal()[:4], dtype=np.float32)

    def displace(self, obs: np.ndarray, offset: np.ndarray) -> np.ndarray:
        """The scripted policies read the hand's position from the observation's first three entries:
        shifted by ``-offset``, they drive the hand along their path moved by ``offset``."""
        obs[:3] -= offset
        return obs

    def positions(self, env: Any) -> np.ndarray:
        """The gripper's centre and the task's first object."""
        return np.concatenate([np.asarray(env.tcp_center), np.asarray(env._get_pos_objects()[:3])])

    def cameras(self, env: Any, rig: str) -> MetaWorldCameras:
        return MetaWorldCameras(env, rig)

    def rig_problem(self, rig: str) -> str | None:
        """Why ``rig`` is not one of this task's rigs (None if it is)."""
        if rig in RIGS:
            return None
        fixed = _fixed_cameras(self.task)
        bad = [n.strip() for n in rig.split(",") if n.strip() not in fixed]
        if bad or not rig.strip():
            return (f"metaworld/{self.task} has no fixed camera {bad[0] if bad else rig!r}; give train, "
                    f"random or camera names from {', '.join(fixed)}")  # fmt: skip
        return None


@cache
def _fixed_cameras(task: str) -> tuple[str, ...]:
    """The task model's cameras that do not move with the arm (built once per task and process)."""
    import mujoco
    from metaworld.env_dict import ALL_V3_ENVIRONMENTS

    model = ALL_V3_ENVIRONMENTS[task]().model
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]
    return tuple(n for n in names if n not in MOVING)


def adapter(task: str) -> EnvAdapter:
    """The adapter of Meta-World task ``task`` (``reach-v3``); one line naming what is missing when
    Meta-World is not installed, no OpenGL backend works or the task is unknown."""
    _import()
    known = tasks()
    if task not in known:
        raise TpilError(f"ENV: Meta-World has no task {task!r}; its tasks: {', '.join(known)}")
    check_rendering()
    parts = _Parts(task)
    return EnvAdapter(
        name=f"metaworld/{task}",
        make=TaskEnv(task),
        cameras=parts.cameras,
        expert=parts.expert,
        success=parts.success,
        distance=parts.distance,
        max_steps=MAX_STEPS,
        rigs=RIGS,
        per_trajectory=("random",),
        fps=20.0,
        gamma=0.99,
        obs="h+proprio",  # the ladder's setting (docs/metaworld.md, "The learner")
        action_repeat=3,
        frame_stack=4,  # on h+proprio: the last 4 observations side by side, PPO's Gaussian from std 1
        log_std_init=0.0,
        demo_after_success=5,
        rig_problem=parts.rig_problem,
        proprio=parts.proprio,
        displace=parts.displace,
        positions=parts.positions,
    )
