from __future__ import annotations

import json
import re
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from cli_harness import cli
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv

from tpil.errors import TpilError
from tpil.rl.rewards import cosine, make_reward
from tpil.rl.wrapper import EmbeddingReward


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
    env = EmbeddingReward(venv, encoder, make_reward("paper", demo, xi), demo)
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
    from tpil.rl.config import ImitateConfig
    from tpil.rl.imitate import imitate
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
        reward="paper",
        check_episodes=2 if demo == "tpv" else 0,
    )
    r = imitate(cfg, progress=False)
    out = run / f"imitate-{demo}"
    saved = json.loads((out / "imitate.json").read_text())
    assert saved["episodes"] == 4 and saved["success_rate"] in (0.0, 0.25, 0.5, 0.75, 1.0)
    assert [h["step"] for h in saved["history"]] == [128, 256, 256]  # every 128 steps, then the final one
    sel = saved["selections"]
    assert set(sel) == {"best", "last", "learned-return"} and sel["last"]["step"] == 256
    assert saved["success_rate"] == sel["best"]["success_rate"]
    assert saved["selected_step"] == sel["best"]["step"]
    assert saved["select"] == "best" and "best_step" not in saved
    best_eval = max(saved["history"], key=lambda h: (h["success_rate"], h["continuous_reward_mean"]))
    assert sel["best"]["step"] == best_eval["step"]
    by_return = max(saved["history"], key=lambda h: h["return_mean"])
    assert sel["learned-return"]["step"] == by_return["step"]
    if demo == "tpv":  # the reward check ran before PPO, on 2 episodes per behaviour
        check = saved["reward_check"]
        four = ["expert", "expert, 30% random actions", "expert, 60% random actions", "random"]
        off = {"off path: hand 4 cm beside the expert's", "off path: expert stops halfway",
               "off path: empty gripper at the lift point"}  # fmt: skip
        assert check["episodes"] == 2 and set(check["learned_return"]) == set(four) | off | {"demonstration"}
        means = [check["learned_return"][k] for k in four]
        assert check["exploitable"] == any(check["learned_return"][k] > means[1] for k in off)
        assert check["ordered"] == all(a > b for a, b in zip(means, means[1:], strict=False))
        assert saved["reward_exploit"]["policy_return"] == max(h["return_mean"] for h in saved["history"])
    else:
        assert saved["reward_check"] is None
    assert r["demo_traj"] == "traj_0002"  # the tiny set's only test trajectory (seeded split)
    rc = json.loads((out / "reward_config.json").read_text())
    assert (
        rc["demo"] == demo and rc["xi_r"] == r["xi_r"] and rc["episode_length"] == 40
    )  # the env's, not the demo's
    from safetensors.numpy import load_file

    assert load_file(str(out / "demo.safetensors"))["demo_h"].shape == (12, 16)
    policy = load_file(str(out / "policy.safetensors"))
    assert policy["obs_rms.mean"].shape == (16,) and "policy.action_net.weight" in policy
    assert not list(out.glob("*.zip"))  # nothing pickled
    if demo == "tpv":
        _reload_without_the_dataset(out, r, policy)


def _reload_without_the_dataset(out: Path, r: dict[str, Any], w: dict[str, np.ndarray]) -> None:
    """The run's own files rebuild its reward and its policy; the policy acts as its saved weights say."""
    import tpil.data.dataset
    import tpil.rl.demo
    from tpil.rl.imitate import load_imitation

    def no_dataset(*a: Any, **k: Any) -> None:
        raise AssertionError("load_imitation opened a dataset")

    orig = tpil.data.dataset.open_dataset
    for mod in (tpil.data.dataset, tpil.rl.demo):
        mod.open_dataset = no_dataset  # type: ignore[assignment]
    try:
        pol = load_imitation(out)
    finally:
        for mod in (tpil.data.dataset, tpil.rl.demo):
            mod.open_dataset = orig  # type: ignore[assignment]
    assert pol.reward is not None and pol.reward.kind == "paper" and pol.reward.xi_r == r["xi_r"]
    from safetensors.numpy import load_file

    demo_h = load_file(str(out / "demo.safetensors"))["demo_h"]
    assert pol.reward.episode(demo_h).tolist() == [1.0] * (len(demo_h) - 1)  # the demo matches itself
    obs = np.random.default_rng(0).normal(size=(3, 16)).astype(np.float32)
    z = np.clip((obs - w["obs_rms.mean"]) / np.sqrt(w["obs_rms.var"] + 1e-8), -10, 10)
    x = z
    for i in (0, 2):  # two tanh layers, then the mean action, clipped to the action box
        x = np.tanh(
            x @ w[f"policy.mlp_extractor.policy_net.{i}.weight"].T
            + w[f"policy.mlp_extractor.policy_net.{i}.bias"]
        )
    want = np.clip(x @ w["policy.action_net.weight"].T + w["policy.action_net.bias"], -1, 1)
    np.testing.assert_allclose(pol.act(obs), want, rtol=1e-4, atol=1e-5)


def test_imitate_bad_inputs(tiny_dataset: Path, tmp_path: Path) -> None:
    """In-process (the CLI's main, no interpreter per case): one line, exit 2, nothing written."""
    from cli_harness import assert_refused, cli

    assert_refused(cli("imitate", str(tmp_path)), "not a run directory")
    from tpil.train import TrainConfig, train

    run = tmp_path / "rep"
    train(
        TrainConfig(
            data=str(tiny_dataset), out=str(run), steps=1, k=4, xi=2, groups=1, h_groups=1, h_views=2, width=4
        ),
        progress=False,
    )
    r = cli("imitate", str(run), "--demo-traj", "nope", "--steps", "10")
    assert_refused(r, "nope is not a trajectory of", "pick a test one: traj_0002")
    assert_refused(cli("imitate", str(run), "--demo-traj", "traj_0000", "--out", str(tmp_path / "im")),
                   "traj_0000 is in the train split", "traj_0002")  # fmt: skip
    assert_refused(cli("imitate", str(run), "--demo", "side"), "--demo")
    for bad, needle in (
        (
            ["--reward", "bogus"],
            "--reward must be one of paper, cosine, progress, ordered, orca, ot, temporal-ot, goal, env",
        ),
        (["--reward", "ordered", "--window", "0"], "--window must be at least 1"),
        (["--reward", "ordered", "--window", "99"], "--window must be in [1, "),
        (["--gate", "local"], "--gate must be one of global, per-frame"),
        (["--select", "oracle"], "--select must be one of best, last, learned-return"),
        (["--preset", "fast"], "--preset must be one of default, paper"),
        (["--demo-view", "left"], "--demo-view must be a camera index (0, 1, ...) or all"),
        (["--demo-view", "3"], "--demo-view must be in [0, 2] or all, got 3"),
        (["--check-episodes", "1"], "--check-episodes must be 0 (no check) or at least 2"),
        (["--obs", "state"], "--obs state has no images"),
        (["--xi-r", "nan"], "--xi-r"),
        (["--policy-width", "-1"], "--policy-width"),
    ):
        assert_refused(cli("imitate", str(run), *bad, "--out", str(tmp_path / "im")), needle)
        assert not (tmp_path / "im").exists()


def test_goal_reward_by_hand() -> None:
    """XIRL's distance to the goal, per demonstration: the goal is the mean unit code of the last 3 frames,
    the scale the demonstration's own start-to-goal distance."""
    demo = np.array([[1.0, 0.0], [1.0, 1.0], [0.0, 2.0], [0.0, 3.0], [0.0, 0.5]], dtype=np.float32)
    goal = np.array([0.0, 1.0])  # the unit codes of the last three frames are all (0, 1)
    scale = np.sqrt(2.0)  # |(1, 0) - (0, 1)|
    h = np.array([[2.0, 0.0], [0.0, 7.0], [1.0, 1.0]], dtype=np.float32)
    r, _ = make_reward("goal", demo).at(h, np.zeros(3, dtype=np.int64))
    u = np.array([1.0, 1.0]) / np.sqrt(2.0)
    want = [-np.sqrt(2.0) / scale, 0.0, -np.linalg.norm(u - goal) / scale]
    np.testing.assert_allclose(r, want, rtol=1e-6, atol=1e-7)
    assert r[0] == -1.0 and r[1] == 0.0  # the start scores -1, the goal 0, whatever the codes' lengths


def test_a_one_frame_demonstration_is_refused() -> None:
    with pytest.raises(TpilError, match="has 1 frame"):
        make_reward("progress", np.ones((1, 4), np.float32), xi_r=0.5)


def test_demo_view_all_averages_every_cameras_unit_codes(tiny_dataset: Path, tmp_path: Path) -> None:
    from tpil.data.dataset import open_dataset
    from tpil.rl.demo import Encoders, load_demo
    from tpil.rl.rewards import unit
    from tpil.train import TrainConfig, train

    run = tmp_path / "rep"
    train(TrainConfig(data=str(tiny_dataset), out=str(run), steps=1, k=4, xi=2, groups=1, h_groups=1,
                      h_views=2, width=4), progress=False)  # fmt: skip
    enc = Encoders(str(run))
    demo = load_demo(enc, "tpv", None, "all")
    with open_dataset(tiny_dataset) as ds:
        traj = ds[demo["name"]]
        per_view = [unit(enc.tpv(np.asarray(traj.tpv[v]))) for v in range(3)]
    np.testing.assert_allclose(demo["h"], (per_view[0] + per_view[1] + per_view[2]) / 3, atol=1e-6)
    one = load_demo(enc, "tpv", None, "1")
    np.testing.assert_allclose(unit(one["h"]), per_view[1], atol=1e-6)


def test_imitate_takes_its_demonstration_from_another_rig(tiny_dataset: Path, tmp_path: Path) -> None:
    """``--data``: the same trajectories filmed by other cameras give the demonstration."""
    from tpil.data.collect import CollectConfig, collect
    from tpil.data.dataset import open_dataset
    from tpil.rl.config import ImitateConfig
    from tpil.rl.imitate import _encoders_and_demo
    from tpil.train import TrainConfig, train

    other = tmp_path / "random-rig.h5"
    collect(CollectConfig(trajectories=5, views=3, size=32, out=str(other), workers=1, rig="random",
                          env_kwargs={"max_steps": 12}), progress=False)  # fmt: skip
    run = tmp_path / "rep"
    train(TrainConfig(data=str(tiny_dataset), out=str(run), steps=1, k=4, xi=2, groups=1, h_groups=1,
                      h_views=2, width=4), progress=False)  # fmt: skip
    *_, own = _encoders_and_demo(ImitateConfig(run=str(run), demo_view="1"))
    *_, moved = _encoders_and_demo(ImitateConfig(run=str(run), demo_view="1", data=str(other)))
    assert own["name"] == moved["name"]  # the same seeded split
    with open_dataset(other) as ds:
        np.testing.assert_array_equal(moved["frames"], ds[moved["name"]].tpv[1])
    assert not np.array_equal(own["frames"], moved["frames"])
    assert not np.allclose(own["h"], moved["h"])
    np.testing.assert_array_equal(own["held_out_fpv"][0], moved["held_out_fpv"][0])  # the FPV is the same


def test_cosine_and_progress_rewards_by_hand() -> None:
    demo = np.array([[0.0, 10.0], [10.0, 10.0], [30.0, 10.0]], dtype=np.float32)
    h = np.array([[5.0, 10.0], [40.0, 10.0], [0.0, 10.0], [15.0, 10.0]], dtype=np.float32)
    t = np.array([1, 1, 5, 0])
    r, cos = make_reward("cosine", demo).at(h, t)
    # [5,10].[10,10] = 150 / (sqrt(125) sqrt(200)); [40,10].[10,10] = 500 / (sqrt(1700) sqrt(200));
    # t=5 is past the end: [0,10] vs the last frame [30,10] = 100 / (10 sqrt(1000)); [15,10] vs [0,10]
    want = [
        150 / np.sqrt(125 * 200),
        500 / np.sqrt(1700 * 200),
        100 / (10 * np.sqrt(1000)),
        100 / np.sqrt(325 * 100),
    ]
    np.testing.assert_allclose(r, want, rtol=1e-6)
    np.testing.assert_allclose(cos, want, rtol=1e-6)
    # progress ignores t: nearest demo frames by cosine are 1 (0.949 vs 0.894, 0.707), 2, 0 and 1 of 0..2,
    # minus the share of the demonstration still ahead
    r, _ = make_reward("progress", demo, xi_r=0.9).at(h, t)
    np.testing.assert_allclose(r, [-0.5, 0.0, -1.0, -0.5])
    # the gate: best cosines 0.949, 0.997, 1.0 and 0.981; at xi_r 0.95 the first frame earns -1, not -0.5
    r, _ = make_reward("progress", demo, xi_r=0.95).at(h, t)
    np.testing.assert_allclose(r, [-1.0, 0.0, -1.0, -0.5])
    # the paper's threshold on the same cosines
    r, _ = make_reward("paper", demo, xi_r=0.9).at(h, t)
    np.testing.assert_allclose(r, [1.0, 0.0, 0.0, 0.0])
    # an episode's codes (reset frame first): T' frames after the reset are judged at t = 1..T'
    ep = np.array([[0.0, 10.0], [10.0, 10.0], [30.0, 10.0]], dtype=np.float32)
    np.testing.assert_allclose(make_reward("cosine", demo).episode(ep), [1.0, 1.0], rtol=1e-6)
    np.testing.assert_allclose(make_reward("progress", demo, 0.5).episode(ep), [-0.5, 0.0])
    with pytest.raises(Exception, match="--reward"):
        make_reward("bogus", demo)


class ProprioEnv(CountingEnv):
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        obs, _ = super().reset(seed=seed)
        return obs, {"proprio": np.array([self.t, -1.0], dtype=np.float32)}

    def step(self, action: np.ndarray) -> Any:
        obs, r, term, trunc, info = super().step(action)
        return obs, r, term, trunc, {**info, "proprio": np.array([self.t, -1.0], dtype=np.float32)}


def test_env_reward_and_proprio_observation() -> None:
    venv = DummyVecEnv([lambda: ProprioEnv(0)])
    demo = np.array([[0.0, 10.0]], dtype=np.float32)
    env = EmbeddingReward(venv, encoder, None, demo, proprio=True)  # None: the env's own reward
    assert env.observation_space.shape == (4,)
    np.testing.assert_allclose(env.reset(), [[0, 10, 0, -1]])
    obs, r, d, infos = env.step(np.zeros((1, 1), dtype=np.float32))
    np.testing.assert_allclose(obs, [[10, 10, 1, -1]])
    np.testing.assert_allclose(r, [-1.0])
    env.step(np.zeros((1, 1), dtype=np.float32))
    obs, r, d, infos = env.step(np.zeros((1, 1), dtype=np.float32))
    assert d[0]
    np.testing.assert_allclose(infos[0]["terminal_observation"], [30, 10, 3, -1])
    np.testing.assert_allclose(obs, [[0, 10, 0, -1]])  # the reset frame, with the reset proprioception


def test_reward_check_summary_by_hand() -> None:
    from tpil.rl.check_config import RewardCheckConfig
    from tpil.rl.reward_check import BEHAVIOURS, summarise

    cfg = RewardCheckConfig(run="r", reward="cosine", episodes=2)
    rets = {"expert": (9.0, 8.0), "expert, 30% random actions": (7.0, 3.0)}
    rets |= {"expert, 60% random actions": (5.0, 2.0), "random": (1.0, 4.0)}
    succ = {"expert": (1, 1), "expert, 30% random actions": (1, 0)}
    succ |= {"expert, 60% random actions": (0, 0), "random": (0, 0)}
    episodes = [
        {"behaviour": b, "success": bool(succ[b][i]), "env_return": -float(k * 2 + i),
         "learned_return": {"cosine": rets[b][i]}}
        for k, (b, _) in enumerate(BEHAVIOURS)
        for i in range(2)
    ]  # fmt: skip
    s = summarise(cfg, episodes, {}, None, "traj_0001", "tpil/PandaPick-v0")["rewards"]["cosine"]
    assert s["ordered"]  # means 8.5 > 5 > 3.5 > 2.5
    assert s["behaviours"]["expert, 30% random actions"]["success_rate"] == 0.5
    # successes score 9, 8, 7; failures 3, 5, 2, 1, 4: every success beats every failure
    assert s["auc_success"] == 1.0
    # env returns 0, -1, ..., -7 against 9, 8, 7, 3, 5, 2, 1, 4: ranks by hand
    from scipy.stats import spearmanr

    want = spearmanr([9, 8, 7, 3, 5, 2, 1, 4], [0, -1, -2, -3, -4, -5, -6, -7]).statistic
    assert abs(s["spearman_env_return"] - want) < 1e-12 and want > 0.7
    assert s["exploitable"] is None  # no off-path behaviours were rolled out
    # off-path behaviours: exploitable when one outscores the 30% noisy expert's mean (5), and they leave
    # the four behaviours' AUC and Spearman as they were
    off = [
        {"behaviour": b, "success": False, "env_return": -9.0, "learned_return": {"cosine": r}}
        for b, r in (("off path: a", 4.0), ("off path: a", 5.0), ("off path: b", 5.5), ("off path: b", 5.0))
    ]
    s2 = summarise(cfg, episodes + off, {}, None, "t", "e")["rewards"]["cosine"]
    assert s2["exploitable"] and s2["exploited_by"] == ["off path: b"]  # means 4.5 and 5.25 against 5
    assert s2["auc_success"] == s["auc_success"] and s2["spearman_env_return"] == s["spearman_env_return"]
    assert s2["ordered"] and s2["behaviours"]["off path: b"]["learned_return_mean"] == 5.25
    episodes[0]["learned_return"]["cosine"] = 0.0  # the expert's mean drops below the noisy one's
    s = summarise(cfg, episodes, {}, None, "t", "e")["rewards"]["cosine"]
    assert not s["ordered"] and s["auc_success"] < 1.0


def test_reward_check_cli_on_a_tiny_run(tiny_dataset: Path, tmp_path: Path) -> None:
    from tpil.train import TrainConfig, train

    run = tmp_path / "rep"
    train(
        TrainConfig(
            data=str(tiny_dataset), out=str(run), steps=1, k=4, xi=2, groups=1, h_groups=1, h_views=2, width=4
        ),
        progress=False,
    )
    r = cli("reward-check", str(run), "--episodes", "2", "--episode-length", "30")
    assert r.code == 0, r.err[-2000:]
    lines = r.out.splitlines()
    # every reward kind, the behaviours in their order, each with its learned return
    heads = [i for i, line in enumerate(lines) if line.startswith("reward ")]
    assert [lines[i].split()[1] for i in heads] == [
        "paper",
        "cosine",
        "progress",
        "ordered",
        "orca",
        "ot",
        "temporal-ot",
        "goal",
    ]
    order = [line.split()[0] for line in lines[heads[0] + 2 : heads[0] + 6]]
    assert order == ["expert", "expert,", "expert,", "random"]
    saved = json.loads((run / "reward-check-tpv" / "reward_check.json").read_text())
    beh = saved["rewards"]["paper"]["behaviours"]
    # the oracle expert lifts in 30 steps, a random policy does not: the check's own ground truth
    assert beh["expert"]["success_rate"] == 1.0 and beh["random"]["success_rate"] == 0.0
    assert beh["expert"]["env_return_mean"] > beh["random"]["env_return_mean"]
    # the expert's episode ended on its success, before the 30-step limit; the trace has one reward a step
    assert len(saved["traces"]["expert"]["progress"]) == saved["episodes"][0]["steps"] < 30
    assert (run / "reward-check-tpv" / "reward_trace.png").stat().st_size > 5000
    from tpil.data.collect import CollectConfig, collect

    bw = tmp_path / "bw.h5"
    collect(CollectConfig(env="blockworld", trajectories=2, views=1, size=32, out=str(bw), workers=1,
                          env_kwargs={"max_steps": 4}), progress=False)  # fmt: skip
    for bad, needle in (
        (["--reward", "bogus"], "--reward"),
        (["--demo-traj", "traj_0000"], "train split"),
        (["--data", str(bw)], "comes from tpil/BlockWorldReach-v0"),
        (["--episodes", "1"], "--episodes"),
    ):
        r = cli("reward-check", str(run), "--out", str(tmp_path / "x"), *bad)  # in-process: no start-up
        assert r.code == 2 and needle in r.err and len(r.err.splitlines()) == 1, r.err
        assert not (tmp_path / "x").exists()


class SuccessEnv(CountingEnv):
    """Terminates (success) at step 2 when the action is positive, else runs to the 3-step limit."""

    def step(self, action: np.ndarray) -> Any:
        obs, r, _, trunc, info = super().step(action)
        term = bool(action[0] > 0 and self.t == 2)
        return obs, r, term, trunc and not term, info


def test_absorbing_success_pays_the_remaining_steps() -> None:
    demo = np.array([[10.0, 10.0]], dtype=np.float32)
    gamma = 0.5
    venv = DummyVecEnv([lambda: SuccessEnv(0), lambda: SuccessEnv(0)])
    env = EmbeddingReward(venv, encoder, make_reward("cosine", demo), demo, absorbing=(gamma, 4))
    env.reset()
    act = np.array([[1.0], [-1.0]], dtype=np.float32)
    env.step(act)
    _, r, d, _ = env.step(act)
    c2 = 300 / np.sqrt(500 * 200)  # frame 20: [20, 10] vs [10, 10]
    # env 0 terminated at t = 2 of a 4-step horizon: r + r (gamma + gamma^2); env 1 goes on, no bonus
    np.testing.assert_allclose(r, [c2 * (1 + 0.5 + 0.25), c2], rtol=1e-6)
    assert d.tolist() == [True, False]
    _, r, d, _ = env.step(act)  # env 1 is truncated by the time limit at t = 3: no bonus either
    assert d.tolist() == [False, True]
    np.testing.assert_allclose(r[1], 400 / np.sqrt(1000 * 200), rtol=1e-6)


def test_evaluation_is_greedy_for_continuous_actions_and_sampled_for_discrete() -> None:
    """Panda's Box actions take the Gaussian's mean; the block world's six moves are sampled (an argmax can
    repeat a blocked move for the rest of the episode)."""
    from gymnasium import spaces

    from tpil.rl.envs import greedy

    assert greedy(spaces.Box(-1.0, 1.0, (4,)))
    assert not greedy(spaces.Discrete(6))


def _rewrite(src: Path, dest: Path, edit: Any) -> Path:
    """A copy of dataset ``src`` whose every trajectory group went through ``edit(name, group)``."""
    import shutil

    import h5py

    shutil.copy(src, dest)
    with h5py.File(dest, "r+") as f:
        for name, g in f["trajectories"].items():
            edit(name, g)
    return dest


def _cut(g: Any, frames: slice, views: slice = slice(None)) -> None:
    """Cut every per-step array of trajectory group ``g`` to ``frames`` (and its TPV views to ``views``)."""

    def each(name: str, obj: Any) -> None:
        if hasattr(obj, "shape") and obj.shape:
            data = obj[views, frames] if name == "tpv" else obj[frames]
            del g[name]
            g.create_dataset(name, data=data)

    names: list[str] = []
    g.visit(names.append)
    for name in names:
        obj = g.get(name)
        if obj is not None and hasattr(obj, "shape"):
            each(name, obj)


def test_a_one_frame_demonstration_and_all_views_of_one_are_refused(
    tiny_dataset: Path, tmp_path: Path
) -> None:
    from tpil.rl.demo import Encoders, load_demo
    from tpil.train import TrainConfig, train

    run = tmp_path / "rep"
    train(TrainConfig(data=str(tiny_dataset), out=str(run), steps=1, k=4, xi=2, groups=1, h_groups=1,
                      h_views=2, width=4), progress=False)  # fmt: skip
    enc = Encoders(str(run))
    short = _rewrite(tiny_dataset, tmp_path / "short.h5",
                     lambda n, g: _cut(g, slice(0, 1)) if g.attrs["split"] == "test" else None)  # fmt: skip
    with pytest.raises(
        TpilError, match=r"--demo-traj: traj_0002 of .*short.h5 has 1 frame\(s\); a demonstration"
    ):
        load_demo(enc, "tpv", None, "0", data=str(short))
    one = _rewrite(tiny_dataset, tmp_path / "one.h5", lambda n, g: _cut(g, slice(None), slice(0, 1)))
    with pytest.raises(TpilError, match=r"--demo-view all: .*one.h5 has 1 TPV view; give a camera index"):
        load_demo(enc, "tpv", None, "all", data=str(one))
    assert load_demo(enc, "tpv", None, "0", data=str(one))["h"].shape[0] == 12  # one camera is fine


def test_a_policy_far_above_the_expert_on_its_own_reward_is_flagged() -> None:
    """The numbers of two sweep runs (BENCHMARKS.md): traj_0002 imitated (0.93 success) at about the
    expert's return; traj_0004 failed (0.00) with a return near the reward's maximum, 0."""
    from tpil.rl.stops import reward_exploit

    check = {"learned_return": {"expert": -20.2, "random": -39.4}}
    ok = reward_exploit(check, -18.2)
    assert ok is not None and not ok["suspected"] and abs(ok["bound"] - (-20.2 + 0.5 * 19.2)) < 1e-9
    hacked = reward_exploit({"learned_return": {"expert": -18.9, "random": -34.1}}, -0.25)
    assert hacked is not None and hacked["suspected"]
    assert reward_exploit(None, 0.0) is None  # no check, no verdict


def test_imitate_with_sac_saves_an_actor_that_acts_as_its_weights_say(
    tiny_dataset: Path, tmp_path: Path
) -> None:
    from safetensors.numpy import load_file

    from tpil.rl.config import ImitateConfig
    from tpil.rl.imitate import imitate, load_imitation
    from tpil.train import TrainConfig, train

    run = tmp_path / "rep"
    tiny = {"steps": 2, "k": 4, "xi": 2, "groups": 2, "h_groups": 2, "h_views": 2, "width": 4}
    train(TrainConfig(data=str(tiny_dataset), out=str(run), **tiny), progress=False)
    cfg = ImitateConfig(
        run=str(run),
        algo="sac",
        steps=192,
        learning_starts=64,
        n_envs=2,
        vec="dummy",
        eval_every=96,
        eval_episodes=2,
        final_episodes=2,
        batch_size=32,
        policy_width=8,
        check_episodes=0,
        reward="progress",
    )  # fmt: skip  (h alone: no pointer entry)
    r = imitate(cfg, progress=False)
    out = run / "imitate-tpv"
    assert r["config"]["algo"] == "sac" and [h["step"] for h in r["history"]] == [96, 192, 192]
    assert (out / "tb" / "sac_1").is_dir()
    w = load_file(str(out / "policy.safetensors"))
    assert "policy.actor.mu.weight" in w and "policy.critic.qf0.0.weight" in w
    assert w["policy.actor.latent_pi.0.weight"].shape == (8, 16)  # --policy-width 8 on the 16-d h
    pol = load_imitation(out)
    obs = np.random.default_rng(1).normal(size=(3, 16)).astype(np.float32)
    x = np.clip((obs - w["obs_rms.mean"]) / np.sqrt(w["obs_rms.var"] + 1e-8), -10, 10)
    for i in (0, 2):  # two ReLU layers, then the mean squashed by tanh into Panda's [-1, 1] box
        x = np.maximum(
            x @ w[f"policy.actor.latent_pi.{i}.weight"].T + w[f"policy.actor.latent_pi.{i}.bias"], 0
        )
    want = np.tanh(x @ w["policy.actor.mu.weight"].T + w["policy.actor.mu.bias"])
    np.testing.assert_allclose(pol.act(obs), want, rtol=1e-4, atol=1e-5)


def test_sac_refuses_discrete_actions_and_bad_sac_flags() -> None:
    from gymnasium import spaces

    from tpil.rl.algos import make_policy, sac_gradient_steps
    from tpil.rl.config import ImitateConfig

    cfg = ImitateConfig(run="r", algo="sac", n_envs=6)
    assert sac_gradient_steps(cfg) == 3  # one update per two transitions
    assert sac_gradient_steps(ImitateConfig(run="r", algo="sac", n_envs=1)) == 1
    with pytest.raises(TpilError, match="--algo sac needs continuous"):
        make_policy(cfg, spaces.Box(-1, 1, (4,)), spaces.Discrete(6))
    with pytest.raises(TpilError, match="--algo must be one of ppo, sac"):
        ImitateConfig(run="r", algo="td3")
    with pytest.raises(TpilError, match="--gradient-steps must be at least 1"):
        ImitateConfig(run="r", algo="sac", gradient_steps=0)
    with pytest.raises(TpilError, match="--td-steps must be at least 1"):
        ImitateConfig(run="r", algo="sac", td_steps=0)


def test_sac_td_steps_are_sb3s_n_step_returns(tmp_path: Path) -> None:
    """--td-steps 3: SB3's n-step replay, whose targets sum 3 rewards and bootstrap with gamma^3."""
    from stable_baselines3.common.buffers import NStepReplayBuffer

    from tpil.rl.algos import make_model
    from tpil.rl.config import ImitateConfig

    venv = DummyVecEnv([lambda: gym.make("Pendulum-v1")])
    for td, cls in ((1, "ReplayBuffer"), (3, "NStepReplayBuffer")):
        cfg = ImitateConfig(run="r", algo="sac", n_envs=1, td_steps=td, gamma=0.9, steps=100)
        model = make_model(cfg, venv, tmp_path)
        assert type(model.replay_buffer).__name__ == cls
    buf = model.replay_buffer
    assert isinstance(buf, NStepReplayBuffer) and buf.n_steps == 3 and buf.gamma == 0.9
    venv.close()


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"algo": "sac", "n_steps": 512}, "--n-steps is a setting of --algo ppo; --algo sac has none"),
        ({"algo": "sac", "n_epochs": 4}, "--n-epochs is a setting of --algo ppo"),
        ({"algo": "sac", "ent_coef": 0.01}, "--ent-coef is a setting of --algo ppo"),
        ({"learning_starts": 100}, "--learning-starts is a setting of --algo sac; --algo ppo has none"),
        ({"gradient_steps": 2}, "--gradient-steps is a setting of --algo sac"),
        ({"td_steps": 3}, "--td-steps is a setting of --algo sac; --algo ppo has none"),
        (
            {"reward": "cosine", "xi_r": 0.5},
            "--xi-r is the gate of the paper, progress, ordered rewards; --reward cosine has none",
        ),  # fmt: skip
        ({"reward": "orca", "xi_r": 0.5}, "--reward orca has none"),
        ({"reward": "ordered", "gate": "per-frame", "xi_r": 0.5}, "--gate per-frame gives each frame"),
        ({"reward": "cosine", "xi_quantile": 0.5}, "--xi-quantile calibrates the gate"),
        ({"reward": "env", "stop_on_exploit": True}, "--stop-on-exploit reads the learned reward's check"),
        ({"demo": "fpv", "demo_view": "3"}, "--demo-view picks a third-person camera; --demo fpv has one"),
    ],
)
def test_a_setting_that_changes_nothing_is_refused(kwargs: dict[str, object], message: str) -> None:
    from tpil.rl.config import ImitateConfig

    with pytest.raises(TpilError, match=re.escape(message)):
        ImitateConfig(run="r", **kwargs)  # type: ignore[arg-type]
    # the same settings where they are read are taken
    if "algo" in kwargs:
        ImitateConfig(run="r", **{k: v for k, v in kwargs.items() if k != "algo"})  # type: ignore[arg-type]
    elif "xi_quantile" in kwargs or "stop_on_exploit" in kwargs:
        ImitateConfig(run="r", reward="ordered", **{k: v for k, v in kwargs.items() if k != "reward"})  # type: ignore[arg-type]
    elif "demo_view" in kwargs:
        ImitateConfig(run="r", demo="tpv", demo_view="3")
    elif kwargs.get("gate") == "per-frame":
        ImitateConfig(run="r", reward="ordered", gate="per-frame")
        ImitateConfig(run="r", reward="ordered", xi_r=0.5)
    elif "xi_r" in kwargs:
        ImitateConfig(run="r", reward="progress", xi_r=0.5)
    else:
        ImitateConfig(run="r", algo="sac", **kwargs)  # type: ignore[arg-type]


def test_frame_stack_shows_the_policy_its_last_observations(tiny_dataset: Path, tmp_path: Path) -> None:
    """--frame-stack 3: the policy's input is the last 3 observations side by side (h and the ordered
    reward's pointer fraction, 17 numbers each), in training, in the saved policy and in a replay."""
    from tpil.rl.config import ImitateConfig
    from tpil.rl.imitate import imitate
    from tpil.rl.replay import replay_episode
    from tpil.train import TrainConfig, train

    run = tmp_path / "rep"
    small = {"steps": 2, "k": 4, "xi": 2, "groups": 2, "h_groups": 2, "h_views": 2, "width": 4}
    train(TrainConfig(data=str(tiny_dataset), out=str(run), **small), progress=False)  # type: ignore[arg-type]
    cfg = ImitateConfig(run=str(run), steps=128, n_envs=2, vec="dummy", eval_every=128, eval_episodes=2,
                        final_episodes=2, n_steps=64, batch_size=64, check_episodes=0, frame_stack=3,
                        out=str(tmp_path / "im"))  # fmt: skip
    imitate(cfg, progress=False)
    from safetensors.numpy import load_file

    policy = load_file(str(tmp_path / "im" / "policy.safetensors"))
    assert policy["obs_rms.mean"].shape == (3 * 17,)
    rc = json.loads((tmp_path / "im" / "reward_config.json").read_text())
    assert rc["policy"]["obs_dim"] == 51
    ep = replay_episode(tmp_path / "im")
    assert 1 <= len(ep["learned"]) <= 40 and ep["reward"] == "ordered"
    with pytest.raises(TpilError, match=r"--frame-stack must be in \[1, 16\]"):
        ImitateConfig(run="r", frame_stack=17)


def test_stack_observation_gives_what_sb3s_frame_stack_gives() -> None:
    """The saved policy's observation stacked by hand (scripts that roll a policy out step by step) is
    SB3's ``VecFrameStack``'s: the last 3 observations, oldest first, zeros before an episode's first."""
    import gymnasium as gym
    from gymnasium import spaces
    from stable_baselines3.common.vec_env import DummyVecEnv, VecFrameStack

    from tpil.rl.policy import stack_observation

    class Count(gym.Env):  # type: ignore[type-arg]
        observation_space = spaces.Box(-100, 100, (2,), np.float32)
        action_space = spaces.Box(-1, 1, (1,), np.float32)

        def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple:  # type: ignore[type-arg]
            self.t = 1
            return np.array([self.t, -self.t], np.float32), {}

        def step(self, action: np.ndarray) -> tuple:  # type: ignore[type-arg]
            self.t += 1
            return np.array([self.t, -self.t], np.float32), 0.0, self.t == 4, False, {}

    venv = VecFrameStack(DummyVecEnv([Count]), n_stack=3)
    mine = stack_observation(None, venv.venv.reset(), 3)
    np.testing.assert_array_equal(venv.reset(), mine)
    assert mine.tolist() == [[0, 0, 0, 0, 1, -1]]
    for _ in range(5):  # through the episode's end (its 4th observation) and into the next one
        theirs, _, done, _ = venv.step(np.zeros((1, 1), np.float32))
        mine = stack_observation(None if done[0] else mine, theirs[:, -2:], 3)  # a done: the reset's
        np.testing.assert_array_equal(theirs, mine)
    assert mine.tolist() == [[1, -1, 2, -2, 3, -3]]


def test_step_observation_is_the_code_then_the_proprioception() -> None:
    from dataclasses import replace

    from tpil.rl.config import ImitateConfig
    from tpil.rl.policy import step_observation

    frame = np.full((4, 4, 3), 7, np.uint8)
    info = {"proprio": [0.5, -0.5]}

    def fpv(frames: np.ndarray) -> np.ndarray:  # a stand-in encoder: the batch's mean pixel, twice
        return np.repeat(frames.reshape(len(frames), -1).mean(1, keepdims=True), 2, axis=1).astype(np.float32)

    hp = ImitateConfig(run="r", reward="env", obs="h+proprio")
    assert step_observation(hp, fpv, frame, info).tolist() == [[7.0, 7.0, 0.5, -0.5]]
    assert step_observation(replace(hp, obs="h"), fpv, frame, info).tolist() == [[7.0, 7.0]]
    state = np.array([1.0, 2.0, 3.0])
    assert step_observation(replace(hp, obs="state"), None, state, {}).tolist() == [[1.0, 2.0, 3.0]]


def test_strided_keeps_every_kth_frame_and_the_last() -> None:
    from tpil.rl.demo import strided

    assert strided(10, 3).tolist() == [0, 3, 6, 9]
    assert strided(11, 3).tolist() == [0, 3, 6, 9, 10]  # the last frame (the success) is kept
    assert strided(5, 1).tolist() == [0, 1, 2, 3, 4]


def test_a_strided_rollout_sees_every_kth_frame_and_holds_its_random_actions() -> None:
    from tpil.rl.reward_check import rollout

    class Counter:
        """Observation: the steps so far; reward 1 a step; success never; 7 steps an episode."""

        max_steps = 7

        def __init__(self) -> None:
            self.action_space = spaces.Box(-1.0, 1.0, (1,), dtype=np.float32)
            self.t, self.actions = 0, []

        def reset(self, seed: int) -> tuple[np.ndarray, dict[str, bool]]:
            self.t = 0
            return np.zeros(1), {"is_success": False}

        def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, bool]]:
            self.t += 1
            self.actions.append(float(action[0]))
            return np.full(1, float(self.t)), 1.0, False, self.t == 7, {"is_success": False}

        def state(self) -> Any:
            return SimpleNamespace(observation=None, distance=float(self.t))

    class Still:
        def reset(self) -> None: ...

        def act(self) -> np.ndarray:
            return np.zeros(1, np.float32)

    env = Counter()
    ep = rollout(env, Still(), 0, 1.0, np.random.default_rng(0), stride=3)
    assert ep["frames"][:, 0].tolist() == [0, 3, 6, 7] and ep["env_return"] == 7.0  # every step's reward
    assert ep["relative_target"][:, 0].tolist() == [0, 3, 6, 7]
    a = env.actions
    assert a[0] == a[1] == a[2] != a[3] == a[4] == a[5] != a[6]  # one random action held for 3 steps
    env.actions = []
    rollout(env, Still(), 0, 0.0, np.random.default_rng(0), stride=3)
    assert env.actions == [0.0] * 7  # p_random 0: the expert's own action every step
