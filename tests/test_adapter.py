"""An environment that is not ours, defined here and nowhere in the package, brought in through
:class:`tpil.envs.adapter.EnvAdapter`: collect (in worker processes), train, the reward check and PPO (in
subprocess envs) run on it unchanged."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces

from tpil.envs import adapter_of, register, resolve
from tpil.envs.adapter import AdaptedEnv, EnvAdapter
from tpil.errors import TpilError


class PointEnv(gym.Env[np.ndarray, np.ndarray]):
    """A point on the unit square steps towards a target (privileged observation: both positions)."""

    def __init__(self, speed: float = 0.15) -> None:
        self.speed = speed
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self.observation_space = spaces.Box(0.0, 1.0, (4,), dtype=np.float64)
        self.pos = np.zeros(2)
        self.target = np.ones(2)

    def _obs(self) -> np.ndarray:
        return np.concatenate([self.pos, self.target])

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        super().reset(seed=seed)
        self.pos = self.np_random.uniform(0.1, 0.4, 2)
        self.target = self.np_random.uniform(0.6, 0.9, 2)
        return self._obs(), {}

    def step(self, action: np.ndarray) -> Any:
        self.pos = np.clip(self.pos + self.speed * np.clip(action, -1, 1), 0.0, 1.0)
        d = float(np.linalg.norm(self.target - self.pos))
        return self._obs(), -d, False, False, {"solved": d < 0.08}


def _disc(img: np.ndarray, centre: np.ndarray, colour: tuple[int, int, int], r: float) -> None:
    s = img.shape[0]
    yy, xx = np.mgrid[0:s, 0:s] / s
    img[(xx - centre[0]) ** 2 + (yy - centre[1]) ** 2 < r**2] = colour


class PointCameras:
    """FPV: a window centred on the point (it moves with it); TPV ``k``: the whole square, mirrored and
    tinted per camera."""

    def __init__(self, env: PointEnv, rig: str) -> None:
        self.env, self.n = env, 3 if rig == "train" else 2

    def __len__(self) -> int:
        return self.n

    def _scene(self, size: int, origin: np.ndarray, scale: float, tint: int) -> np.ndarray:
        img = np.full((size, size, 3), 40 + tint, np.uint8)
        _disc(img, (self.env.target - origin) / scale, (250, 200, 0), 0.12)
        _disc(img, (self.env.pos - origin) / scale, (0, 120, 250), 0.08)
        return img

    def fpv(self, size: int) -> np.ndarray:
        return self._scene(size, self.env.pos - 0.5, 1.0, 0)

    def tpv(self, view: int, size: int) -> np.ndarray:
        img = self._scene(size, np.zeros(2), 1.0, 30 * view)
        return img[:, ::-1] if view % 2 else img

    def describe(self) -> list[dict[str, Any]]:
        return [{"mirrored": bool(k % 2), "tint": 30 * k} for k in range(self.n)]

    def redraw(self, rng: np.random.Generator) -> None:
        pass

    def close(self) -> None:
        pass


class Greedy:
    def reset(self) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        d = obs[2:] - obs[:2]
        return (d / max(float(np.linalg.norm(d)), 0.15)).astype(np.float32)


def _success(env: gym.Env[Any, Any], info: Any) -> bool:
    return bool(info["solved"])


def _distance(env: Any) -> float:
    return float(np.linalg.norm(env.target - env.pos))


TOY = EnvAdapter(
    name="toy-point-v0",
    make=PointEnv,
    cameras=PointCameras,
    expert=lambda env: Greedy(),
    success=_success,
    distance=_distance,
    max_steps=12,
    rigs=("train", "few"),
    gamma=0.9,
)


def test_an_adapted_env_steps_renders_and_rewards_as_a_tpil_env() -> None:
    env_id = register(TOY)
    assert env_id == "tpil/toy-point-v0" and resolve("toy-point-v0") == env_id and adapter_of(env_id) is TOY
    env = gym.make(env_id, image_size=16).unwrapped
    assert isinstance(env, AdaptedEnv)
    obs, info = env.reset(seed=3)
    assert obs.shape == (16, 16, 3) and obs.dtype == np.uint8
    assert env.render_tpv().shape == (3, 16, 16, 3) and len(env.tpv_cameras) == 3
    d0 = _distance(env.inner)
    _, reward, term, trunc, info = env.step(np.zeros(2, np.float32))
    assert reward == pytest.approx(-d0) and info == {"is_success": False, "continuous_reward": 0.0}
    toward = (env.inner.target - env.inner.pos) / d0
    _, _, _, _, info = env.step(toward.astype(np.float32))
    # the continuous reward: the share of the starting distance closed, in percent (0.15 of d0)
    assert info["continuous_reward"] == pytest.approx(100 * 0.15 / d0)
    env.close()
    few = gym.make(env_id, image_size=16, rig="few").unwrapped
    few.reset(seed=0)
    assert few.render_tpv().shape[0] == 2
    with pytest.raises(ValueError, match="rig must be one of train, few"):
        gym.make(env_id, image_size=16, rig="other")


def test_an_action_repeat_steps_the_outside_env_k_times_and_renders_once() -> None:
    env_id = register(TOY)
    env = gym.make(env_id, image_size=16, action_repeat=3, max_steps=2).unwrapped
    renders = []
    fpv = env.cams.fpv
    env.cams.fpv = lambda size: renders.append(size) or fpv(size)  # type: ignore[method-assign]
    env.reset(seed=3)
    start, target = env.inner.pos.copy(), env.inner.target.copy()
    _, reward, term, trunc, info = env.step(np.array([0.0, 1.0], np.float32))  # up, 0.15 a repeat
    ys = np.minimum(start[1] + 0.15 * np.arange(1, 4), 1.0)
    by_hand = -sum(float(np.hypot(target[0] - start[0], target[1] - y)) for y in ys)
    assert reward == pytest.approx(by_hand) and env.inner.pos[1] == pytest.approx(ys[-1])  # 3 steps, summed
    assert len(renders) == 2 and not (term or trunc)  # the reset's frame and one a step, not one a repeat
    _, _, term, trunc, _ = env.step(np.zeros(2, np.float32))
    assert trunc and not term  # max_steps counts the policy's steps: 2 of them, 6 of the outside env's
    env.reset(seed=3)
    d = (env.inner.target - env.inner.pos) / 0.15
    solving = gym.make(env_id, image_size=16, action_repeat=50, terminate_on_success=True).unwrapped
    solving.reset(seed=3)
    pos = solving.inner.pos.copy()
    _, _, term, _, info = solving.step((d / np.abs(d).max()).astype(np.float32))
    moved = np.linalg.norm(solving.inner.pos - pos) / 0.15
    assert term and info["is_success"] and moved < 50  # the repeats stop at the success
    with pytest.raises(ValueError, match="action_repeat must be at least 1"):
        gym.make(env_id, image_size=16, action_repeat=0)
    # an outside env that ends its own episodes (Meta-World: 500 steps) bounds the repeats
    from dataclasses import replace

    from tpil.rl.config import ImitateConfig
    from tpil.rl.envs import check_action_repeat

    class Limited(PointEnv):
        max_path_length = 20

    limited = register(replace(TOY, name="toy-limited-v0", make=Limited))
    gym.make(limited, image_size=16, action_repeat=1).close()  # 12 steps of 1: within 20
    with pytest.raises(ValueError, match="12 steps of 2 pass the env's own episode limit of 20"):
        gym.make(limited, image_size=16, action_repeat=2)
    with pytest.raises(TpilError, match="--action-repeat 2: 12 steps of 2 pass .* repeat at most 1 times"):
        check_action_repeat(limited, ImitateConfig(run="r", reward="env", action_repeat=2))
    check_action_repeat(limited, ImitateConfig(run="r", reward="env", action_repeat=2, episode_length=10))


def test_collect_train_reward_check_and_ppo_run_on_an_env_defined_outside_the_package(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    import tpil.envs as envs
    from tpil.data.collect import CollectConfig, collect
    from tpil.data.dataset import open_dataset
    from tpil.rl.check_config import RewardCheckConfig
    from tpil.rl.config import ImitateConfig
    from tpil.rl.imitate import imitate
    from tpil.rl.reward_check import reward_check
    from tpil.train import TrainConfig, train

    register(TOY)
    data = tmp_path / "toy.h5"
    summary = collect(CollectConfig(env="toy-point-v0", trajectories=5, views=3, size=16, out=str(data),
                                    workers=2, quiet=True), progress=False)  # fmt: skip
    assert summary["trajectories"] == 5 and summary["env_id"] == "tpil/toy-point-v0"
    assert summary["success_rate"] == 1.0  # the greedy expert reaches the target within 12 steps
    with open_dataset(data) as ds:
        t = ds[ds.split_names("train")[0]]
        assert t.tpv.shape[0] == 3 and t.fpv.shape[1:] == (16, 16, 3)
        assert json.loads(ds.attrs["tpv_cameras"])[1] == {"mirrored": True, "tint": 30}
    run = tmp_path / "rep"
    train(TrainConfig(data=str(data), out=str(run), steps=2, k=4, xi=2, groups=2, h_groups=2, h_views=2,
                      width=4, threads=1), progress=False)  # fmt: skip
    check = reward_check(RewardCheckConfig(run=str(run), reward="progress", episodes=2))
    assert check["env_id"] == "tpil/toy-point-v0"
    expert = [e for e in check["episodes"] if e["behaviour"] == "expert"]
    assert expert and all(e["success"] for e in expert)
    cfg = ImitateConfig(run=str(run), steps=64, n_envs=2, vec="subproc", eval_every=32, eval_episodes=2,
                        final_episodes=2, n_steps=32, batch_size=32, check_episodes=0)  # fmt: skip
    r = imitate(cfg, progress=False)
    assert r["episodes"] == 2 and r["config"]["gamma"] == 0.9  # the adapter's discount
    assert json.loads((run / "imitate-tpv" / "imitate.json").read_text())["episodes"] == 2
    # the adapter's frame stack and initial log std are its imitations' defaults, recorded resolved
    assert (r["config"]["frame_stack"], r["config"]["log_std_init"]) == (1, -1.0)
    monkeypatch.setitem(envs.ADAPTERS, TOY.env_id, replace(TOY, frame_stack=2, log_std_init=0.0))
    stacked = imitate(replace(cfg, steps=32, out=str(tmp_path / "stacked")), progress=False)
    assert (stacked["config"]["frame_stack"], stacked["config"]["log_std_init"]) == (2, 0.0)
    dims = [json.loads((d / "reward_config.json").read_text())["policy"]["obs_dim"]
            for d in (run / "imitate-tpv", tmp_path / "stacked")]  # fmt: skip
    assert dims[1] == 2 * dims[0] > 2 * 16  # the policy sees its last two observations (h and more)
    monkeypatch.setitem(envs.ADAPTERS, TOY.env_id, TOY)
    repeat = ImitateConfig(run=str(run), steps=64, n_envs=2, vec="subproc", eval_every=32, eval_episodes=2,
                           final_episodes=2, n_steps=32, batch_size=32, check_episodes=0, reward="env",
                           action_repeat=2, out=str(tmp_path / "repeat"))  # fmt: skip
    assert imitate(repeat, progress=False)["config"]["action_repeat"] == 2  # through the workers' envs
    # a learned reward at --action-repeat 2: the demonstration's every other frame and its last
    learned = replace(repeat, reward="progress", check_episodes=2, out=str(tmp_path / "repeat-learned"))
    r = imitate(learned, progress=False)
    with open_dataset(data) as ds:
        frames = len(ds[ds.split_names("test")[0]].fpv)
    rc = json.loads((tmp_path / "repeat-learned" / "reward_config.json").read_text())
    assert rc["action_repeat"] == 2 and rc["demo_length"] == (frames + 1) // 2 + (frames % 2 == 0)
    assert r["reward_check"]["episodes"] == 2
    with pytest.raises(TpilError, match="--no-auto-grasp switches off Panda's .* tpil/toy-point-v0 has no"):
        imitate(
            replace(repeat, auto_grasp=False, out=str(tmp_path / "repeat-grasp")), progress=False
        )  # refused before anything is written
    assert not (tmp_path / "repeat-grasp").exists()
    # the check at --action-repeat 2 sees the same expert every other step: half its steps, rounded up
    other = reward_check(RewardCheckConfig(run=str(run), reward="progress", episodes=2, action_repeat=2))
    steps = [[e["steps"] for e in c["episodes"] if e["behaviour"] == "expert"] for c in (check, other)]
    assert steps[1] == [(n + 1) // 2 for n in steps[0]] and min(steps[0]) > 2


def test_unknown_names_and_bad_adapters_are_refused() -> None:
    from tpil.data.collect import resolve_env_id

    with pytest.raises(TpilError, match="unknown environment 'nope'.*panda.*metaworld/TASK"):
        resolve_env_id("nope")
    with pytest.raises(ValueError, match="must start with 'train'"):
        EnvAdapter(name="x", make=PointEnv, cameras=PointCameras, expert=lambda e: Greedy(),
                   success=_success, distance=_distance, max_steps=5, rigs=("other",))  # fmt: skip


EP_TOY = replace(TOY, name="toy-entry-v0")


def test_an_adapter_published_as_an_entry_point_is_found_by_its_name(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.metadata

    ep = importlib.metadata.EntryPoint(name="toy-entry-v0", value=f"{__name__}:EP_TOY", group="tpil.envs")
    monkeypatch.setattr(
        importlib.metadata, "entry_points", lambda group=None: [ep] if group == "tpil.envs" else []
    )
    assert resolve("toy-entry-v0") == "tpil/toy-entry-v0"
    assert adapter_of("tpil/toy-entry-v0") is EP_TOY


def test_expert_noise_replaces_that_share_of_the_actions_by_seeded_random_ones() -> None:
    from tpil.data.collect import make_env, make_expert, rollout

    env = make_env(register(TOY), 16, {})
    expert = make_expert(env)
    clean = rollout(env, expert, 7, 1)["actions"]
    space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)  # PointEnv's, seeded as rollout seeds it
    space.seed(7)
    noisy = rollout(env, expert, 7, 1, noise=1.0)["actions"]
    np.testing.assert_array_equal(noisy, np.stack([space.sample() for _ in noisy]))
    np.testing.assert_array_equal(rollout(env, expert, 7, 1)["actions"], clean)  # noise 0: the expert's
    half = rollout(env, expert, 7, 1, noise=0.5)["actions"]
    np.testing.assert_array_equal(half, rollout(env, expert, 7, 1, noise=0.5)["actions"])  # seeded
    assert len(noisy) == 12 and not np.allclose(half[: len(clean)], clean[: len(half)])
    env.close()


def _shift_point(obs: np.ndarray, offset: np.ndarray) -> np.ndarray:
    obs[:2] -= offset[:2]
    return obs


def test_an_adapter_that_can_displace_the_hand_gives_an_off_path_expert() -> None:
    from tpil.envs import make_displaced

    plain = gym.make(register(TOY), image_size=16).unwrapped
    assert make_displaced(plain, (0.1, 0.0, 0.0)) is None and plain.positions() is None  # no displace
    plain.close()
    shifting = replace(TOY, name="toy-point-shifted-v0", displace=_shift_point,
                       positions=lambda env: np.concatenate([env.pos, env.target]))  # fmt: skip
    env = gym.make(register(shifting), image_size=16, max_steps=30).unwrapped

    def end(expert: Any) -> np.ndarray:
        env.reset(seed=2)
        expert.reset()
        for _ in range(25):
            env.step(expert.act())
        return np.asarray(env.positions())

    offset = np.array([-0.2, 0.1, 0.0])
    where = end(make_displaced(env, offset))
    target = where[2:]
    np.testing.assert_allclose(where[:2], target + offset[:2], atol=0.02)  # the point's path moved by offset
    back = end(make_displaced(env, offset, recover_after=3))  # off for 3 steps, then to the target
    np.testing.assert_allclose(back[:2], target, atol=0.08)
    env.close()
