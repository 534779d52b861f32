"""``tpil/BlockWorldReach-v0``: env (voxel world, task, cameras) and expert (path planner)."""

from tpil.envs.blockworld.env import ACTIONS, ARENA, BlockState, BlockWorldReachEnv
from tpil.envs.blockworld.expert import BlockWorldExpert

__all__ = ["ACTIONS", "ARENA", "BlockState", "BlockWorldExpert", "BlockWorldReachEnv"]
