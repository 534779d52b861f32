"""Alignment metrics between two synchronized sequences of embeddings (paper section V-C)."""

from __future__ import annotations

import numpy as np
from scipy.stats import kendalltau


def _distances(h_query: np.ndarray, h_ref: np.ndarray, metric: str) -> np.ndarray:
    q = np.asarray(h_query, dtype=np.float64)
    r = np.asarray(h_ref, dtype=np.float64)
    if metric == "cosine":
        q = q / np.maximum(np.linalg.norm(q, axis=1, keepdims=True), 1e-12)
        r = r / np.maximum(np.linalg.norm(r, axis=1, keepdims=True), 1e-12)
        return 1.0 - q @ r.T
    if metric != "euclidean":
        raise ValueError(f"metric must be 'euclidean' or 'cosine', got {metric!r}")
    return ((q[:, None, :] - r[None, :, :]) ** 2).sum(-1)  # squared: same nearest neighbour


def nearest(h_query: np.ndarray, h_ref: np.ndarray, metric: str = "euclidean") -> np.ndarray:
    """For each query row, the index of its nearest reference row (ties: the lowest index). (L,) int."""
    return np.argmin(_distances(h_query, h_ref, metric), axis=1)


def alignment_error(h_query: np.ndarray, h_ref: np.ndarray, metric: str = "euclidean") -> float:
    """``E_i |i - nn(i)| / L``: h_query (L, D) (the FPV frames), h_ref (L, D) (one TPV of the same
    trajectory), nearest neighbour in ``metric`` (Euclidean by default, as in the paper)."""
    L = len(h_query)
    j = nearest(h_query, h_ref, metric)
    return float(np.mean(np.abs(np.arange(L) - j)) / L)


def cycle_error(h_query: np.ndarray, h_ref: np.ndarray, metric: str = "euclidean") -> float:
    """Share of frames i whose round trip i -> nn in ref -> nn back in query does not return to i."""
    j = nearest(h_query, h_ref, metric)
    back = nearest(np.asarray(h_ref)[j], h_query, metric)
    return float(np.mean(back != np.arange(len(h_query))))


def kendall_tau(h_query: np.ndarray, h_ref: np.ndarray, metric: str = "euclidean") -> float:
    """Kendall's tau between the frame order and the order of the nearest neighbours (1: same order)."""
    j = nearest(h_query, h_ref, metric)
    if np.all(j == j[0]):
        return 0.0
    tau = kendalltau(np.arange(len(j)), j).statistic
    return float(0.0 if np.isnan(tau) else tau)
