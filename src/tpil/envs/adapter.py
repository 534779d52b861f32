"""Bring an environment that is not ours: :class:`EnvAdapter` turns any Gymnasium env with cameras into a
tpil multi-view env, so that collection, training, the reward check, imitation and ``reproduce`` run on it
with no other change.

You give an adapter:

* ``make(**kwargs)``: a factory for the outside env (its own observation is the privileged state the
  expert reads and ``--obs state`` learns from);
* ``cameras(env, rig)``: a :class:`Cameras` object that renders the first-person camera and each
  third-person camera of the named ``rig`` at a given size;
* ``expert(env)``: an object with ``reset()`` and ``act(obs) -> action``, ``obs`` the outside env's own
  observation;
* ``success(env, info) -> bool``, from the outside env's ``info`` after a step;
* ``distance(env) -> float``: the agent's distance to the task's target; the continuous reward of the
  paper's Table III is the share of the starting distance closed at best, in percent (normalised per
  episode);
* optionally ``proprio(env) -> array``: the agent's own body state (a hand's position, a gripper's
  opening), what ``tpil imitate --obs h+proprio`` appends to the state code;
* optionally ``displace(obs, offset) -> obs``: the outside observation as the expert should read it for
  its hand to end up ``offset`` (x, y, z metres) off its path (a hand position shifted by ``-offset``),
  and ``positions(env) -> array``: the hand's and the object's positions. With them, ``tpil evaluate
  --off-path`` probes the env's codes off the expert's path.

``register(adapter)`` makes ``tpil/<name>`` a Gymnasium id and ``<name>`` a name that ``tpil collect``
takes. Processes that tpil starts (collection workers, PPO's vectorised envs) receive the adapter with
their job, so an adapter defined in a script works there too. For the command line, a package publishes
its adapters under the ``tpil.envs`` entry-point group (``name = "module:ADAPTER"``); tpil loads one the
first time its name is asked for. docs/architecture.md, "Adding an environment", has an example.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, ClassVar, Protocol

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from tpil.envs.base import MultiViewEnv


class Cameras(Protocol):
    """The cameras of one adapted env, for one rig. Images are (S, S, 3) uint8."""

    def __len__(self) -> int:
        """The number of third-person cameras."""

    def fpv(self, size: int) -> np.ndarray:
        """The first-person camera's image."""

    def tpv(self, view: int, size: int) -> np.ndarray:
        """Third-person camera ``view``'s image."""

    def describe(self) -> list[dict[str, Any]]:
        """One JSON-able record per third-person camera (stored with every trajectory)."""

    def redraw(self, rng: np.random.Generator) -> None:
        """A per-trajectory rig draws its poses anew here (called at every reset); a fixed rig does
        nothing."""

    def close(self) -> None:
        """Free the renderers."""


class Expert(Protocol):
    def reset(self) -> None: ...

    def act(self, obs: Any) -> Any: ...


@dataclass(frozen=True)
class EnvAdapter:
    """How tpil drives an outside env (the module's docstring says what each part is).

    :param name: what ``tpil collect`` takes (``toy``, ``metaworld/reach-v3``); the Gymnasium id is
        ``tpil/`` + the name with ``/`` as ``-``.
    :param max_steps: the episode length (PPO's, and the longest a collected trajectory can be).
    :param rigs: the ``rig`` names ``cameras`` accepts; the first is the default (``train``).
    :param per_trajectory: the rigs whose poses :meth:`Cameras.redraw` draws at every reset.
    :param fps: frames per second of the recorded videos.
    :param gamma: PPO's discount for this env.
    :param obs: ``tpil imitate``'s policy observation on this env when ``--obs`` is not given (None: ``h``).
    :param action_repeat: ``tpil imitate``'s action repeat on this env when ``--action-repeat`` is not given.
    :param frame_stack: ``tpil imitate``'s frame stack on this env's image observations (``h``,
        ``h+proprio``) when ``--frame-stack`` is not given; the privileged state keeps 1.
    :param log_std_init: ``tpil imitate``'s initial log standard deviation of PPO's Gaussian on this env when
        ``--log-std-init`` is not given (None: tpil's own, -1).
    :param demo_after_success: frames a collected demonstration keeps after the expert's first success
        (None: the whole episode).
    :param make_kwargs: keyword arguments for ``make``.
    :param rig_problem: ``rig -> None`` when ``cameras`` takes the rig, else why not (one line); for
        adapters that take more than the names of ``rigs`` (Meta-World: a list of camera names). Default:
        the names of ``rigs``.
    :param proprio: ``env -> array``, the agent's own body state (``--obs h+proprio``); None: the env
        reports none.
    :param displace: ``(obs, offset) -> obs``, the expert's observation with its hand ``offset`` off
        its path; None: the env cannot place its hand (no off-path probe).
    :param positions: ``env -> array``, the hand's and the object's positions (metres), for the probe's
        state distances.
    """

    name: str
    make: Callable[..., Any]  # a gym.Env, or anything with its reset, step, spaces and close
    cameras: Callable[[gym.Env[Any, Any], str], Cameras]
    expert: Callable[[gym.Env[Any, Any]], Expert]
    success: Callable[[gym.Env[Any, Any], Mapping[str, Any]], bool]
    distance: Callable[[gym.Env[Any, Any]], float]
    max_steps: int
    rigs: tuple[str, ...] = ("train",)
    per_trajectory: tuple[str, ...] = ()
    fps: float = 10.0
    gamma: float = 0.99
    obs: str | None = None
    action_repeat: int = 1
    frame_stack: int = 1
    log_std_init: float | None = None
    demo_after_success: int | None = None
    make_kwargs: Mapping[str, Any] = field(default_factory=dict)
    rig_problem: Callable[[str], str | None] | None = None
    proprio: Callable[[gym.Env[Any, Any]], np.ndarray] | None = None
    displace: Callable[[Any, np.ndarray], Any] | None = None
    positions: Callable[[gym.Env[Any, Any]], np.ndarray] | None = None

    @property
    def env_id(self) -> str:
        return "tpil/" + self.name.replace("/", "-")

    def __post_init__(self) -> None:
        if not self.name or any(c.isspace() for c in self.name):
            raise ValueError(f"EnvAdapter.name must be a non-empty word, got {self.name!r}")
        if self.max_steps < 1:
            raise ValueError(f"EnvAdapter.max_steps must be at least 1, got {self.max_steps}")
        if not self.rigs or self.rigs[0] != "train":
            raise ValueError(f"EnvAdapter.rigs must start with 'train' (the default), got {self.rigs}")

    def check_rig(self, rig: str) -> str | None:
        """Why ``rig`` is not a rig of this env (None if it is)."""
        if self.rig_problem is not None:
            return self.rig_problem(rig)
        return None if rig in self.rigs else f"rig must be one of {', '.join(self.rigs)}, got {rig!r}"


@dataclass(frozen=True)
class AdaptedState:
    """What the dataset records per step of an adapted env: the outside env's observation, the distance
    to the target, the continuous reward so far and success."""

    observation: np.ndarray
    distance: float
    continuous_reward: float
    is_success: bool


class AdaptedEnv(MultiViewEnv[Any]):
    """An outside env as a tpil env: the observation is the first-person image (or, with
    ``observation="state"``, the outside env's own observation), ``info`` carries ``is_success`` and
    ``continuous_reward``, the reward is the outside env's own (the ceiling's ``--reward env``).

    :param adapter: the :class:`EnvAdapter`.
    :param image_size: side of the square images.
    :param max_steps: episode length (default: the adapter's).
    :param terminate_on_success: end the episode at the first success.
    :param rig: one of the adapter's ``rigs``.
    :param observation: ``fpv`` or ``state``.
    :param action_repeat: outside-env steps per step, the same action each, one render at the end (the
        outside env's rewards summed; success if any of them succeeded); ``max_steps`` counts steps.
    """

    rigs: ClassVar[tuple[str, ...]] = ()  # per adapter: see ``adapter.rigs``

    def __init__(
        self,
        adapter: EnvAdapter,
        image_size: int = 64,
        max_steps: int | None = None,
        terminate_on_success: bool = False,
        render_mode: str | None = None,
        render_size: int = 256,
        rig: str = "train",
        observation: str = "fpv",
        action_repeat: int = 1,
    ) -> None:
        problem = adapter.check_rig(rig)
        if problem:
            raise ValueError(problem)
        if observation not in ("fpv", "state"):
            raise ValueError(f"observation must be 'fpv' or 'state', got {observation!r}")
        if action_repeat < 1:
            raise ValueError(f"action_repeat must be at least 1, got {action_repeat}")
        self.action_repeat = int(action_repeat)
        self._init_common(image_size, max_steps or adapter.max_steps, terminate_on_success, render_mode,
                          render_size)  # fmt: skip
        self.adapter, self.rig_name, self.observation = adapter, rig, observation
        self.tpv_rig = "per-trajectory" if rig in adapter.per_trajectory else "fixed"
        self.demo_after_success = adapter.demo_after_success  # type: ignore[misc]
        self.metadata = {**self.metadata, "render_fps": adapter.fps}
        self.inner = adapter.make(**adapter.make_kwargs)
        problem = repeat_problem(self.inner, self.max_steps, self.action_repeat)
        if problem:
            self.inner.close()
            raise ValueError(problem)
        self.cams = adapter.cameras(self.inner, rig)
        self.action_space = self.inner.action_space
        if observation == "state":
            self.observation_space = self.inner.observation_space
        else:
            self.observation_space = spaces.Box(0, 255, (self.image_size,) * 2 + (3,), dtype=np.uint8)
        self._obs: Any = None
        self._success = False
        self._cont = 0.0
        self._distance = 0.0  # the distance to the target after the last reset or step

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[Any, dict[str, Any]]:
        super().reset(seed=seed)
        self._obs, _ = self.inner.reset(seed=seed)
        self.cams.redraw(self.np_random)
        self._steps, self._success, self._cont = 0, False, 0.0
        self._distance = float(self.adapter.distance(self.inner))
        self._start_progress(self._distance)
        return self._observe(), self._info()

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        total, success, terminated, truncated = 0.0, False, False, False
        for _ in range(self.action_repeat):  # the frame is rendered once, after the last repeat
            self._obs, reward, term, trunc, info = self.inner.step(action)
            total += float(reward)
            success = success or bool(self.adapter.success(self.inner, info))
            terminated, truncated = bool(term), bool(trunc)
            if terminated or truncated or (success and self.terminate_on_success):
                break
        self._steps += 1
        self._success = success
        self._distance = float(self.adapter.distance(self.inner))
        self._cont = self._progress(self._distance)
        terminated = terminated or (self.terminate_on_success and self._success)
        truncated = truncated or self._steps >= self.max_steps
        return self._observe(), total, terminated, truncated, self._info()

    def _info(self) -> dict[str, Any]:
        info: dict[str, Any] = {"is_success": self._success, "continuous_reward": self._cont}
        if self.adapter.proprio is not None:
            info["proprio"] = np.asarray(self.adapter.proprio(self.inner), dtype=np.float32)
        return info

    def _observe(self) -> Any:
        if self.observation == "state":
            return np.asarray(self._obs, dtype=np.float32)
        return self.render_fpv()

    @property
    def inner_observation(self) -> Any:
        """The outside env's own observation of this step (what the expert reads)."""
        return self._obs

    def render_fpv(self, size: int | None = None) -> np.ndarray:
        return self.cams.fpv(size or self.image_size)

    def render_tpv(self, views: list[int] | None = None, size: int | None = None) -> np.ndarray:
        idx = range(len(self.cams)) if views is None else views
        return np.stack([self.cams.tpv(i, size or self.image_size) for i in idx])

    def render(self) -> np.ndarray | None:
        return self.render_tpv([0], self.render_size)[0] if self.render_mode == "rgb_array" else None

    @property
    def tpv_cameras(self) -> Sequence[dict[str, Any]]:
        return self.cams.describe()

    def tpv_view_matrices(self) -> np.ndarray:
        return _matrices(self.cams, "view_matrix")

    def tpv_projection_matrices(self) -> np.ndarray:
        return _matrices(self.cams, "projection_matrix")

    def state(self) -> AdaptedState:
        obs = np.asarray(self._obs, dtype=np.float64).reshape(-1)
        return AdaptedState(obs, self._distance, self._cont, self._success)

    def make_expert(self) -> AdaptedExpert:
        return AdaptedExpert(self)

    def make_displaced_expert(self, offset: tuple[float, ...], recover_after: int | None = None
                              ) -> DisplacedAdaptedExpert | None:  # fmt: skip
        """The expert with its hand ``offset`` off its path (for ``recover_after`` steps only, when
        given); None where the adapter has no ``displace``."""
        if self.adapter.displace is None:
            return None
        return DisplacedAdaptedExpert(self, np.asarray(offset, dtype=np.float64), recover_after)

    def positions(self) -> np.ndarray | None:
        """The hand's and the object's positions now (None where the adapter gives none)."""
        if self.adapter.positions is None:
            return None
        return np.asarray(self.adapter.positions(self.inner), dtype=np.float64).reshape(-1)

    def close(self) -> None:
        self.cams.close()
        self.inner.close()


def repeat_problem(inner: Any, max_steps: int, action_repeat: int) -> str | None:
    """Why ``max_steps`` steps of ``action_repeat`` outside steps each cannot run (None: they can): an
    outside env that ends its episodes itself (Meta-World's ``max_path_length``, 500) would cut them."""
    limit = getattr(inner, "max_path_length", None)
    if isinstance(limit, int) and max_steps * action_repeat > limit:
        return (f"{max_steps} steps of {action_repeat} pass the env's own episode limit of {limit} steps: "
                f"repeat at most {max(limit // max_steps, 1)} times, or shorten the episodes")  # fmt: skip
    return None


def _matrices(cams: Cameras, key: str) -> np.ndarray:
    """(V, 16) column-major OpenGL matrices from the cameras' records (NaN where a record has none)."""
    rows = [np.asarray(d.get(key, [np.nan] * 16), dtype=np.float32).reshape(16) for d in cams.describe()]
    return np.stack(rows) if rows else np.zeros((0, 16), np.float32)


class AdaptedExpert:
    """The adapter's expert behind tpil's expert API (``reset()``, ``act()``): it reads the outside env's
    own observation."""

    def __init__(self, env: AdaptedEnv) -> None:
        self.env = env
        self.policy = env.adapter.expert(env.inner)

    def reset(self) -> None:
        self.policy.reset()

    def act(self) -> Any:
        return self.policy.act(self.env.inner_observation)


class DisplacedAdaptedExpert(AdaptedExpert):
    """The adapter's expert reading an observation whose hand is ``offset`` from where it is (the
    adapter's ``displace``): it drives the real hand along its path moved by ``offset``; with
    ``recover_after``, for that many steps, then on the true observation (it recovers)."""

    def __init__(self, env: AdaptedEnv, offset: np.ndarray, recover_after: int | None = None) -> None:
        super().__init__(env)
        self.offset, self.recover_after, self._t = offset, recover_after, 0

    def reset(self) -> None:
        super().reset()
        self._t = 0

    def act(self) -> Any:
        obs = self.env.inner_observation
        displace = self.env.adapter.displace
        assert displace is not None
        if self.recover_after is None or self._t < self.recover_after:
            obs = displace(np.array(obs, copy=True), self.offset)
        self._t += 1
        return self.policy.act(obs)
