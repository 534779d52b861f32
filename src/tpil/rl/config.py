"""The config of ``tpil imitate`` and the vocabulary it shares with ``tpil reward-check``'s
(:mod:`tpil.rl.check_config`). Light on imports: the
CLI builds its flags from these dataclasses without loading PyTorch or Stable-Baselines3."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import ClassVar

from tpil.errors import TpilError
from tpil.models.registry import resolve_device
from tpil.rl.presets import DEFAULT_GAMMA, ENV_GAMMA, ENV_OBS, PRESETS, env_gamma, env_obs, preset_help
from tpil.rl.registry import (
    EPISODIC,
    LEARNED_REWARDS,
    ORDERED_RULES,
    ORDERED_WINDOW,
    REWARDS,
    THRESHOLDED,
    check_gate_fields,
    check_quantile,
    resolve_reward_options,
    reward_help,
)

VEC_ENVS = ("subproc", "grouped", "dummy")


OBSERVATIONS = ("h", "h+proprio", "state")
SELECTIONS = ("best", "last", "learned-return")
ALGOS = ("ppo", "sac")  # tpil.rl.algos
__all__ = ["DEFAULT_GAMMA", "ENV_GAMMA", "ENV_OBS", "PRESETS", "ImitateConfig", "env_gamma", "env_obs",
           "preset_help"]  # fmt: skip


def check_demo_view(view: object) -> str:
    """``--demo-view``: a camera index (as text) or ``all``."""
    text = str(view).strip()
    if text != "all" and not (text.isdigit()):
        raise TpilError(f"--demo-view must be a camera index (0, 1, ...) or all, got {view!r}")
    return text if text == "all" else str(int(text))


def check_gamma(gamma: float | None) -> None:
    if gamma is not None and not (math.isfinite(gamma) and 0 < gamma <= 1):
        raise TpilError(f"--gamma is out of range: {gamma} (a discount in (0, 1])")


MAX_FRAME_STACK = 16  # --frame-stack: the most observations side by side
# the settings only one learner reads: refused with the other (--algo)
LEARNER_ONLY = {
    "ppo": ("n_steps", "n_epochs", "ent_coef"),
    "sac": ("learning_starts", "gradient_steps", "td_steps"),
}


@dataclass(frozen=True)
class ImitateConfig:
    """:param run: trained representation run directory.
    :param demo: ``tpv`` (third-person imitation) or ``fpv`` (first-person imitation).
    :param steps: PPO environment steps (the paper: 1e5 on Panda).
    :param out: output directory (default ``<run>/imitate-<demo>``).
    :param demo_traj: test-split trajectory used as the demonstration (default: the first).
    :param demo_view: TPV view of the demonstration (``tpv``): a camera index, or ``all`` to average the
        codes of every camera per timestep.
    :param data: dataset to take the demonstration from (default: the run's; it must be of the run's
        env): for example the same trajectories filmed by cameras the representation never saw
        (``tpil collect panda --rig unseen``).
    :param preset: ``default`` (the best recipe measured: the ordered reward, a 64-64 policy) or ``paper``
        (the paper's thresholded time-indexed reward and an MLP as wide as its input); ``--reward`` and
        ``--policy-width`` override it.
    :param reward: ``paper`` (the paper's thresholded cosine), ``cosine``, ``progress``, ``ordered``,
        ``orca``, ``ot``, ``temporal-ot``, ``goal`` (see :mod:`tpil.rl.rewards`) or ``env`` (the env's
        privileged dense reward: the ceiling, not imitation);
        default: the preset's.
    :param obs: the policy's observation: ``h`` (the frozen FPV state code, the paper's), ``h+proprio``
        (plus the agent's own body state: Panda's hand position and gripper width, the block world's
        position and heading) or ``state`` (the privileged object and hand state, no images; only with
        ``--reward env``: the learnability ceiling of the task itself); default: the env's, ``h``, and
        ``h+proprio`` on the block world, where one first-person frame does not say where the player is,
        and on Meta-World (the hand's position and the gripper's opening).
    :param xi_r: threshold of the ``paper`` reward and gate of ``progress`` and ``ordered``; default:
        calibrated, see :func:`calibrate_xi`.
    :param xi_quantile: the calibration's quantile (0.2: an expert run is rewarded on ~80% of its steps), or
        ``auto``: start at 0.2 and, when an evaluation's learned return passes the exploit bound (see
        ``--stop-on-exploit``), start again at the next stricter gate of 0.5 and 0.8 (the last runs its
        whole budget). Every attempt is recorded in ``imitate.json``; no oracle is used.
    :param stop_on_exploit: stop at the first evaluation whose learned return passes the exploit bound (what
        doing the task earns, the better of the reward check's expert and the demonstration's own frames,
        plus 0.3 of the expert-to-random gap: the agent beats the demonstrator at looking like the
        demonstration), keep what was evaluated, and say so.
    :param stop_on_plateau: K > 0: stop once K evaluations in a row have not raised the learned return by
        more than 2% of the reward check's expert-to-random gap; 0 (default, and in ``--preset paper``):
        never. Off by default because on the ordered sweep no K saved more than 0.4 of one run of ten
        without stopping a run that later succeeded (BENCHMARKS.md): learning takes off at 40-60k steps.
    :param window: the ``ordered`` reward's window: how many demonstration frames past its pointer one step
        may reach (1 to the demonstration's length; 3 lets the agent go up to 3x the demonstrator's speed).
    :param gate: the ``ordered`` reward's gate: ``global`` (``xi_r`` for every frame) or ``per-frame`` (frame
        ``j``'s own: the ``--xi-quantile`` of the held-out experts' best cosines to it).
    :param advance: the ``ordered`` reward's rule for a gated step: ``nearest`` (the pointer moves to the
        window's frame of the best cosine) or ``furthest`` (to the window's furthest frame that passes the
        gate); default: the preset's.
    :param off_gate: the ``ordered`` reward's pay for a frame that passes no gate: ``penalty`` (-1) or
        ``hold`` (the pointer's own value); default: the preset's.
    :param tau: the ``orca`` reward's temperature: ``p = exp(-(1 - cos) / tau)`` (default 1, ORCA's).
    :param pace: the ``ot`` and ``temporal-ot`` rewards' pace for an episode longer than the demonstration:
        ``stretch`` (the demonstration spread over the episode's length; the default) or ``hold`` (at its
        own pace, its last frame held to the episode's end).
    :param policy_width: hidden units of the policy's two layers; 0 = the input's width (the paper's MLP);
        default: the preset's.
    :param frame_stack: K > 1: the policy sees its last K observations side by side (SB3's
        ``VecFrameStack``; zeros before an episode's first frame), a memory for tasks whose target leaves
        the first-person frame (the block world's pillar); 1 (the paper's): the current one. Default: the
        env's on ``h`` and ``h+proprio`` (4 on Meta-World, the ladder's setting; 1 on tpil's own envs), 1 on
        ``state``.
    :param normalize: SB3 ``VecNormalize`` of observations and rewards (running mean and variance).
    :param log_std_init: initial log standard deviation of the Gaussian policy (continuous actions).
        Default: the env's (0 on Meta-World, the ladder's setting; -1 on tpil's own envs).
    :param terminate_on_success: end an episode when the task is solved (privileged, the same for every
        row). A learned reward then pays the terminal step as if the agent stayed there until the episode's
        end (see EmbeddingReward's absorbing), so finishing early is never worth less than lingering.
    :param n_envs: parallel environments. :param vec: ``subproc`` (a process for each env, SB3's
        ``SubprocVecEnv``), ``grouped`` (a process for each core, several envs each, their frames encoded
        there in one batch) or ``dummy`` (all in this process).
    :param encode: where the training env's frames are encoded: ``workers`` (a ``grouped`` worker encodes
        its envs' frames as one batch, a ``subproc`` one its own frame, and sends codes), ``main`` (the main
        process encodes every step's frames in one batch) or ``auto`` (see
        :func:`tpil.rl.envs.encode_in_workers`: workers on the CPU with ``grouped``, or with ``subproc`` and
        a core for each worker; main otherwise).
    :param eval_every: env steps between evaluations of true success (keeps the best model).
    :param eval_episodes: episodes per such evaluation. :param final_episodes: episodes of the final one.
    :param select: which policy is kept: ``best`` (the best evaluation by true success, the paper's
        protocol: an oracle a user of a real demonstration lacks), ``last`` (the final one) or
        ``learned-return`` (the best evaluation by the learned reward's return: no oracle). All three
        are evaluated at the end and reported.
    :param check_episodes: episodes per behaviour of the reward check run before PPO (expert, noisy and
        random rollouts scored by the reward); 0 skips it.
    :param algo: the learner: ``ppo`` (the paper's, and Meta-World's with ``--action-repeat 3``) or
        ``sac`` (off-policy, from a replay buffer of every transition; docs/imitation.md "Learners").
    :param learning_starts: SAC: random-action steps before its first update.
    :param gradient_steps: SAC: gradient steps per vec-env step (default: half of ``n_envs``, one update
        per two transitions).
    :param td_steps: SAC: the critic's target sums this many rewards before it bootstraps (SB3's n-step
        returns; DrQ-v2 uses 3 on Meta-World): credit travels that many steps per update.
    :param seed: PPO, env and evaluation seed. :param threads: torch threads in the main process.
    :param n_steps: PPO rollout steps per env. :param batch_size: PPO's minibatch, SAC's batch.
    :param n_epochs: PPO epochs per rollout. :param learning_rate: Adam learning rate.
    :param gamma: discount (default: the env's, see :data:`ENV_GAMMA`). :param ent_coef: entropy bonus.
    :param episode_length: PPO episode length (default: the env's own; past the demonstration's end the
        time-indexed rewards compare with its last frame).
    :param action_repeat: K > 1: each policy action drives K steps of an adapted env (Meta-World), one
        rendered frame and one encoding per K (the env's rewards summed); episodes count the policy's
        steps. A learned reward compares each frame with the demonstration's every K-th frame (and its
        last), the held-out experts that calibrate its gate and the reward check likewise. Default: the
        env's (3 on Meta-World, the ladder's setting; 1 elsewhere).
    :param auto_grasp: Panda only: the gripper closes by itself within 2 cm of the object (see
        ``PandaPickEnv``); the task-design lever that makes 1e5 PPO steps enough.
    :param device: where the frozen encoders run: auto (CUDA when torch sees a GPU), cpu or cuda (PPO's
        small MLP stays on the CPU).
    :param overwrite: replace an output written by tpil (never an input).
    :param quiet: no progress bar.
    """

    HELP_GROUPS: ClassVar[dict[str, tuple[str, ...]]] = {
        "demonstration": ("demo", "demo_traj", "demo_view", "data"),
        "reward (--preset sets the reward and the policy's width)": (
            "preset", "reward", "xi_r", "xi_quantile", "window", "gate", "advance", "off_gate", "tau",
            "pace",
        ),
        "policy and observation": ("obs", "frame_stack", "policy_width", "normalize", "log_std_init"),
        "environment": ("terminate_on_success", "auto_grasp", "action_repeat", "episode_length", "n_envs",
                        "vec", "encode"),
        "learner": ("algo", "steps", "n_steps", "batch_size", "n_epochs", "learning_rate", "gamma",
                    "ent_coef", "learning_starts", "gradient_steps", "td_steps", "seed"),
        "evaluation and stopping": ("eval_every", "eval_episodes", "final_episodes", "select",
                                    "check_episodes", "stop_on_exploit", "stop_on_plateau"),
        "run": ("out", "device", "threads", "overwrite", "quiet"),
    }  # fmt: skip

    run: str
    demo: str = "tpv"
    steps: int = 100_000
    out: str | None = None
    demo_traj: str | None = None
    demo_view: str = "0"
    data: str | None = None
    preset: str = field(default="default", metadata={"help": preset_help()})
    reward: str | None = field(default=None, metadata={"help": reward_help("the preset's")})
    obs: str | None = None
    xi_r: float | None = None
    xi_quantile: float | str = 0.2
    stop_on_exploit: bool = False
    stop_on_plateau: int = 0
    window: int = ORDERED_WINDOW
    gate: str = "global"
    advance: str | None = None
    off_gate: str | None = None
    tau: float | None = None
    pace: str | None = None
    policy_width: int | None = None
    frame_stack: int | None = None
    normalize: bool = True
    log_std_init: float | None = None
    terminate_on_success: bool = True
    n_envs: int = 8
    vec: str = "grouped"
    encode: str = "auto"
    eval_every: int = 10_000
    eval_episodes: int = 20
    final_episodes: int = 100
    select: str = "best"
    check_episodes: int = 6
    algo: str = "ppo"
    learning_starts: int = 2000
    gradient_steps: int | None = None
    td_steps: int = 1
    seed: int = 0
    threads: int = 1
    n_steps: int = 256
    batch_size: int = 256
    n_epochs: int = 10
    learning_rate: float = 3e-4
    gamma: float | None = None
    ent_coef: float = 0.0
    auto_grasp: bool = True
    action_repeat: int | None = None
    device: str = "auto"
    episode_length: int | None = None
    overwrite: bool = False
    quiet: bool = False

    def __post_init__(self) -> None:
        """Every field's range, checked before anything is read or written."""
        resolve_device(self.device)  # an unknown device, or cuda without a GPU, is refused here
        if self.preset not in PRESETS:
            raise TpilError(f"--preset must be one of {', '.join(PRESETS)}, got {self.preset!r}")
        for name, value in PRESETS[self.preset].items():  # frozen: the resolved value is the recorded one
            if name not in ORDERED_RULES and getattr(self, name) is None:  # the rules: with the reward's
                object.__setattr__(self, name, value)
        object.__setattr__(self, "demo_view", check_demo_view(self.demo_view))
        if self.select not in SELECTIONS:
            raise TpilError(f"--select must be one of {', '.join(SELECTIONS)}, got {self.select!r}")
        if self.check_episodes < 0 or self.check_episodes == 1:
            raise TpilError(f"--check-episodes must be 0 (no check) or at least 2, got {self.check_episodes}")
        for name in ("steps", "n_envs", "eval_every", "eval_episodes", "final_episodes", "n_steps",
                     "batch_size", "n_epochs"):  # fmt: skip
            if getattr(self, name) < 1:
                raise TpilError(f"--{name.replace('_', '-')} must be at least 1, got {getattr(self, name)}")
        if self.algo not in ALGOS:
            raise TpilError(f"--algo must be one of {', '.join(ALGOS)}, got {self.algo!r}")
        if self.action_repeat is not None and self.action_repeat < 1:
            raise TpilError(f"--action-repeat must be at least 1, got {self.action_repeat}")
        if self.td_steps < 1:
            raise TpilError(f"--td-steps must be at least 1, got {self.td_steps}")
        if self.gradient_steps is not None and self.gradient_steps < 1:
            raise TpilError(f"--gradient-steps must be at least 1, got {self.gradient_steps}")
        for name in ("seed", "threads", "learning_starts"):
            if getattr(self, name) < 0:
                raise TpilError(f"--{name.replace('_', '-')} must be 0 or more, got {getattr(self, name)}")
        self._check_reward_and_gate()
        if self.demo not in ("tpv", "fpv"):
            raise TpilError(f"--demo must be tpv or fpv, got {self.demo!r}")
        if self.reward not in REWARDS:
            raise TpilError(f"--reward must be one of {', '.join(REWARDS)}, got {self.reward!r}")
        resolve_reward_options(self, (self.reward,), PRESETS[self.preset])
        self._check_no_effect()
        if self.obs is not None and self.obs not in OBSERVATIONS:
            raise TpilError(f"--obs must be one of {', '.join(OBSERVATIONS)}, got {self.obs!r}")
        if self.obs == "state" and self.reward != "env":
            raise TpilError("--obs state has no images to score: use it with --reward env (the ceiling)")
        if self.frame_stack is not None and not 1 <= self.frame_stack <= MAX_FRAME_STACK:
            raise TpilError(f"--frame-stack must be in [1, {MAX_FRAME_STACK}] (observations the policy "
                            f"sees), got {self.frame_stack}")  # fmt: skip
        if self.policy_width is None or self.policy_width < 0:
            raise TpilError(f"--policy-width must be 0 (the input's width) or more, got {self.policy_width}")
        if self.log_std_init is not None and not math.isfinite(self.log_std_init):
            raise TpilError(f"--log-std-init must be a number, got {self.log_std_init}")
        if self.vec not in VEC_ENVS:
            raise TpilError(f"--vec must be one of {', '.join(VEC_ENVS)}, got {self.vec!r}")
        if self.encode not in ("auto", "workers", "main"):
            raise TpilError(f"--encode must be auto, workers or main, got {self.encode!r}")
        if not (math.isfinite(self.learning_rate) and 0 < self.learning_rate <= 10):
            raise TpilError(f"--learning-rate is out of range: {self.learning_rate}")
        check_gamma(self.gamma)
        if self.episode_length is not None and self.episode_length < 1:
            raise TpilError(f"--episode-length must be at least 1, got {self.episode_length}")
        if self.stop_on_plateau < 0:
            raise TpilError(f"--stop-on-plateau must be 0 (never) or a number of evaluations, got "
                            f"{self.stop_on_plateau}")  # fmt: skip
        if not (math.isfinite(self.ent_coef) and self.ent_coef >= 0):
            raise TpilError(f"--ent-coef must be a number >= 0, got {self.ent_coef}")

    def _check_no_effect(self) -> None:
        """A setting given where it changes nothing is refused: a learner's own with the other learner
        (:data:`LEARNER_ONLY`), ``--xi-r`` where no gate reads it (a reward without a gate, or
        ``--gate per-frame``, whose gates are each frame's quantile)."""
        defaults = {f.name: f.default for f in fields(self)}
        for algo, names in LEARNER_ONLY.items():
            for name in names:
                if self.algo != algo and getattr(self, name) != defaults[name]:
                    raise TpilError(f"--{name.replace('_', '-')} is a setting of --algo {algo}; --algo "
                                    f"{self.algo} has none: drop it")  # fmt: skip
        if self.demo == "fpv" and self.demo_view != "0":
            raise TpilError("--demo-view picks a third-person camera; --demo fpv has one view: drop it")
        if self.reward is not None and self.reward not in LEARNED_REWARDS and self.stop_on_exploit:
            raise TpilError(f"--stop-on-exploit reads the learned reward's check; --reward {self.reward} has "
                            "none: drop it")  # fmt: skip
        if self.reward not in THRESHOLDED and self.xi_quantile != defaults["xi_quantile"]:
            raise TpilError(f"--xi-quantile calibrates the gate of the {', '.join(THRESHOLDED)} rewards; "
                            f"--reward {self.reward} has none: drop it")  # fmt: skip
        if self.xi_r is None or self.reward is None:
            return
        if self.reward not in THRESHOLDED:
            raise TpilError(f"--xi-r is the gate of the {', '.join(THRESHOLDED)} rewards; --reward "
                            f"{self.reward} has none: drop it")  # fmt: skip
        if self.gate == "per-frame":
            raise TpilError("--xi-r is the one gate of --gate global; --gate per-frame gives each frame "
                            "its own (set by --xi-quantile): drop one of them")  # fmt: skip

    def _check_reward_and_gate(self) -> None:
        """The episodic rewards' learner, the auto gate and the exploit stop: the combinations that mean
        nothing are refused."""
        object.__setattr__(self, "xi_quantile", check_quantile(self.xi_quantile, auto=True))
        if self.xi_quantile == "auto" and self.stop_on_exploit:
            raise TpilError(
                "--xi-quantile auto restarts where --stop-on-exploit would stop: give one of them"
            )
        if self.reward in EPISODIC and self.algo != "ppo":
            raise TpilError(f"--reward {self.reward} is known when the episode ends and is relabelled in "
                            "PPO's rollouts; with --algo sac use progress or ordered")  # fmt: skip
        if self.xi_quantile == "auto" and self.reward not in THRESHOLDED:
            raise TpilError(f"--xi-quantile auto sets a gate; the {self.reward} reward has none (use it with "
                            f"{', '.join(THRESHOLDED)})")  # fmt: skip
        if self.xi_quantile == "auto" and self.xi_r is not None:
            raise TpilError("--xi-quantile auto calibrates the gate itself: drop --xi-r")
        if (self.xi_quantile == "auto" or self.stop_on_exploit) and self.check_episodes == 0:
            raise TpilError("--xi-quantile auto and --stop-on-exploit need the reward check's returns: "
                            "--check-episodes at least 2")  # fmt: skip
        check_gate_fields(self.window, self.gate, self.xi_r)
