"""What every tpil environment shares: a first-person camera that the agent's actions move, a rig of
third-person cameras rendered on request, a privileged ``state()``, and the paper's continuous reward.

A new environment subclasses :class:`MultiViewEnv`, implements ``reset``, ``step``, :meth:`render_fpv` and
:meth:`state`, and is listed in :data:`tpil.envs.ENVS` with its oracle expert.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Callable
from typing import Any, ClassVar, Generic, TypeVar

import gymnasium as gym
import numpy as np

from tpil.envs.cameras import TPVRig, TPVRigViews
from tpil.envs.sim import Sim

ActT = TypeVar("ActT")


def cached_file(name: str, write: Callable[[str], None]) -> str:
    """A file in the temp folder that ``write(path)`` creates once per user (atomically: a concurrent
    worker never reads half of it); later calls reuse it."""
    path = os.path.join(tempfile.gettempdir(), name)
    if not os.path.exists(path):
        root, ext = os.path.splitext(path)
        tmp = f"{root}.{os.getpid()}.tmp{ext}"
        write(tmp)
        os.replace(tmp, path)
    return path


class MultiViewEnv(TPVRigViews, gym.Env[np.ndarray, ActT], Generic[ActT]):
    """Base of the tpil environments.

    Subclasses set :attr:`tpv_rig` (``"fixed"``: the same cameras for every trajectory, or
    ``"per-trajectory"``: drawn anew at every reset), :attr:`demo_after_success` (frames a
    demonstration keeps after the expert's first success; None: the whole episode) and :attr:`rigs` (the
    names of its rigs, selected with ``rig=``).

    The continuous reward (the paper's Table III second column) is the share of the agent's starting
    distance to the goal that it has closed at its best so far, in percent: :meth:`_start_progress` at
    reset, :meth:`_progress` after every step.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    tpv_rig: str = "fixed"  # a class default that an instance may change (Panda's random rig)
    demo_after_success: ClassVar[int | None] = None
    rigs: ClassVar[tuple[str, ...]] = ()  # named rigs (the ``rig=`` argument), if the env has any
    rig: TPVRig
    sim: Sim

    def _init_common(
        self,
        image_size: int,
        max_steps: int,
        terminate_on_success: bool,
        render_mode: str | None,
        render_size: int,
    ) -> None:
        """The constructor checks and fields every env has."""
        if image_size < 16:
            raise ValueError(f"image_size must be at least 16, got {image_size}")
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.image_size = int(image_size)
        self.max_steps = int(max_steps)
        self.terminate_on_success = bool(terminate_on_success)
        self.render_mode = render_mode
        self.render_size = int(render_size)
        self._steps = 0
        self._d0 = 1.0
        self._best_d = 1.0

    def _start_progress(self, distance: float) -> None:
        self._d0 = self._best_d = float(distance)

    def _progress(self, distance: float) -> float:
        """Record ``distance`` to the goal; the continuous reward so far, in [0, 100]."""
        self._best_d = min(self._best_d, float(distance))
        closed = max(0.0, (self._d0 - self._best_d) / self._d0) if self._d0 > 0 else 0.0
        return 100.0 * min(1.0, closed)

    def render_fpv(self, size: int | None = None) -> np.ndarray:
        """The first-person camera's image, (S, S, 3) uint8."""
        raise NotImplementedError

    def state(self) -> Any:
        """The privileged state of this step (what the oracle expert sees and the dataset records)."""
        raise NotImplementedError

    def close(self) -> None:
        self.sim.close()
