"""The learner's training loop on the imitation envs (PPO or SAC, :mod:`tpil.rl.algos`): the evaluation
callback that keeps the selected policies, and the final evaluation of each."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.vec_env import VecEnv, VecNormalize, sync_envs_normalization
from tqdm import tqdm

from tpil.rl.algos import make_model
from tpil.rl.config import ImitateConfig
from tpil.rl.envs import run_episodes
from tpil.rl.policy import Snapshot
from tpil.rl.registry import EPISODIC
from tpil.rl.stops import Stops, selected
from tpil.rl.wrapper import EmbeddingReward


class EpisodicRelabel(BaseCallback):
    """PPO with a reward known when the episode ends (``ot``, ``temporal-ot``): the wrapper pays 0 a step
    and the episode's whole return on its last step; at the rollout's end every step of the rollout gets
    its own reward instead, and the returns and advantages are computed again.

    An episode cut by the rollout's end is paid the rewards of its frames so far (the transport of its
    prefix onto the whole demonstration); when it ends in a later rollout, its steps there get the
    whole episode's rewards (the steps already trained on keep theirs)."""

    def __init__(self, wrapper: EmbeddingReward) -> None:
        super().__init__()
        self.wrapper = wrapper
        self.steps: list[list[tuple[int, float]]] = [[] for _ in range(wrapper.num_envs)]
        self.fixes: list[tuple[int, int, float]] = []

    def _on_rollout_start(self) -> None:
        self.steps = [[] for _ in range(self.wrapper.num_envs)]
        self.fixes = []

    def _relabel(self, i: int, per_step: np.ndarray) -> None:
        k = len(self.steps[i])
        for (pos, paid), r in zip(self.steps[i], per_step[len(per_step) - k :], strict=True):
            self.fixes.append((pos, i, float(r) - paid))
        self.steps[i] = []

    def _on_step(self) -> bool:
        pos, paid = int(self.locals["n_steps"]), self.locals["rewards"]
        for i, (done, info) in enumerate(zip(self.locals["dones"], self.locals["infos"], strict=True)):
            self.steps[i].append((pos, float(paid[i])))
            if done:
                self._relabel(i, np.asarray(info["episode_rewards"]))
        return True

    def _on_rollout_end(self) -> None:
        for i in range(self.wrapper.num_envs):
            if self.steps[i]:
                self._relabel(i, self.wrapper.episode_so_far(i))
        buf = self.model.rollout_buffer  # type: ignore[attr-defined]
        for pos, i, delta in self.fixes:
            buf.rewards[pos, i] += delta
        buf.compute_returns_and_advantage(last_values=self.locals["values"], dones=self.locals["dones"])


def embedding_wrapper(venv: VecEnv) -> EmbeddingReward:
    """The :class:`EmbeddingReward` under a vec env's wrappers (VecNormalize)."""
    while not isinstance(venv, EmbeddingReward):
        venv = venv.venv  # type: ignore[attr-defined]
    return venv


class ImitationCallback(BaseCallback):
    """Logs the training reward's return and true success of finished episodes; evaluates the policy every
    ``eval_every`` steps and keeps, with its normaliser statistics, the best one by true success (ties:
    continuous reward) and the best one by the learned reward's return."""

    def __init__(self, eval_env: VecEnv, cfg: ImitateConfig, bar: tqdm, stops: Stops) -> None:
        super().__init__()
        self.stops = stops
        self.stopped: dict[str, Any] | None = None
        self.eval_env, self.cfg, self.bar = eval_env, cfg, bar
        self.best: dict[str, tuple[float, ...]] = {"best": (-np.inf,), "learned-return": (-np.inf,)}
        self.snapshots: dict[str, tuple[int, Snapshot]] = {}
        self.next_eval = cfg.eval_every
        self.history: list[dict[str, Any]] = []
        self._ret: np.ndarray | None = None
        self._succ: np.ndarray | None = None

    def _on_step(self) -> bool:
        infos, dones = self.locals["infos"], self.locals["dones"]
        if self._ret is None:
            self._ret = np.zeros(len(infos))
            self._succ = np.zeros(len(infos), dtype=bool)
        assert self._succ is not None
        for i, info in enumerate(infos):
            self._ret[i] += float(info.get("learned_reward", info.get("env_reward", 0.0)))
            self._succ[i] |= bool(info.get("is_success", False))
            if dones[i]:
                self.logger.record_mean("imitate/learned_return", float(self._ret[i]))
                self.logger.record_mean("imitate/true_success", float(self._succ[i]))
                self.logger.record_mean(
                    "imitate/continuous_reward", float(info.get("continuous_reward", 0.0))
                )
                self._ret[i], self._succ[i] = 0.0, False
        self.bar.update(len(infos))
        if self.num_timesteps >= self.next_eval:
            while self.next_eval <= self.num_timesteps:
                self.next_eval += self.cfg.eval_every
            self.evaluate()
        return self.stopped is None

    def evaluate(self, last: bool = False) -> None:
        """One evaluation; ``last`` also keeps the policy as the ``last`` selection."""
        train_env = self.model.get_env()
        assert train_env is not None
        if isinstance(train_env, VecNormalize) and isinstance(self.eval_env, VecNormalize):
            sync_envs_normalization(train_env, self.eval_env)
        r = run_episodes(self.eval_env, self.cfg.eval_episodes, self.model, self.cfg.seed + 10_000)
        self.logger.record("eval/success_rate", r["success_rate"])
        self.logger.record("eval/continuous_reward", r["continuous_reward_mean"])
        self.logger.record("eval/learned_return", r["return_mean"])
        self.history.append({"step": self.num_timesteps, **r})
        keys = {
            "best": (r["success_rate"], r["continuous_reward_mean"]),
            "learned-return": (r["return_mean"],),
        }
        snap: Snapshot | None = None
        for name, key in keys.items():
            if key > self.best[name]:
                self.best[name] = key
                snap = snap or Snapshot(self.model, train_env)
                self.snapshots[name] = (self.num_timesteps, snap)
        if last:
            self.snapshots["last"] = (self.num_timesteps, snap or Snapshot(self.model, train_env))
        self.bar.set_postfix(succ=f"{r['success_rate']:.2f}", best=f"{self.best['best'][0]:.2f}")
        if not last:
            self.stopped = self.stops.at_evaluation(self.num_timesteps, r["return_mean"])


def train_policy(cfg: ImitateConfig, train_env: VecEnv, eval_env: VecEnv, out: Path, progress: bool,
                 stops: Stops | None = None) -> tuple[dict[str, Any], Snapshot | None]:  # fmt: skip
    """The learner (PPO or SAC) with the evaluation callback, then ``final_episodes`` of each selection
    (``best``, ``last``, ``learned-return``). Closes both envs. Returns the result (the fields of
    ``cfg.select``'s evaluation at the top level, every selection under ``selections``) and the selected
    policy.

    ``stops``: the attempt's early stops (:class:`tpil.rl.stops.Stops`; default none): where one ends the
    run ``result["stopped"]`` says why, and a run it abandons (an auto gate that is not the last) returns
    no final evaluations and no policy."""
    stops = stops or Stops()
    model = make_model(cfg, train_env, out)
    bar = tqdm(total=cfg.steps, desc=f"imitate {cfg.demo} {cfg.reward}", unit="step", disable=not progress)
    cb = ImitationCallback(eval_env, cfg, bar, stops)
    callbacks: list[BaseCallback] = [cb]
    if cfg.reward in EPISODIC:
        callbacks.append(EpisodicRelabel(embedding_wrapper(train_env)))
    t0 = time.perf_counter()
    selections: dict[str, dict[str, Any]] = {}
    try:
        model.learn(total_timesteps=cfg.steps, callback=CallbackList(callbacks), tb_log_name=cfg.algo)
        train_seconds = time.perf_counter() - t0
        if stops.abandons(cb.stopped):
            return {"stopped": cb.stopped, "history": cb.history, "train_seconds": train_seconds}, None
        cb.evaluate(last=True)
        by_step: dict[int, dict[str, Any]] = {}
        for name, (step, snap) in sorted(cb.snapshots.items()):
            if step not in by_step:  # two selections of the same evaluation share one final evaluation
                snap.restore(model, eval_env)
                by_step[step] = run_episodes(eval_env, cfg.final_episodes, model, cfg.seed + 20_000)
            selections[name] = {"step": step, **by_step[step]}
    finally:
        bar.close()
        model.logger.close()  # TensorBoard's files are complete before the directory moves
        train_env.close()
        eval_env.close()
    result = {
        **selected(selections, cfg.select),
        "selections": selections,
        "steps": cfg.steps,
        "steps_run": int(model.num_timesteps),
        "stopped": cb.stopped,
        "train_seconds": train_seconds,
        "env_steps_per_s": model.num_timesteps / train_seconds,
        "history": cb.history,
    }
    return result, cb.snapshots[cfg.select][1]
