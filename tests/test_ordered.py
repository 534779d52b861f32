"""The ordered reward (``--reward ordered``): a pointer into the demonstration that only moves forward,
checked on hand-made codes whose cosines are known exactly.

The demonstration's codes lie on the unit circle, frame ``j`` at ``20 j`` degrees (11 frames, 0..200), so the
cosine of an agent code at angle ``a`` with frame ``j`` is ``cos(a - 20 j)``.
"""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium import spaces
from stable_baselines3.common.vec_env import DummyVecEnv

from tpil.errors import TpilError
from tpil.rl.check_config import RewardCheckConfig
from tpil.rl.config import ImitateConfig
from tpil.rl.rewards import make_reward
from tpil.rl.wrapper import EmbeddingReward

STEP = 20.0
DEMO_FRAMES = 11
LAST = DEMO_FRAMES - 1


def at(degrees: list[float] | np.ndarray) -> np.ndarray:
    a = np.radians(np.asarray(degrees, dtype=np.float64))
    return np.stack([np.cos(a), np.sin(a)], axis=1).astype(np.float32)


DEMO = at(STEP * np.arange(DEMO_FRAMES))
TIGHT = float(np.cos(np.radians(5.0)))  # only a frame within 5 degrees passes the gate
LOOSE = float(np.cos(np.radians(45.0)))  # the frames two either side pass too


def episode(frames_at: list[float], xi: float = TIGHT, window: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """(rewards, pointers) of an episode whose reset frame is the demonstration's first."""
    r = make_reward("ordered", DEMO, xi_r=xi, window=window)
    return r.pointer_path(at([0.0, *frames_at]))


def test_following_the_demonstration_at_any_speed_earns_the_full_reward() -> None:
    # the demonstrator's own speed: the pointer is where the agent is; minus the share still ahead
    rewards, pointers = episode(list(STEP * np.arange(1, DEMO_FRAMES)))
    np.testing.assert_array_equal(pointers, np.arange(1, DEMO_FRAMES))
    np.testing.assert_allclose(rewards, np.arange(1, DEMO_FRAMES) / LAST - 1.0, atol=1e-6)
    # half its speed: every frame shown twice; the pointer waits, the episode ends at the demonstration's end
    slow = [STEP * (k // 2) for k in range(2, 2 * DEMO_FRAMES)]
    rewards, pointers = episode(slow)
    np.testing.assert_array_equal(pointers, [k // 2 for k in range(2, 2 * DEMO_FRAMES)])
    assert pointers[-1] == LAST and rewards[-1] == pytest.approx(0.0)
    # three times its speed, the window's limit: frames 3, 6, 9 and then the last one
    rewards, pointers = episode([60.0, 120.0, 180.0, 200.0])
    np.testing.assert_array_equal(pointers, [3, 6, 9, 10])
    np.testing.assert_allclose(rewards, [3 / LAST - 1, 6 / LAST - 1, 9 / LAST - 1, 0.0], atol=1e-6)
    # between the demonstration's frames (10 degrees off, inside a 45-degree gate): the nearer frame is taken
    rewards, pointers = episode([10.0, 30.0, 50.0], xi=LOOSE)
    assert list(pointers) == [0, 1, 2]  # 10 is as near to 0 as to 1: argmax keeps the first


def test_jumping_to_the_last_frame_earns_only_what_one_window_allows() -> None:
    # the demonstration's end at once: frames 0..3 are 140-200 degrees away, no gate passes, the pointer
    # holds at 0 and every step earns -1 (the frame-level progress reward pays the maximum, 0, at once)
    rewards, pointers = episode([200.0] * 8)
    np.testing.assert_array_equal(pointers, np.zeros(8))
    np.testing.assert_allclose(rewards, -1.0)
    progress = make_reward("progress", DEMO, xi_r=TIGHT).episode(at([0.0, *[200.0] * 8]))
    np.testing.assert_allclose(progress, 0.0, atol=1e-6)
    # a jump past the window (frame 5) is just as unseen; one into it (frame 3) is taken, and no more
    assert list(episode([100.0])[1]) == [0]
    assert list(episode([60.0, 200.0, 200.0])[1]) == [3, 3, 3]
    # even with a gate that frames 2 either side pass, sitting at the end moves the pointer by nothing
    rewards, pointers = episode([200.0] * 8, xi=LOOSE)
    assert pointers.max() == 0 and np.all(rewards == -1.0)


def test_stalling_halfway_earns_half() -> None:
    halfway = LAST // 2
    frames = [STEP * j for j in range(1, halfway + 1)] + [STEP * halfway] * 10
    rewards, pointers = episode(frames)
    assert pointers[-1] == halfway and rewards[-1] == pytest.approx(-0.5)
    # with a gate its neighbours pass too, the pointer still holds: it moves to the NEAREST frame of its
    # window, not the furthest one that passes (which would walk a still agent to the end)
    rewards, pointers = episode(frames, xi=LOOSE)
    assert pointers[-1] == halfway and rewards[-1] == pytest.approx(-0.5)


def test_falling_back_holds_the_pointer_and_pays_minus_one() -> None:
    # on to frame 6, back to frame 2 (80 degrees from the window 6..9: off the demonstration), then on again
    rewards, pointers = episode([40.0, 80.0, 120.0, 40.0, 40.0, 120.0, 140.0])
    np.testing.assert_array_equal(pointers, [2, 4, 6, 6, 6, 6, 7])
    np.testing.assert_allclose(rewards, [-0.8, -0.6, -0.4, -1.0, -1.0, -0.4, -0.3], atol=1e-6)


def test_window_bounds_are_refused() -> None:
    with pytest.raises(TpilError, match=r"--window must be in \[1, 11\]"):
        make_reward("ordered", DEMO, xi_r=0.5, window=12)
    with pytest.raises(TpilError, match=r"--window must be in \[1, 11\]"):
        make_reward("ordered", DEMO, xi_r=0.5, window=0)
    # one step from the reset's pointer: frame 2 itself is the window's best, so the pointer moves to 2
    rewards, pointer = make_reward("ordered", DEMO, xi_r=0.5).step(DEMO[2:3], np.zeros(1, dtype=np.int64))
    assert pointer.tolist() == [2]
    np.testing.assert_allclose(rewards, [2 / 10 - 1], atol=1e-6)


class Counting(gym.Env[np.ndarray, np.ndarray]):
    """Frames filled with 10 * t + offset; episodes of 3 steps."""

    def __init__(self, offset: int) -> None:
        self.offset = offset
        self.observation_space = spaces.Box(0, 255, (2, 2, 3), dtype=np.uint8)
        self.action_space = spaces.Box(-1, 1, (1,), dtype=np.float32)
        self.t = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> Any:
        super().reset(seed=seed)
        self.t = 0
        return np.full((2, 2, 3), self.offset, dtype=np.uint8), {}

    def step(self, action: np.ndarray) -> Any:
        self.t += 1
        obs = np.full((2, 2, 3), 10 * self.t + self.offset, dtype=np.uint8)
        return obs, 0.0, False, self.t >= 3, {}


def encode(frames: np.ndarray) -> np.ndarray:
    v = frames.reshape(len(frames), -1)[:, 0].astype(np.float32)
    return np.stack([v, np.full_like(v, 10.0)], axis=1)


def test_the_wrapper_carries_one_pointer_per_env_and_shows_it_to_the_policy() -> None:
    demo = np.array([[0.0, 10.0], [10.0, 10.0], [20.0, 10.0], [30.0, 10.0]], dtype=np.float32)
    venv = DummyVecEnv([lambda: Counting(0), lambda: Counting(5)])
    env = EmbeddingReward(venv, encode, make_reward("ordered", demo, xi_r=0.99, window=1), demo)
    assert env.observation_space.shape == (3,)  # h, then the pointer's fraction
    np.testing.assert_allclose(env.reset(), [[0, 10, 0], [5, 10, 0]])
    act = np.zeros((2, 1), dtype=np.float32)
    # env 0 shows the demonstration's frames in order; env 1's codes ([15, 10], [25, 10], ...) are 11-23
    # degrees from every frame of its window (cosine < 0.99): off the demonstration, pointer at 0, -1
    for t in (1, 2):
        obs, r, done, infos = env.step(act)
        np.testing.assert_allclose(r, [t / 3 - 1, -1.0], atol=1e-6)
        np.testing.assert_allclose(obs[:, 2], [t / 3, 0.0], atol=1e-6)
        assert [i["pointer"] for i in infos] == [t, 0]
    obs, r, done, infos = env.step(act)  # the time limit: the demonstration's end, then a new episode
    assert done.all()
    np.testing.assert_allclose(r, [0.0, -1.0], atol=1e-6)
    np.testing.assert_allclose(infos[0]["terminal_observation"], [30, 10, 1.0])
    np.testing.assert_allclose(obs, [[0, 10, 0], [5, 10, 0]])  # the pointer restarts with the episode
    obs, r, done, infos = env.step(act)
    np.testing.assert_allclose(r, [1 / 3 - 1, -1.0], atol=1e-6)


def _tiny_run(tiny_dataset: Any, tmp_path: Any) -> Any:
    from tpil.train import TrainConfig, train

    run = tmp_path / "rep"
    train(TrainConfig(data=str(tiny_dataset), out=str(run), steps=2, k=4, xi=2, groups=2, h_groups=2,
                      h_views=2, width=4), progress=False)  # fmt: skip
    return run


SMALL = dict(steps=256, n_envs=2, vec="dummy", eval_every=64, eval_episodes=2, final_episodes=2, n_steps=32,
             batch_size=64, check_episodes=2)  # fmt: skip


def test_auto_gate_starts_again_stricter_and_stop_on_exploit_keeps_what_was_evaluated(
    tiny_dataset: Any, tmp_path: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    """With a bound every evaluation passes, ``auto`` abandons the 0.2 and 0.5 gates at their first
    evaluation and runs 0.8 to its end; ``--stop-on-exploit`` stops at the first evaluation."""
    import json

    import tpil.rl.imitate as im
    import tpil.rl.stops as stops
    from tpil.rl.config import ImitateConfig

    run = _tiny_run(tiny_dataset, tmp_path)
    monkeypatch.setattr(stops, "exploit_bound", lambda check: float("-inf"))
    r = im.imitate(ImitateConfig(run=str(run), reward="ordered", xi_quantile="auto", out=str(tmp_path / "a"),
                                 **SMALL), progress=False)  # fmt: skip
    tried = [(a["xi_quantile"], a["stopped"]["step"] if a["stopped"] else None) for a in r["gate_attempts"]]
    assert tried == [(0.2, 64), (0.5, 64), (0.8, None)]
    xis = [a["xi_r"] for a in r["gate_attempts"]]
    assert xis[0] < xis[1] < xis[2]  # stricter quantiles of the same held-out cosines
    saved = json.loads((tmp_path / "a" / "imitate.json").read_text())
    assert saved["xi_quantile"] == 0.8 and saved["xi_r"] == xis[2] and saved["steps_run"] == 256
    assert saved["steps_all_attempts"] == 64 + 64 + 256
    assert json.loads((tmp_path / "a" / "reward_config.json").read_text())["xi_quantile"] == 0.8

    cfg = ImitateConfig(
        run=str(run), reward="ordered", stop_on_exploit=True, out=str(tmp_path / "s"), **SMALL
    )
    r = im.imitate(cfg, progress=False)
    assert r["stopped"]["step"] == 64 and r["steps_run"] == 64 and r["steps"] == 256
    assert r["selections"]["last"]["step"] == 64 and (tmp_path / "s" / "policy.safetensors").exists()


def test_auto_gate_and_stop_flags_refused_where_they_mean_nothing(tiny_dataset: Any, tmp_path: Any) -> None:
    from cli_harness import assert_refused, cli

    run = _tiny_run(tiny_dataset, tmp_path)
    for bad, needle in (
        (["--xi-quantile", "often"], "--xi-quantile must be a number in [0, 1] or auto, got 'often'"),
        (["--xi-quantile", "1.5"], "--xi-quantile must be a number in [0, 1] or auto"),
        (["--xi-quantile", "auto", "--reward", "cosine"], "the cosine reward has none"),
        (["--xi-quantile", "auto", "--stop-on-exploit"], "give one of them"),
        (["--xi-quantile", "auto", "--xi-r", "0.9"], "drop --xi-r"),
        (["--stop-on-exploit", "--check-episodes", "0"], "need the reward check's returns"),
    ):
        assert_refused(cli("imitate", str(run), *bad, "--out", str(tmp_path / "im")), needle)
        assert not (tmp_path / "im").exists()


def test_a_success_is_paid_as_staying_in_its_final_state_with_the_pointer_moving_on() -> None:
    """The absorbing payment of an episode the env ended on success: the final frame repeats until the
    horizon and the pointer follows its rule, so a final frame that looks like the demonstration's end is
    paid as reaching it, one window a step; a frame-level reward is paid its final value every step."""
    final = at([200.0])[0]  # the demonstration's last frame
    loose = make_reward("ordered", DEMO, xi_r=LOOSE)
    # pointer 5: the window 5..8 reaches frame 8 (40 degrees, cosine 0.77 >= 0.71): -0.2, then 10: 0, 0
    assert loose.absorbing(final, 5, -0.5, t=5, horizon=9, gamma=0.5) == pytest.approx(0.5 * -0.2)
    # at a tight gate the final frame matches no frame of the window: -1 at every repeat
    tight = make_reward("ordered", DEMO, xi_r=TIGHT)
    want = -(0.5 + 0.25 + 0.125 + 0.0625)
    assert tight.absorbing(final, 5, -0.5, t=5, horizon=9, gamma=0.5) == pytest.approx(want)
    assert tight.absorbing(final, 5, -0.5, t=9, horizon=9, gamma=0.5) == 0.0  # the time limit: nothing
    progress = make_reward("progress", DEMO, xi_r=TIGHT)
    assert progress.absorbing(final, 0, -0.5, t=5, horizon=9, gamma=0.5) == pytest.approx(0.5 * want)


def test_per_frame_gates_judge_each_frame_by_its_own_gate() -> None:
    """``--gate per-frame``: the nearest frame of the window passes by its own gate; the gates are the
    quantile of held-out runs' best cosines to each frame."""
    from tpil.rl.demo import calibrate_frame_gates

    # 10 degrees off frame 1 (cosine 0.985): a tight gate there refuses it, a loose one takes it
    gates = np.full(DEMO_FRAMES, TIGHT)
    assert list(
        make_reward("ordered", DEMO, xi_r=0.0, frame_gates=gates).pointer_path(at([0.0, 30.0]))[1]
    ) == [0]
    gates[1] = LOOSE
    assert list(
        make_reward("ordered", DEMO, xi_r=0.0, frame_gates=gates).pointer_path(at([0.0, 30.0]))[1]
    ) == [1]

    class Identity:
        def fpv(self, frames: np.ndarray) -> np.ndarray:
            return frames

    # two held-out runs: one passes through frames 0 and 2 exactly, the other 20 degrees from each frame
    runs = [at([0.0, 40.0]), at([10.0, 30.0, 50.0])]
    demo = at([0.0, 20.0, 40.0])
    got = calibrate_frame_gates(Identity(), demo, runs, 0.0)  # type: ignore[arg-type]
    # best cosines: run 1: 1, cos 20, 1; run 2: cos 10, cos 10, cos 10; the minimum over runs
    c10, c20 = np.cos(np.radians(10.0)), np.cos(np.radians(20.0))
    np.testing.assert_allclose(got, [c10, c20, c10], rtol=1e-6)


# orca (ORCA's ordered coverage, online) and the ordered reward's optional rules
def orca_offline(cost: np.ndarray, tau: float) -> np.ndarray:
    """ORCA's recurrence over a whole (learner x demonstration) cost matrix, cell by cell as the paper
    writes it: the reward of learner frame i is the coverage of the last demonstration frame."""
    p = np.exp(-cost / tau)
    n, m = p.shape
    cov = np.zeros((n, m))
    for i in range(n):
        for j in range(m):
            before = cov[i - 1, j] if i > 0 else 0.0  # nothing is covered before the first frame
            left = cov[i, j - 1] if j > 0 else 1.0  # the frame before the demonstration always is
            cov[i, j] = max(before, left * p[i, j]) if j < m - 1 else left * p[i, j]
    return cov[:, -1]


def test_orca_on_a_hand_computed_three_by_three_case() -> None:
    # demonstration frames at 0, 90 and 180 degrees; the learner at 0, 90, 180: cos 1 on the diagonal
    demo = at([0.0, 90.0, 180.0])
    r = make_reward("orca", demo, tau=1.0)
    rewards, _ = r.state_path(at([0.0, 0.0, 90.0, 180.0]))  # reset frame first
    e = math.e
    # p = exp(-(1 - cos)): 1 on a match, e^-1 at 90 degrees, e^-2 at 180
    # step 1 (0 deg): row [1, e^-1, e^-1 * e^-2] -> reward e^-3
    # step 2 (90 deg): col0 max(1, e^-1) = 1; col1 max(e^-1, 1 * 1) = 1; last 1 * e^-1
    # step 3 (180 deg): col0 1; col1 max(1, e^-1) = 1; last 1 * p(180, 180) = 1
    np.testing.assert_allclose(rewards, [e**-3, e**-1, 1.0], rtol=1e-5)


def test_orca_online_equals_its_recurrence_on_random_codes() -> None:
    rng = np.random.default_rng(0)
    for trial in range(20):
        demo = rng.normal(size=(int(rng.integers(2, 12)), 4)).astype(np.float32)
        agent = rng.normal(size=(int(rng.integers(1, 15)) + 1, 4)).astype(np.float32)
        tau = float(rng.uniform(0.05, 2.0))
        online, states = make_reward("orca", demo, tau=tau).state_path(agent)
        an = agent[1:] / np.linalg.norm(agent[1:], axis=1, keepdims=True)
        dn = demo / np.linalg.norm(demo, axis=1, keepdims=True)
        want = orca_offline(1.0 - an @ dn.T, tau)
        np.testing.assert_allclose(online, want, rtol=1e-4, atol=1e-12, err_msg=f"trial {trial}")
        assert states.shape == (len(agent) - 1, len(demo))


def test_orca_carries_one_row_per_env_and_its_fraction_is_the_rows_mean() -> None:
    r = make_reward("orca", DEMO, tau=0.5)
    state = r.initial_state(2)
    assert state.shape == (2, len(DEMO)) and not state.any()
    # env 0 walks the demonstration, env 1 stays at the start: env 0's coverage and reward grow faster
    for t in range(1, 6):
        rewards, state = r.step(at([STEP * t, 0.0]), state)
    frac = r.fraction(state)
    np.testing.assert_allclose(frac, state.mean(axis=1))
    assert frac[0] > frac[1] and rewards[0] > rewards[1]


def test_furthest_advance_jumps_to_the_furthest_gated_frame_of_the_window() -> None:
    r = make_reward("ordered", DEMO, xi_r=LOOSE, window=3, advance="furthest")
    # at 20 degrees the window 0..3 holds frames at 0..60, 20, 0, 20 and 40 degrees away: all pass (45)
    rewards, pointers = r.pointer_path(at([0.0, 20.0]))
    assert list(pointers) == [3] and rewards[0] == pytest.approx(3 / LAST - 1)
    # nearest would stay at frame 1
    assert list(make_reward("ordered", DEMO, xi_r=LOOSE, window=3).pointer_path(at([0.0, 20.0]))[1]) == [1]
    # a still agent walks to the end under furthest (the reason nearest is the built-in rule)
    furthest = make_reward("ordered", DEMO, xi_r=LOOSE, advance="furthest")
    _, still = furthest.pointer_path(at([0.0] + [0.0] * 4))
    assert list(still) == [2, 2, 2, 2]  # 0 degrees: frames 0..2 pass (0, 20, 40), never frame 3 (60)


def test_hold_pays_the_pointers_value_off_the_gate_instead_of_minus_one() -> None:
    frames = [20.0, 40.0, 60.0, 200.0, 200.0]  # three frames on the demonstration, then far off it
    pen, p1 = make_reward("ordered", DEMO, xi_r=TIGHT).pointer_path(at([0.0, *frames]))
    hold, p2 = make_reward("ordered", DEMO, xi_r=TIGHT, off_gate="hold").pointer_path(at([0.0, *frames]))
    np.testing.assert_array_equal(p1, p2)  # the pointer moves alike
    np.testing.assert_allclose(pen[3:], [-1.0, -1.0])
    np.testing.assert_allclose(hold[3:], [3 / LAST - 1, 3 / LAST - 1])  # the pointer's value, 3 frames in
    np.testing.assert_allclose(hold[:3], pen[:3])


def test_the_ordered_rules_and_tau_are_refused_with_another_reward(tmp_path: object) -> None:
    with pytest.raises(
        TpilError, match="--advance is a setting of the ordered reward; --reward progress has none"
    ):
        ImitateConfig(run="r", reward="progress", advance="furthest")
    with pytest.raises(TpilError, match="--off-gate is a setting of the ordered reward"):
        ImitateConfig(run="r", reward="orca", off_gate="hold")
    with pytest.raises(TpilError, match="--tau is a setting of the orca reward; --reward ordered has none"):
        ImitateConfig(run="r", reward="ordered", tau=0.5)
    with pytest.raises(TpilError, match="--window is a setting of the ordered reward; --reward cosine"):
        ImitateConfig(run="r", reward="cosine", window=5)
    with pytest.raises(TpilError, match="--gate is a setting of the ordered reward"):
        ImitateConfig(run="r", reward="progress", gate="per-frame")
    with pytest.raises(TpilError, match="--advance must be one of nearest, furthest"):
        ImitateConfig(run="r", reward="ordered", advance="far")
    for bad in (0.0, -1.0, float("nan"), "x"):
        with pytest.raises(TpilError, match="--tau must be a number above 0"):
            ImitateConfig(run="r", reward="orca", tau=bad)  # type: ignore[arg-type]
    with pytest.raises(TpilError, match="--tau"):
        RewardCheckConfig(run="r", reward="progress", tau=1.0)
    # resolved: the recorded values are the ones used
    cfg = ImitateConfig(run="r", reward="ordered")
    assert (cfg.advance, cfg.off_gate, cfg.tau) == ("furthest", "penalty", None)  # the default preset's
    assert ImitateConfig(run="r", reward="ordered", advance="nearest").advance == "nearest"
    assert ImitateConfig(run="r", reward="progress").advance is None  # the preset's rules only with ordered
    assert ImitateConfig(run="r", reward="orca").tau == 1.0
    assert RewardCheckConfig(run="r", reward="all", advance="furthest").advance == "furthest"
    # ot's pace: refused with a reward that has none, checked, resolved to stretch (the first rule)
    with pytest.raises(TpilError, match="--pace is a setting of the ot and temporal-ot reward"):
        ImitateConfig(run="r", reward="ordered", pace="hold")
    with pytest.raises(TpilError, match="--pace must be one of stretch, hold, got 'slow'"):
        ImitateConfig(run="r", reward="temporal-ot", pace="slow")
    assert ImitateConfig(run="r", reward="temporal-ot").pace == "stretch"
    assert ImitateConfig(run="r", reward="ot", pace="hold").pace == "hold"
    assert RewardCheckConfig(run="r", reward="all", pace="hold").pace == "hold"


def test_every_reward_is_in_the_help_and_the_docs_table_from_one_registry() -> None:
    """--help of imitate and reward-check, and docs/imitation.md's table of rewards, name every reward of
    the registry with its line: adding a reward without its words fails here."""
    import re
    from pathlib import Path

    from tpil.cli import build_parser
    from tpil.rl.config import PRESETS
    from tpil.rl.registry import REWARD_SPECS

    for command in ("imitate", "reward-check"):
        parser = build_parser(command)
        sub = next(a for a in parser._actions if a.choices and command in a.choices).choices[command]
        text = " ".join(sub.format_help().split())
        for spec in REWARD_SPECS:
            if command == "reward-check" and spec.name == "env":
                assert "env: the env" not in text
                continue
            assert f"{spec.name}: {' '.join(spec.summary.split())}" in text, (command, spec.name)
    help_text = " ".join(
        next(a for a in build_parser("imitate")._actions if a.choices and "imitate" in a.choices)
        .choices["imitate"]
        .format_help()
        .split()
    )
    assert (
        f"the {PRESETS['default']['reward']} reward" in help_text and "progress reward, a 64" not in help_text
    )
    docs = (Path(__file__).parents[1] / "docs" / "imitation.md").read_text()
    table = set(re.findall(r"^\| `([a-z-]+)` \|", docs, flags=re.M))
    assert {s.name for s in REWARD_SPECS} <= table, {s.name for s in REWARD_SPECS} - table


@pytest.mark.parametrize(
    ("command", "cls"), [("imitate", ImitateConfig), ("reward-check", RewardCheckConfig)]
)
def test_help_has_every_setting_in_one_group(command: str, cls: type) -> None:
    """tpil imitate --help and tpil reward-check --help show their settings in sections (demonstration,
    reward, ..., run): every field but the positional run is in exactly one, and the reward's are together."""
    import dataclasses

    from tpil.cli import build_parser

    groups = cls.HELP_GROUPS  # type: ignore[attr-defined]
    grouped = [n for names in groups.values() for n in names]
    assert sorted(grouped) == sorted(f.name for f in dataclasses.fields(cls) if f.name != "run")
    parser = build_parser(command)
    sub = next(a for a in parser._actions if a.choices and command in a.choices).choices[command]
    titles = [g.title for g in sub._action_groups]
    assert titles[-len(groups) :] == list(groups)
    section = next(g for g in sub._action_groups if g.title.startswith("reward"))
    assert {a.dest for a in section._group_actions} >= {"reward", "advance", "off_gate", "tau", "xi_r"}


def test_the_reward_check_before_ppo_gets_every_reward_setting(monkeypatch: pytest.MonkeyPatch) -> None:
    """imitate's check is built from one reward spec (registry.REWARD_FIELDS), so no setting is dropped
    on the way (the --xi-quantile of --gate per-frame was, once)."""
    from dataclasses import fields

    import tpil.rl.imitate as im
    from tpil.rl.registry import REWARD_FIELDS, REWARD_SPECS

    options = {o for s in REWARD_SPECS for o in s.options}
    for cls in (ImitateConfig, RewardCheckConfig):
        assert options | set(REWARD_FIELDS) <= {f.name for f in fields(cls)}, cls.__name__
    seen: list[RewardCheckConfig] = []

    def fake_check(rc: RewardCheckConfig, enc: object, demo: object) -> dict[str, object]:
        seen.append(rc)
        raise StopIteration

    monkeypatch.setattr(im, "reward_check", fake_check)
    cfg = ImitateConfig(run="r", reward="ordered", gate="per-frame", xi_quantile=0.35, window=5,
                        advance="nearest", off_gate="hold")  # fmt: skip
    with pytest.raises(StopIteration):
        im.check_reward(cfg, None, {"name": "traj_0001"}, 0.61)  # type: ignore[arg-type]
    rc = seen[0]
    assert (rc.reward, rc.gate, rc.xi_quantile, rc.window, rc.advance, rc.off_gate, rc.xi_r) == (
        "ordered",
        "per-frame",
        0.35,
        5,
        "nearest",
        "hold",
        0.61,
    )


def test_the_demonstration_itself_is_scored_as_an_episode_that_ends_on_success() -> None:
    """The reward check's ``demonstration_return``: the demonstration's own frames, reset frame first, paid
    up to its first success and then the absorbing tail of its final frame (hand-computed)."""
    from tpil.rl.reward_check import demonstration_return

    r = make_reward("ordered", DEMO, xi_r=TIGHT)  # the agent's frames are the demonstration's: one a step
    # frames 1..4 pay 1/10 - 1 .. 4/10 - 1 = -3.0; success at frame 4 ends the episode, and its frame
    # repeated until the horizon 6 keeps the pointer at 4: 0.5 * -0.6 + 0.25 * -0.6 = -0.45
    assert demonstration_return(r, DEMO, 4, 6, 0.5, terminate_on_success=True) == pytest.approx(-3.45)
    # episodes that do not end on success: its first 6 steps, -0.9 .. -0.4
    assert demonstration_return(r, DEMO, 4, 6, 0.5, terminate_on_success=False) == pytest.approx(-3.9)
    assert demonstration_return(r, DEMO, None, 6, 0.5, terminate_on_success=True) == pytest.approx(-3.9)


def test_the_exploit_bound_starts_from_what_doing_the_task_earns() -> None:
    from tpil.rl.stops import exploit_bound, reward_exploit

    check = {"learned_return": {"expert": -20.0, "random": -40.0}}
    assert exploit_bound(check) == pytest.approx(-10.0)  # a check without the demonstration: expert + 0.5 gap
    # the demonstration itself earns more than the check's experts: -12 + 0.3 * 20
    check["learned_return"]["demonstration"] = -12.0
    assert exploit_bound(check) == pytest.approx(-6.0)
    assert not reward_exploit(check, -9.3)["suspected"]  # type: ignore[index]
    assert reward_exploit(check, -4.1)["suspected"]  # type: ignore[index]
    # a demonstration that earns less than the experts: the experts' return is the reference
    check["learned_return"]["demonstration"] = -27.5
    assert exploit_bound(check) == pytest.approx(-14.0)


def test_a_loose_gate_is_warned_of_for_the_gated_frame_rewards_only() -> None:
    """The block world's calibrated gate (0.041) and Panda's held-out exploit (0.312) are below 0.5 and
    warned of; the gates of the runs that imitated (0.548 the lowest) are not; nor a reward without a gate
    or one whose threshold is the paper's own."""
    from tpil.rl.reward_check import format_reward_check
    from tpil.rl.stops import loose_gate_warning

    line = loose_gate_warning("ordered", 0.041)
    assert line is not None and "0.041" in line and "--xi-quantile" in line and "\n" not in line
    assert loose_gate_warning("progress", 0.312) is not None
    assert loose_gate_warning("ordered", 0.548) is None and loose_gate_warning("ordered", 0.5) is None
    assert loose_gate_warning("paper", 0.041) is None and loose_gate_warning("ot", None) is None
    behaviours = {"expert": {"learned_return_mean": -1.0, "learned_return_std": 0.0, "success_rate": 1.0,
                             "env_return_mean": 0.0}}  # fmt: skip
    r = {"behaviours": behaviours, "ordered": True, "auc_success": 1.0, "spearman_env_return": 1.0}
    shown = format_reward_check({"xi_r": 0.041, "rewards": {"ordered": r, "cosine": r}})
    assert shown.count("warning: the gate xi_r 0.041") == 1  # under the ordered reward, not the cosine


def test_a_run_recorded_before_the_ordered_rules_existed_reloads_with_the_first_ones(tmp_path: Any) -> None:
    """A run's ``imitate.json`` without ``advance`` / ``off_gate`` (issue 32's) ran nearest and penalty,
    whatever today's preset says; a run that recorded them keeps its own."""
    import json

    from tpil.rl.policy import recorded_config

    (tmp_path / "imitate.json").write_text(json.dumps({"config": {"run": "r", "reward": "ordered"}}))
    old = recorded_config(tmp_path)
    assert (old.advance, old.off_gate) == ("nearest", "penalty")
    new = {"run": "r", "reward": "ordered", "advance": "furthest", "off_gate": "hold"}
    (tmp_path / "imitate.json").write_text(json.dumps({"config": new}))
    assert (recorded_config(tmp_path).advance, recorded_config(tmp_path).off_gate) == ("furthest", "hold")
    # a temporal-ot run recorded before its pace was a setting stretched the demonstration
    (tmp_path / "imitate.json").write_text(json.dumps({"config": {"run": "r", "reward": "temporal-ot"}}))
    assert recorded_config(tmp_path).pace == "stretch"
