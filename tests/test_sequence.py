"""Episode-level rewards (``--reward ot``, ``temporal-ot``): the transport plan against one computed by
hand, what they pay, and PPO's rollouts relabelled with them."""

from __future__ import annotations

import itertools
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3 import PPO
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import DummyVecEnv

from tpil.rl.learn import EpisodicRelabel
from tpil.rl.rewards import make_reward
from tpil.rl.rewards.episodic import band_mask, cost_matrix, ot_rewards, transport_plan
from tpil.rl.wrapper import EmbeddingReward


def test_the_plan_of_a_3x3_case_is_the_assignment_found_by_hand() -> None:
    # costs whose best assignment, over the 6 permutations, is 0->1, 1->2, 2->0 (total 0.3; the next best
    # costs at least 1.3 more): at reg 0.05 the entropic plan is that permutation with weight 1/3, to 1e-6
    cost = np.array([[1.5, 0.1, 2.0], [1.4, 1.6, 0.1], [0.1, 1.8, 1.7]])
    totals = {p: sum(cost[i, j] for i, j in enumerate(p)) for p in itertools.permutations(range(3))}
    best = min(totals, key=lambda p: totals[p])
    assert best == (1, 2, 0) and sorted(totals.values())[1] - totals[best] > 1.3
    want = np.zeros((3, 3))
    want[[0, 1, 2], [1, 2, 0]] = 1 / 3
    np.testing.assert_allclose(transport_plan(cost), want, atol=1e-6)
    # the band of temporal-ot: pairs more than 0.2 apart in normalised time are forbidden; the diagonal
    # is all that is left of a 3x3 plan, whatever its costs
    i, j = np.indices((11, 11))
    assert band_mask(11, 11).tolist() == (abs(i - j) <= 2).tolist()  # 0.2 of 10 frames either side
    assert band_mask(1, 4).all() and band_mask(2, 5).sum(axis=1).min() >= 1  # always a feasible plan
    # on 3 frames the band is one frame wide: the plan keeps to the diagonal and its neighbours
    plan = transport_plan(cost, band_mask(3, 3))
    assert plan[0, 2] < 1e-9 and plan[2, 0] < 1e-9 and abs(plan.sum() - 1) < 1e-9


def test_what_ot_and_temporal_ot_pay() -> None:
    demo = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])  # costs 1 - cos: 0, 1, 2 apart
    assert np.allclose(cost_matrix(demo, demo), [[0, 1, 2], [1, 0, 1], [2, 1, 0]])
    np.testing.assert_allclose(ot_rewards(demo, demo), 0.0, atol=1e-6)  # the demonstration itself
    # every frame at the demonstration's end: each must carry a third to every frame, mean cost 1
    np.testing.assert_allclose(ot_rewards(demo[[2, 2, 2]], demo), -1.0, atol=1e-6)
    # order: plain OT pays a reversed episode in full; temporal-ot, its plan kept within 2 of 10 frames of
    # the diagonal, pays at most the cost of pairing each frame with a demonstration frame 2 from its
    # mirror image (frames 18 degrees apart on a half circle)
    a = np.radians(18.0 * np.arange(11))
    circle = np.stack([np.cos(a), np.sin(a)], axis=1)
    np.testing.assert_allclose(ot_rewards(circle[::-1], circle), 0.0, atol=0.03)  # entropic blur only
    rev = ot_rewards(circle[::-1], circle, "temporal-ot")
    mirrored = 1 - np.cos(np.radians(np.maximum(np.abs(36.0 * np.arange(11) - 180.0) - 36.0, 0.0)))
    assert np.all(rev <= -mirrored + 1e-3) and rev.sum() < -5.0
    # the reward's own episode API: frames after the reset frame
    ep = np.concatenate([demo[:1], demo])
    np.testing.assert_allclose(
        make_reward("temporal-ot", demo).episode(ep), ot_rewards(demo, demo, "temporal-ot")
    )
    # a step pays nothing and moves the timestep on: the whole episode is paid when it ends
    ot = make_reward("ot", demo)
    rewards, t = ot.step(demo[:3], np.array([0, 1, 4]))
    assert ot.paid_at_end and rewards.tolist() == [0.0, 0.0, 0.0] and t.tolist() == [1, 2, 5]


def test_hold_meets_a_longer_episode_at_the_demonstrations_own_pace() -> None:
    demo = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0]])  # e0, e1, e2: costs 0, 1, 2 apart
    held, slowed = demo[[0, 1, 2, 2, 2, 2]], demo[[0, 0, 1, 1, 2, 2]]  # 6-frame episodes
    for kind in ("ot", "temporal-ot"):
        # the demonstration at its pace, then its end held: all a held demonstration pays is the blur
        np.testing.assert_allclose(ot_rewards(held, demo, kind, pace="hold"), 0.0, atol=1e-3)
        np.testing.assert_allclose(ot_rewards(slowed, demo, kind), 0.0, atol=1e-3)  # stretch's match
    # by hand, plain OT: stretch weighs e0, e1, e2 a third each, so the held episode (e2 four sixths) moves
    # a sixth from e2 to e1 (cost 1) and a sixth to e0 (cost 2); hold pads the demonstration to
    # e0, e1, e2, e2, e2, e2, so the slowed one moves a sixth of e0 and a sixth of e1 onto e2: 3 / 6 each,
    # and a frame pays 6 times its row's cost
    assert abs(ot_rewards(held, demo, "ot").sum() + 3.0) < 1e-2
    assert abs(ot_rewards(slowed, demo, "ot", pace="hold").sum() + 3.0) < 1e-2
    # an episode no longer than the demonstration meets all of it under either pace
    short = demo[[0, 2]]
    np.testing.assert_allclose(ot_rewards(short, demo, pace="hold"), ot_rewards(short, demo))
    # the reward's own API carries the pace (frames after the reset frame)
    ep = np.concatenate([demo[:1], held])
    np.testing.assert_allclose(make_reward("temporal-ot", demo, pace="hold").episode(ep), 0.0, atol=1e-3)


class Ending(gym.Env[np.ndarray, np.ndarray]):
    """Frames 10 * t; episodes that terminate after 3 steps."""

    observation_space = spaces.Box(0, 255, (2, 2, 3), dtype=np.uint8)
    action_space = spaces.Box(-1, 1, (1,), dtype=np.float32)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        super().reset(seed=seed)
        self.t = 0
        return np.zeros((2, 2, 3), dtype=np.uint8), {}

    def step(self, action: np.ndarray) -> Any:
        self.t += 1
        return np.full((2, 2, 3), 10 * self.t, dtype=np.uint8), 0.0, self.t >= 3, False, {}


def encode(frames: np.ndarray) -> np.ndarray:
    v = frames.reshape(len(frames), -1)[:, 0].astype(np.float32)
    return np.stack([v, np.full_like(v, 10.0)], axis=1)


class Grab(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.rewards: list[np.ndarray] = []

    def _on_step(self) -> bool:
        return True

    def _on_rollout_end(self) -> None:
        self.rewards.append(self.model.rollout_buffer.rewards.copy())  # type: ignore[attr-defined]


def test_ppo_rollouts_are_relabelled_with_each_steps_own_reward() -> None:
    """4-step rollouts of 3-step episodes: steps 0-2 get the finished episode's rewards, step 3 (an
    episode the rollout's end cuts) its one frame's; the next rollout's steps 0-1 finish that episode and
    get the whole episode's rewards for its steps 2 and 3."""
    demo = encode(np.stack([np.full((2, 2, 3), v, np.uint8) for v in (0, 10, 20, 30)]))
    venv = EmbeddingReward(DummyVecEnv([Ending]), encode, make_reward("temporal-ot", demo), demo)
    grab = Grab()
    model = PPO("MlpPolicy", venv, n_steps=4, batch_size=4, n_epochs=1, seed=0, device="cpu")
    model.learn(total_timesteps=8, callback=CallbackList([EpisodicRelabel(venv), grab]))
    codes = encode(np.stack([np.full((2, 2, 3), 10 * t, np.uint8) for t in (1, 2, 3)]))
    full = ot_rewards(codes, demo, "temporal-ot")
    first, second = (r[:, 0] for r in grab.rewards)
    np.testing.assert_allclose(first, [*full, ot_rewards(codes[:1], demo, "temporal-ot")[0]], atol=1e-5)
    # the second rollout: steps 2 and 3 of the episode begun at the first one's end, then a new episode
    np.testing.assert_allclose(second[:2], full[1:], rtol=1e-5)
    np.testing.assert_allclose(
        second[2:], full[:2] * 0 + ot_rewards(codes[:2], demo, "temporal-ot"), rtol=1e-5
    )
