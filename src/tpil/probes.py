"""Look inside a representation: what its codes carry, and whether its halves can be swapped.

- Linear probes (scikit-learn), cross-validated by trajectory: from ``v`` to the camera index and from ``h``
  to the time, which a disentangled model makes easy, and the reverse (``h`` to the camera, ``v`` to the
  time), which it makes hard. Camera accuracy is given with its chance level, time as R^2 of the
  normalised timestep t / (T - 1).
- The camera's share of the variance of ``h``: the variance between the (unit) state codes of one instant
  seen by the different cameras, over the codes' total variance. The camera probe saturates (a linear
  classifier separates a few fixed poses on whatever pose information is left in ``h``); the share says
  how much is left (0: every camera gives one code per instant).
- Permutation reconstruction (dual AE with a viewpoint code): decode the state code of one TPV with the
  viewpoint code of another view at the same timestep, and of the same view at another timestep; a model
  whose ``h`` and ``v`` really split state from viewpoint reconstructs both as well as its own images.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from torch import nn

from tpil.data.samplers import FrameStore
from tpil.models import model_device, to_images


def _folds(groups: np.ndarray) -> dict[str, Any]:
    """Cross-validation by trajectory (``cv`` and ``groups`` for sklearn); with one trajectory, shuffled
    3-fold over its frames (no groups to pass then)."""
    from sklearn.model_selection import GroupKFold, KFold

    n = len(np.unique(groups))
    if n >= 2:
        return {"cv": GroupKFold(n_splits=min(3, n)), "groups": groups}
    return {"cv": KFold(n_splits=3, shuffle=True, random_state=0)}


def camera_accuracy(codes: np.ndarray, camera: np.ndarray, groups: np.ndarray) -> float:
    """Cross-validated accuracy of a linear classifier from ``codes`` (N, D) to the camera index (N,)."""
    from sklearn.linear_model import LogisticRegression
    from sklearn.model_selection import cross_val_score
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    if codes.shape[1] == 0:
        return float("nan")
    clf = make_pipeline(StandardScaler(), LogisticRegression(max_iter=2000))
    return float(np.mean(cross_val_score(clf, codes, camera, **_folds(groups))))


def time_r2(codes: np.ndarray, time: np.ndarray, groups: np.ndarray) -> float:
    """Cross-validated R^2 of a ridge regression from ``codes`` (N, D) to the normalised time (N,)."""
    from sklearn.linear_model import Ridge
    from sklearn.model_selection import cross_val_predict
    from sklearn.pipeline import make_pipeline
    from sklearn.preprocessing import StandardScaler

    if codes.shape[1] == 0:
        return float("nan")
    pred = cross_val_predict(make_pipeline(StandardScaler(), Ridge(1.0)), codes, time, **_folds(groups))
    return float(1.0 - np.sum((time - pred) ** 2) / max(np.sum((time - time.mean()) ** 2), 1e-12))


def camera_share(codes: np.ndarray, time: np.ndarray, groups: np.ndarray) -> float:
    """The share of the variance of the unit ``codes`` (N, D) that lies between the cameras of one
    instant (the same ``groups`` trajectory and ``time``): sum of squared distances to the instant's mean
    code, over the sum of squared distances to the mean of all codes."""
    if codes.shape[1] == 0:
        return float("nan")
    u = codes / np.maximum(np.linalg.norm(codes, axis=1, keepdims=True), 1e-12)
    _, instant = np.unique(np.stack([groups, time]), axis=1, return_inverse=True)
    instant = instant.reshape(-1)
    means = np.zeros((int(instant.max()) + 1, u.shape[1]))
    np.add.at(means, instant, u)
    means /= np.bincount(instant)[:, None]
    within = float(((u - means[instant]) ** 2).sum())
    return within / max(float(((u - u.mean(axis=0)) ** 2).sum()), 1e-12)


def probe_codes(h: np.ndarray, v: np.ndarray, camera: np.ndarray, time: np.ndarray, groups: np.ndarray
                ) -> dict[str, float]:  # fmt: skip
    """The four probes on TPV codes ``h`` (N, Dh) and ``v`` (N, Dv), with labels camera, time, trajectory."""
    return {
        "v_to_camera_accuracy": camera_accuracy(v, camera, groups),
        "h_to_camera_accuracy": camera_accuracy(h, camera, groups),
        "h_camera_share": camera_share(h, time, groups),
        "camera_chance": float(1.0 / len(np.unique(camera))),
        "h_to_time_r2": time_r2(h, time, groups),
        "v_to_time_r2": time_r2(v, time, groups),
    }


@torch.no_grad()
def _codes(model: nn.Module, frames: np.ndarray, view: str) -> tuple[torch.Tensor, torch.Tensor]:
    h, v = model.encode(to_images(frames, device=model_device(model)), view)  # type: ignore[operator]
    return h.float(), v.float()


@torch.no_grad()
def probe_model(model: nn.Module, store: FrameStore, max_frames: int = 64) -> dict[str, Any]:
    """Probes and permutation-reconstruction errors of ``model`` on every trajectory and TPV of ``store``
    (at most ``max_frames`` evenly spaced timesteps per trajectory)."""
    was = model.training
    model.eval()
    hs, vs, cams, times, groups = [], [], [], [], []
    swap_v, swap_t, own = [], [], []
    decodes = hasattr(model, "decode") and getattr(model, "v_dim", 0) > 0
    dev = model_device(model)
    for i, tpv in enumerate(store.tpv):
        n_views, length = tpv.shape[:2]
        steps = np.unique(np.linspace(0, length - 1, min(max_frames, length)).round().astype(int))
        per_view = [_codes(model, tpv[c, steps], "tpv") for c in range(n_views)]
        for c, (h, v) in enumerate(per_view):
            hs.append(h.cpu().numpy())
            vs.append(v.cpu().numpy())
            cams.append(np.full(len(steps), c))
            times.append(steps / max(length - 1, 1))
            groups.append(np.full(len(steps), i))
        if decodes:
            for c in range(n_views):
                h, v = per_view[c]
                other = (c + 1) % n_views
                x = to_images(tpv[c, steps], device=dev)
                own.append(float(((model.decode(h, v, "tpv") - x) ** 2).mean()))  # type: ignore[operator]
                # the state of view c with the viewpoint of another view at the same timesteps -> that view
                x_other = to_images(tpv[other, steps], device=dev)
                r = model.decode(h, per_view[other][1], "tpv")  # type: ignore[operator]
                swap_v.append(float(((r - x_other) ** 2).mean()))
                # the viewpoint code of other timesteps of the same view -> the same images
                shift = torch.roll(torch.arange(len(steps), device=dev), len(steps) // 2)
                r = model.decode(h, v[shift], "tpv")  # type: ignore[operator]
                swap_t.append(float(((r - x) ** 2).mean()))
    model.train(was)
    out: dict[str, Any] = probe_codes(np.concatenate(hs), np.concatenate(vs), np.concatenate(cams),
                                      np.concatenate(times), np.concatenate(groups))  # fmt: skip
    if decodes:
        out |= {"recon_mse": float(np.mean(own)), "view_swap_mse": float(np.mean(swap_v)),
                "time_swap_mse": float(np.mean(swap_t))}  # fmt: skip
    return out
