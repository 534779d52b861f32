"""Representation training: the dual AE with the paper's losses, and the TCN baselines.

Defaults for what the paper leaves open are in :class:`TrainConfig`, each with its reason; the resolved
config is saved as ``config.json`` in the run directory.
"""

from tpil.train.config import PERMUTE_MODES, TrainConfig, uses_h_groups
from tpil.train.objectives import OBJECTIVES, dual_ae_objective, tcn_multi_objective, tcn_single_objective
from tpil.train.trainer import TrainingDiverged, prepare_run, train

__all__ = [
    "OBJECTIVES",
    "PERMUTE_MODES",
    "TrainConfig",
    "TrainingDiverged",
    "dual_ae_objective",
    "prepare_run",
    "tcn_multi_objective",
    "tcn_single_objective",
    "train",
    "uses_h_groups",
]
