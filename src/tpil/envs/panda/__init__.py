"""``tpil/PandaPick-v0``: robot (arm and control), scene (desk, tray, object), env (task), expert (oracle)."""

from tpil.envs.panda.env import FPV_CAMERA, PandaPickEnv, PandaState, privileged_vector
from tpil.envs.panda.expert import PandaPickExpert
from tpil.envs.panda.rigs import RIGS, RandomRig, default_tpv_rig, sees_tray, unseen_tpv_rig
from tpil.envs.panda.robot import LIFT_SUCCESS, TRAY_CENTER, PandaRobot
from tpil.envs.panda.scene import PandaScene

__all__ = [
    "FPV_CAMERA",
    "LIFT_SUCCESS",
    "TRAY_CENTER",
    "PandaPickEnv",
    "PandaPickExpert",
    "PandaRobot",
    "PandaScene",
    "PandaState",
    "RIGS",
    "RandomRig",
    "default_tpv_rig",
    "privileged_vector",
    "sees_tray",
    "unseen_tpv_rig",
]
