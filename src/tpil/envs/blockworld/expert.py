"""The block world's oracle expert: plans a path around trees to the pillar and steers along it."""

from __future__ import annotations

import heapq
import math

import numpy as np

from tpil.envs.blockworld.env import ACTIONS, ARENA, TURN, BlockWorldReachEnv


class BlockWorldExpert:
    """Privileged oracle: A* over free cells to a cell next to the pillar, then turn-and-walk along the path
    (turn while the heading is off by more than ``TURN``/2 degrees, else forward)."""

    def __init__(self, env: BlockWorldReachEnv) -> None:
        self.env = env
        self.reset()

    def reset(self) -> None:
        self.path: list[tuple[float, float]] = []

    def _plan(self) -> list[tuple[float, float]]:
        env = self.env
        start = (int(env.pos[0]), int(env.pos[1]))
        pi, pj = (int(v) for v in env.pillar)
        goals = {(pi + di, pj + dj) for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1))}
        goals = {g for g in goals if 0 <= g[0] < ARENA and 0 <= g[1] < ARENA and g not in env.blocked}
        frontier: list[tuple[float, tuple[int, int]]] = [(0.0, start)]
        came: dict[tuple[int, int], tuple[int, int] | None] = {start: None}
        cost = {start: 0.0}
        end = None
        while frontier:
            _, cur = heapq.heappop(frontier)
            if cur in goals:
                end = cur
                break
            for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1), (1, 1), (1, -1), (-1, 1), (-1, -1)):
                nxt = (cur[0] + di, cur[1] + dj)
                if not (0 <= nxt[0] < ARENA and 0 <= nxt[1] < ARENA) or nxt in env.blocked:
                    continue
                if (
                    di
                    and dj
                    and ((cur[0] + di, cur[1]) in env.blocked or (cur[0], cur[1] + dj) in env.blocked)
                ):
                    continue  # no corner cutting
                c = cost[cur] + math.hypot(di, dj)
                if c < cost.get(nxt, math.inf):
                    cost[nxt], came[nxt] = c, cur
                    h = min(math.hypot(nxt[0] - g[0], nxt[1] - g[1]) for g in goals)
                    heapq.heappush(frontier, (c + h, nxt))
        if end is None:
            return []
        cells = []
        node: tuple[int, int] | None = end
        while node is not None:
            cells.append(node)
            node = came[node]
        return [(i + 0.5, j + 0.5) for i, j in reversed(cells[:-1])] or [(end[0] + 0.5, end[1] + 0.5)]

    def act(self) -> int:
        env = self.env
        if env.state().is_success:
            target = env.pillar + 0.5
            return self._steer(np.asarray(target, dtype=np.float64), allow_move=False)
        if not self.path:
            self.path = self._plan()
        while self.path and np.linalg.norm(np.asarray(self.path[0]) - env.pos) < 0.3:
            self.path.pop(0)
        target = np.asarray(self.path[0]) if self.path else env.pillar + 0.5
        return self._steer(np.asarray(target, dtype=np.float64), allow_move=True)

    def _steer(self, target: np.ndarray, allow_move: bool) -> int:
        env = self.env
        d = target - env.pos
        want = math.degrees(math.atan2(d[1], d[0]))
        err = (want - env.yaw + 180.0) % 360.0 - 180.0
        if abs(err) > TURN / 2 + 1e-6:
            return ACTIONS.index("turn_left" if err > 0 else "turn_right")
        if not allow_move:
            return ACTIONS.index("turn_left") if err > 0 else ACTIONS.index("turn_right")
        return ACTIONS.index("forward")
