from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from tpil.data.collect import CollectConfig, collect
from tpil.data.dataset import open_dataset
from tpil.envs import default_max_steps
from tpil.envs.blockworld import ACTIONS, ARENA, BlockWorldExpert, BlockWorldReachEnv


def collect_blockworld(out: Path, trajectories: int, views: int, size: int, **kw: Any) -> Path:
    """A small block-world dataset, one worker (the tests' common setup)."""
    collect(
        CollectConfig(
            env="blockworld", trajectories=trajectories, views=views, size=size, out=str(out), workers=1, **kw
        ),
        progress=False,
    )
    return out


def test_checkers_and_spaces() -> None:
    env = gym.make("tpil/BlockWorldReach-v0", image_size=32, max_steps=10).unwrapped
    gym_check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False)
    assert isinstance(env.action_space, gym.spaces.Discrete) and env.action_space.n == 6 == len(ACTIONS)
    env.close()


def test_determinism_and_render_shapes() -> None:
    def run(env: BlockWorldReachEnv, seed: int) -> tuple[np.ndarray, np.ndarray]:
        ex = BlockWorldExpert(env)
        obs, _ = env.reset(seed=seed)
        frames = [obs]
        for _ in range(6):
            obs, *_ = env.step(ex.act())
            frames.append(obs)
        return np.stack(frames), env.render_tpv()

    a, b = BlockWorldReachEnv(image_size=24), BlockWorldReachEnv(image_size=24)
    fa, ta = run(a, 5)
    run(b, 9)
    fb, tb = run(b, 5)
    np.testing.assert_array_equal(fa, fb)
    np.testing.assert_array_equal(ta, tb)
    assert fa.shape == (7, 24, 24, 3) and ta.shape == (8, 24, 24, 3) and fa.dtype == np.uint8
    a.close()
    b.close()


def test_tpv_poses_change_between_trajectories() -> None:
    env = BlockWorldReachEnv(image_size=16)
    env.reset(seed=1)
    m1 = env.tpv_view_matrices()
    env.reset(seed=2)
    m2 = env.tpv_view_matrices()
    assert m1.shape == (8, 16) and not np.allclose(m1, m2)
    env.close()


def test_moves_turns_and_collisions() -> None:
    env = BlockWorldReachEnv(image_size=16)
    env.reset(seed=0)
    env.yaw = 0.0
    x0 = env.pos.copy()
    env.step(ACTIONS.index("forward"))
    np.testing.assert_allclose(env.pos, x0 + [0.35, 0.0])
    env.step(ACTIONS.index("strafe_left"))
    np.testing.assert_allclose(env.pos, x0 + [0.35, 0.35])
    env.step(ACTIONS.index("turn_left"))
    assert env.yaw == pytest.approx(15.0)
    # walk into the west wall: the position stops at the wall and never leaves the arena
    env.yaw = 180.0
    for _ in range(30):
        env.step(ACTIONS.index("forward"))
    assert 0.3 - 1e-9 <= env.pos[0] < 0.7 and 0 < env.pos[1] < ARENA
    # a blocked cell cannot be entered
    i, j = env.pillar
    env.pos = np.array([i - 0.31, j + 0.5])
    env.yaw = 0.0
    env.step(ACTIONS.index("forward"))
    assert env.pos[0] < i
    env.close()


def test_expert_succeeds_on_95_percent() -> None:
    env = BlockWorldReachEnv(image_size=16)
    ex = BlockWorldExpert(env)
    wins = 0
    for seed in range(200, 220):
        env.reset(seed=seed)
        ex.reset()
        reached = False
        for _ in range(env.max_steps):
            _, _, _, _, info = env.step(ex.act())
            reached |= info["is_success"]
        wins += reached
    assert wins >= 19, f"expert reached the pillar in {wins}/20 episodes"
    env.close()


def test_collect_blockworld(tmp_path: Path) -> None:
    out = collect_blockworld(tmp_path / "bw.h5", 2, 3, 16, env_kwargs={"max_steps": 8})
    with open_dataset(out) as ds:
        assert ds.attrs["tpv_rig"] == "per-trajectory" and "tpv_cameras" not in ds.attrs
        t0, t1 = ds["traj_0000"], ds["traj_0001"]
        assert t0.actions.dtype == np.int64 and t0.actions.shape == (8,)
        assert t0.tpv.shape == (3, 8, 16, 16, 3)
        assert not np.allclose(t0.attrs["tpv_view_matrices"], t1.attrs["tpv_view_matrices"])


def test_train_evaluate_imitate_unchanged_on_blockworld(tmp_path: Path) -> None:
    """The representation and imitation steps take the block world as they are; Discrete -> categorical."""
    from tpil.evaluate import evaluate_run
    from tpil.rl.config import ImitateConfig
    from tpil.rl.imitate import imitate
    from tpil.train import TrainConfig, train

    data = collect_blockworld(tmp_path / "bw.h5", 5, 3, 32, env_kwargs={"max_steps": 10})
    run = tmp_path / "rep"
    train(
        TrainConfig(
            data=str(data), out=str(run), steps=2, k=4, xi=2, groups=2, h_groups=2, h_views=2, width=4
        ),
        progress=False,
    )
    summary = json.loads((run / "train_summary.json").read_text())
    assert evaluate_run(run)["alignment_error"] == pytest.approx(summary["alignment_error"])
    cfg = ImitateConfig(
        check_episodes=0,
        run=str(run),
        demo="tpv",
        steps=128,
        n_envs=2,
        vec="dummy",
        eval_every=64,
        eval_episodes=2,
        final_episodes=2,
        n_steps=64,
        batch_size=64,
    )
    r = imitate(cfg, progress=False)
    assert r["episodes"] == 2 and r["success_rate"] in (0.0, 0.5, 1.0)
    assert r["config"]["gamma"] == 0.99  # the block world's discount, not Panda's 0.95
    # the block world's default observation: h, the player's position and heading (x, y, cos, sin), then
    # the ordered reward's fraction of the demonstration
    reward_config = json.loads((run / "imitate-tpv" / "reward_config.json").read_text())
    assert r["config"]["obs"] == "h+proprio" and reward_config["policy"]["obs_dim"] == 16 + 4 + 1
    from tpil.errors import TpilError

    repeat = ImitateConfig(run=str(run), reward="env", action_repeat=2, out=str(tmp_path / "x"))
    with pytest.raises(TpilError, match="tpil/BlockWorldReach-v0 steps one action a step"):
        imitate(repeat, progress=False)  # refused before any env or output exists
    assert not (tmp_path / "x").exists()
    from safetensors.numpy import load_file

    policy = load_file(str(run / "imitate-tpv" / "policy.safetensors"))
    assert policy["policy.action_net.weight"].shape == (6, 64)  # categorical over the 6 actions, 64-64 policy
    assert "policy.log_std" not in policy


def _ndc(view: np.ndarray, proj: np.ndarray, point: tuple[float, float, float]) -> np.ndarray:
    """Normalised device coordinates of a world point (PyBullet matrices are column-major, flattened)."""
    v, p = np.asarray(view).reshape(4, 4).T, np.asarray(proj).reshape(4, 4).T
    clip = p @ v @ np.array([*point, 1.0])
    assert clip[3] > 0, "point behind the camera"
    return np.asarray(clip[:3] / clip[3])


def test_every_tpv_camera_frames_the_player_and_the_pillar() -> None:
    env = BlockWorldReachEnv(image_size=16)
    for seed in range(10):
        env.reset(seed=seed)
        pillar = (float(env.pillar[0] + 0.5), float(env.pillar[1] + 0.5), 1.5)
        player = (float(env.pos[0]), float(env.pos[1]), 0.9)
        for view, proj in zip(env.tpv_view_matrices(), env.tpv_projection_matrices(), strict=True):
            for point in (player, pillar):
                xy = _ndc(view, proj, point)[:2]
                assert np.all(np.abs(xy) < 1.0), f"seed {seed}: {point} outside a TPV frame ({xy})"
    env.close()


def test_trajectories_end_at_the_first_success(tmp_path: Path) -> None:
    """The block world's default: a demonstration ends on its first frame at the pillar (past it the
    expert only turns on the spot); ``after_success`` keeps more frames, -1 the whole episode."""
    lengths = {}
    for after in (None, 3, -1):
        out = collect_blockworld(tmp_path / f"bw{after}.h5", 2, 1, 16, after_success=after)
        with open_dataset(out) as ds:
            lengths[after] = []
            for name in ds.names:
                t = ds[name]
                success = t.state("is_success")
                first = int(np.argmax(success))
                assert success.any() and not success[:first].any()
                assert len(t.actions) == len(success) == t.fpv.shape[0] == t.tpv.shape[1]
                lengths[after].append(t.length)
                if after is None:
                    assert first == t.length - 1
                elif after == 3:
                    assert first == t.length - 4 and success[first:].all()
                else:
                    assert t.length == default_max_steps("tpil/BlockWorldReach-v0") == 100
    assert [n + 3 for n in lengths[None]] == lengths[3]


def test_privileged_state_observation_is_the_pillar_in_the_players_frame() -> None:
    """--obs state in the block world: a pillar straight ahead at 3 m reads (ahead 3, left 0); after a
    90-degree turn to the left it lies to the right (left -3); the trees follow as cell centres."""
    env = BlockWorldReachEnv(image_size=16, observation="state", terminate_on_success=True)
    assert env.observation_space.shape == (9 + 2 * len(env.trees),)
    env.pillar = np.array([8, 5])  # centre (8.5, 5.5)
    env.pos, env.yaw = np.array([5.5, 5.5]), 0.0
    obs = env._obs()
    np.testing.assert_allclose(obs[:9], [5.5, 5.5, 1, 0, 8.5, 5.5, 3.0, 0.0, 2.5], atol=1e-5)
    np.testing.assert_allclose(obs[9:11], np.asarray(env.trees[0]) + 0.5)
    env.yaw = 90.0
    np.testing.assert_allclose(env._obs()[6:8], [0.0, -3.0], atol=1e-5)
    env.close()
