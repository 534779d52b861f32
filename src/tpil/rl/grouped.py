"""``--vec grouped``: a Stable-Baselines3 ``VecEnv`` whose envs live in a few worker processes, several to a
worker, and whose workers encode their envs' frames as one batch.

SB3's ``SubprocVecEnv`` gives every env its own process and sends its frames to the main process, which
encodes all of them in one batch while the workers wait: on 2 cores that serial encoding cost about 1.1 ms
of every env step (cProfile; BENCHMARKS.md, "A sweep in an hour"). Here each of ``workers`` processes
steps its share of the envs in turn (SB3's own ``DummyVecEnv``, so resets, ``terminal_observation`` and
``reset_infos`` follow SB3's rules exactly) and, given a run, encodes the share's frames, terminal ones
included, as one batch before sending the codes. Nothing of SB3's is re-implemented but the pipes.
"""

from __future__ import annotations

import multiprocessing
import signal
from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv
from stable_baselines3.common.vec_env.base_vec_env import CloudpickleWrapper, VecEnvIndices, VecEnvStepReturn

CLOSE_TIMEOUT = 10.0  # seconds close() waits for a worker's reply, then for its exit


def _worker(remote: Any, parent: Any, fns: CloudpickleWrapper, encoder_run: str | None) -> None:
    """One worker's loop: a ``DummyVecEnv`` of its envs, commands from the pipe, codes or frames back."""
    if multiprocessing.parent_process() is not None:  # the parent handles Ctrl-C
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    parent.close()
    venv = DummyVecEnv(fns.var)
    codes = None
    if encoder_run is not None:
        from tpil.rl.demo import WorkerEncoder  # torch and the model: only in a worker that encodes

        codes = WorkerEncoder(encoder_run)

    def encode(obs: Any, infos: list[dict[str, Any]] | None = None) -> np.ndarray:
        obs = np.asarray(obs)  # a Box observation: one array for the worker's envs
        if codes is None:
            return obs
        done = [i for i, info in enumerate(infos or []) if "terminal_observation" in info]
        frames = [obs, *[infos[i]["terminal_observation"][None] for i in done]] if infos else [obs]
        h = codes(np.concatenate(frames))  # one batch: this step's frames and the finished episodes' last
        for k, i in enumerate(done):
            infos[i]["terminal_observation"] = h[len(obs) + k]  # type: ignore[index]
        return h[: len(obs)]

    try:
        while True:
            cmd, data = remote.recv()
            if cmd == "step":
                obs, rewards, dones, infos = venv.step(data)
                remote.send((encode(obs, infos), rewards, dones, infos, list(venv.reset_infos)))
            elif cmd == "reset":
                seeds, options = data
                venv._seeds, venv._options = list(seeds), list(options)
                obs = venv.reset()
                remote.send((encode(obs), list(venv.reset_infos)))
            elif cmd == "get_spaces":
                remote.send((codes.space if codes is not None else venv.observation_space, venv.action_space))
            elif cmd == "call":
                name, args, kwargs, indices = data
                remote.send(getattr(venv, name)(*args, indices=indices, **kwargs))
            elif cmd == "set_attr":
                name, value, indices = data
                venv.set_attr(name, value, indices)
                remote.send(None)
            elif cmd == "close":
                venv.close()
                remote.close()
                break
    except (EOFError, KeyboardInterrupt):  # the main process went away
        venv.close()


class GroupedVecEnv(VecEnv):
    """``len(env_fns)`` envs in ``workers`` processes (the envs split as evenly as they go, in order), the
    frames encoded in the workers by ``encoder_run``'s FPV encoder when one is given (the observations are
    then its codes). Every observation, reward, done, info and reset info is what SB3's ``DummyVecEnv`` of
    the same envs gives, but for the encoding's float rounding (tested)."""

    def __init__(self, env_fns: list[Callable[[], gym.Env]], workers: int, encoder_run: str | None = None,
                 start_method: str = "spawn") -> None:  # fmt: skip
        n = len(env_fns)
        workers = max(1, min(int(workers), n))
        bounds = np.linspace(0, n, workers + 1).round().astype(int)
        self.slices = [slice(int(a), int(b)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)]
        ctx = multiprocessing.get_context(start_method)
        pipes = [ctx.Pipe() for _ in self.slices]
        self.remotes = [a for a, _ in pipes]
        self.processes = []
        for (remote, work), sl in zip(pipes, self.slices, strict=True):
            args = (work, remote, CloudpickleWrapper(env_fns[sl]), encoder_run)
            proc = ctx.Process(target=_worker, args=args, daemon=True)  # type: ignore[attr-defined]
            proc.start()
            self.processes.append(proc)
            work.close()
        self.pending = [0] * len(self.remotes)  # each worker's replies not yet read
        self._ask(0, ("get_spaces", None))
        observation_space, action_space = self._answer(0)
        self.closed = False
        super().__init__(n, observation_space, action_space)

    def _ask(self, i: int, message: tuple[str, Any]) -> None:
        self.remotes[i].send(message)
        self.pending[i] += 1

    def _answer(self, i: int) -> Any:
        out = self.remotes[i].recv()
        self.pending[i] -= 1
        return out

    def step_async(self, actions: np.ndarray) -> None:
        for i, sl in enumerate(self.slices):
            self._ask(i, ("step", actions[sl]))

    def step_wait(self) -> VecEnvStepReturn:
        results = [self._answer(i) for i in range(len(self.remotes))]
        self.reset_infos = [info for r in results for info in r[4]]
        infos = [info for r in results for info in r[3]]
        return (np.concatenate([r[0] for r in results]), np.concatenate([r[1] for r in results]),
                np.concatenate([r[2] for r in results]), infos)  # fmt: skip

    def reset(self) -> np.ndarray:
        for i, sl in enumerate(self.slices):
            self._ask(i, ("reset", (self._seeds[sl], self._options[sl])))
        results = [self._answer(i) for i in range(len(self.remotes))]
        self.reset_infos = [info for r in results for info in r[1]]
        self._reset_seeds()
        self._reset_options()
        return np.concatenate([r[0] for r in results])

    def close(self) -> None:
        """Read what each worker still owes (a step that Ctrl-C or SIGTERM cut short may have read some
        workers' replies and not others'), ask them to close, and end any that do not within
        :data:`CLOSE_TIMEOUT` seconds."""
        if self.closed:
            return
        for remote, owed in zip(self.remotes, self.pending, strict=True):
            try:
                for _ in range(owed):
                    if remote.poll(CLOSE_TIMEOUT):
                        remote.recv()
                remote.send(("close", None))
            except (OSError, EOFError, ValueError):  # a worker gone, or a reply cut off mid-read
                pass
        for proc in self.processes:
            proc.join(CLOSE_TIMEOUT)
            if proc.is_alive():
                proc.terminate()
                proc.join()
        self.closed = True

    def _by_worker(self, indices: VecEnvIndices) -> list[tuple[int, list[int]]]:
        """Each worker (its index) with the local indices of the wanted envs it holds."""
        wanted = set(self._get_indices(indices))
        out = []
        for w, sl in enumerate(self.slices):
            local = [i - sl.start for i in range(sl.start, sl.stop) if i in wanted]
            if local:
                out.append((w, local))
        return out

    def _call(
        self, name: str, args: Sequence[Any], kwargs: dict[str, Any], indices: VecEnvIndices
    ) -> list[Any]:
        targets = self._by_worker(indices)
        for i, local in targets:
            self._ask(i, ("call", (name, args, kwargs, local)))
        return [x for i, _ in targets for x in self._answer(i)]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return self._call("get_attr", (attr_name,), {}, indices)

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        targets = self._by_worker(indices)
        for i, local in targets:
            self._ask(i, ("set_attr", (attr_name, value, local)))
        for i, _ in targets:
            self._answer(i)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:  # fmt: skip
        return self._call("env_method", (method_name, *method_args), method_kwargs, indices)

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return self._call("env_is_wrapped", (wrapper_class,), {}, indices)
