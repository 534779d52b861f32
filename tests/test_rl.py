from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv

from tpil.rl.reward import EmbeddingReward, cosine


class CountingEnv(gym.Env[np.ndarray, np.ndarray]):
    """Frames filled with 10 * t + offset; episodes of 3 steps."""

    def __init__(self, offset: int) -> None:
        self.offset = offset
        self.observation_space = spaces.Box(0, 255, (2, 2, 3), dtype=np.uint8)
        self.action_space = spaces.Box(-1, 1, (1,), dtype=np.float32)
        self.t = 0

    def _obs(self) -> np.ndarray:
        return np.full((2, 2, 3), 10 * self.t + self.offset, dtype=np.uint8)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        super().reset(seed=seed)
        self.t = 0
        return self._obs(), {}

    def step(self, action: np.ndarray) -> Any:
        self.t += 1
        return self._obs(), -1.0, False, self.t >= 3, {"is_success": self.t == 2}


def encoder(frames: np.ndarray) -> np.ndarray:
    """h = [pixel value, 10]: the cosine with a reference [r, 10] is easy to compute by hand."""
    v = frames.reshape(len(frames), -1)[:, 0].astype(np.float32)
    return np.stack([v, np.full_like(v, 10.0)], axis=1)


def test_reward_hand_computed_and_batched() -> None:
    venv = DummyVecEnv([lambda: CountingEnv(0), lambda: CountingEnv(5)])
    demo = np.array([[0.0, 10.0], [10.0, 10.0]], dtype=np.float32)  # 2 frames: past the end -> last frame
    xi = float(np.cos(np.pi / 8))  # 22.5 degrees
    env = EmbeddingReward(venv, encoder, demo, xi)
    obs = env.reset()
    np.testing.assert_allclose(obs, [[0, 10], [5, 10]])
    act = np.zeros((2, 1), dtype=np.float32)

    def expected(values: list[int], t: int) -> list[float]:
        ref = demo[min(t, 1)]
        return [float(cosine(np.array([[v, 10.0]]), ref[None])[0] >= xi) for v in values]

    # step 1: frames 10 and 15 vs demo[1] = [10, 10]: angles 0 and ~11 degrees -> 1, 1
    obs, r, d, infos = env.step(act)
    np.testing.assert_allclose(r, expected([10, 15], 1))
    np.testing.assert_allclose(r, [1.0, 1.0])
    assert infos[0]["env_reward"] == -1.0 and infos[0]["learned_reward"] == 1.0
    # step 2: frames 20, 25 vs the last demo frame [10, 10]: angles 18.4 and 23.2 degrees -> 1, 0
    obs, r, d, infos = env.step(act)
    np.testing.assert_allclose(r, [1.0, 0.0])
    assert infos[0]["is_success"]
    # step 3 ends the episodes: the reward uses the final frames 30, 35 (not the reset ones), the returned
    # observation is the reset frame's code, and the terminal observation is the final frame's code
    obs, r, d, infos = env.step(act)
    assert d.all()
    np.testing.assert_allclose(r, expected([30, 35], 3))
    np.testing.assert_allclose(obs, [[0, 10], [5, 10]])
    np.testing.assert_allclose(infos[1]["terminal_observation"], [35, 10])
    # the clock restarted: the next step compares with demo[1] again
    obs, r, d, infos = env.step(act)
    np.testing.assert_allclose(r, [1.0, 1.0])
    assert env.observation_space.shape == (2,)


@pytest.mark.parametrize("demo", ["tpv", "fpv"])
def test_imitate_smoke(tiny_dataset: Path, tmp_path: Path, demo: str) -> None:
    from tpil.rl.imitate import ImitateConfig, imitate
    from tpil.train import TrainConfig, train

    run = tmp_path / "rep"
    train(
        TrainConfig(
            data=str(tiny_dataset), out=str(run), steps=2, k=4, xi=2, groups=2, h_groups=2, h_views=2, width=4
        ),
        progress=False,
    )
    cfg = ImitateConfig(
        run=str(run),
        demo=demo,
        steps=256,
        n_envs=2,
        vec="dummy",
        eval_every=128,
        eval_episodes=2,
        final_episodes=4,
        n_steps=64,
        batch_size=64,
    )
    r = imitate(cfg, progress=False)
    out = run / f"imitate-{demo}"
    saved = json.loads((out / "imitate.json").read_text())
    assert saved["episodes"] == 4 and 0.0 <= saved["success_rate"] <= 1.0
    assert r["demo_traj"] in ("traj_0000", "traj_0001", "traj_0002", "traj_0003", "traj_0004")
    rc = json.loads((out / "reward_config.json").read_text())
    assert rc["demo"] == demo and rc["xi_r"] == r["xi_r"]
    for f in ("best_model.zip", "policy.safetensors"):
        assert (out / f).exists()


def test_imitate_bad_inputs(tiny_dataset: Path, tmp_path: Path) -> None:
    def cli(*a: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(
            [sys.executable, "-m", "tpil.cli", *a], capture_output=True, text=True, timeout=300
        )

    r = cli("imitate", str(tmp_path))
    assert r.returncode == 2 and "not a run directory" in r.stderr
    from tpil.train import TrainConfig, train

    run = tmp_path / "rep"
    train(
        TrainConfig(
            data=str(tiny_dataset), out=str(run), steps=1, k=4, xi=2, groups=1, h_groups=1, h_views=2, width=4
        ),
        progress=False,
    )
    r = cli("imitate", str(run), "--demo-traj", "nope", "--steps", "10")
    assert r.returncode == 2 and "no trajectory named 'nope'" in r.stderr and len(r.stderr.splitlines()) == 1
    r = cli("imitate", str(run), "--demo", "side")
    assert r.returncode == 2 and "--demo" in r.stderr
