"""Batches for the representation losses, drawn from one split of a dataset held in memory.

A step draws

* ``groups`` *contrastive groups*: one trajectory, one TPV view, ``k`` distinct timesteps (as ``k / 2``
  pairs ``t, t + delta`` with ``1 <= delta <= pos_window``, so single-view TCN finds near positives). Each
  timestep gives an FPV frame and the TPV frame of the group's view: FPV anchor / TPV positive (and back),
  and the frames of the group at least ``xi`` steps away are the negatives (``neg_mask``). The TPV frames
  of a group share one view at different timesteps: the batch of the viewpoint permutation ``L_v``.
* ``h_groups`` *view groups*: one trajectory, one timestep, ``h_views`` different TPVs: the batch of the
  state permutation ``L_h``.
* with ``hard``, *hard negatives*: for a group whose trajectory has off-path siblings (the same episode
  seed, the hand off the expert's path: ``tpil collect --off-path``), one sibling's FPV and TPV frames (the
  group's view) at the group's timesteps. Same time, different state: each is a negative of the item at
  its timestep where the two hands (or objects) are at least ``hard_min`` metres apart (``hard_mask``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from tpil.data.dataset import Dataset
from tpil.errors import DatasetError


class LazyFrames:
    """An HDF5 frame array read on demand: ``frames[t_array]``, ``frames[view, t_array]`` and
    ``frames[view_array, t]`` read only those frames (h5py wants sorted unique indices: the reads are
    sorted and the result put back in the order asked)."""

    def __init__(self, data: Any) -> None:
        self.data = data
        self.shape: tuple[int, ...] = tuple(data.shape)

    def __len__(self) -> int:
        return self.shape[0]

    def __getitem__(self, key: Any) -> np.ndarray:
        key = key if isinstance(key, tuple) else (key,)
        arrays = [i for i, k in enumerate(key) if isinstance(k, np.ndarray | list)]
        if not arrays:
            return np.asarray(self.data[key])
        if len(arrays) > 1:
            raise IndexError("one index array per read")
        axis = arrays[0]
        idx = np.asarray(key[axis])
        out_axis = sum(1 for k in key[:axis] if not isinstance(k, int | np.integer))
        lo, hi = int(idx.min()), int(idx.max()) + 1
        read = list(key)
        if hi - lo <= 4 * len(idx):  # one contiguous slice and a numpy take: h5py's point lists are slow
            read[axis] = slice(lo, hi)
            return np.take(np.asarray(self.data[tuple(read)]), idx - lo, axis=out_axis)
        uniq, inverse = np.unique(idx, return_inverse=True)
        read[axis] = uniq.tolist()
        return np.take(np.asarray(self.data[tuple(read)]), inverse.reshape(-1), axis=out_axis)


@dataclass
class FrameStore:
    """The frames of one split: ``fpv[i]``: (T_i, H, W, 3); ``tpv[i]``: (V, T_i, H, W, 3); in memory
    (:meth:`load`) or read from the file as they are sampled (:meth:`stream`: for splits larger than
    memory; the dataset must stay open)."""

    names: list[str]
    fpv: list[Any]
    tpv: list[Any]
    siblings: list[list[int]] | None = None  # per trajectory, the others of its episode (off-path ones)
    positions: list[np.ndarray] | None = None  # per trajectory, (T, P): hand and object positions

    @classmethod
    def stream(cls, ds: Dataset, split: str) -> FrameStore:
        names = list(ds.names) if split == "all" else ds.split_names(split)
        if not names:
            raise DatasetError(f"{ds.path}: the {split!r} split is empty; collect more trajectories")
        return cls(names, [LazyFrames(ds[n].fpv) for n in names], [LazyFrames(ds[n].tpv) for n in names],
                   *_episodes(ds, names))  # fmt: skip

    def nbytes(self) -> int:
        return int(sum(np.prod(f.shape) + np.prod(t.shape) for f, t in zip(self.fpv, self.tpv, strict=True)))

    @classmethod
    def load(cls, ds: Dataset, split: str) -> FrameStore:
        names = list(ds.names) if split == "all" else ds.split_names(split)
        if not names:
            raise DatasetError(f"{ds.path}: the {split!r} split is empty; collect more trajectories")
        fpv = [np.asarray(ds[n].fpv) for n in names]
        tpv = [np.asarray(ds[n].tpv) for n in names]
        return cls(names, fpv, tpv, *_episodes(ds, names))

    @property
    def has_siblings(self) -> bool:
        return self.siblings is not None and any(self.siblings)

    @property
    def num_views(self) -> int:
        return int(min(t.shape[0] for t in self.tpv))

    @property
    def min_length(self) -> int:
        return int(min(f.shape[0] for f in self.fpv))


POSITION_KEYS = ("ee_position", "object_position")


def _episodes(ds: Dataset, names: list[str]) -> tuple[list[list[int]] | None, list[np.ndarray] | None]:
    """The siblings of every trajectory among ``names`` (trajectories recorded from one episode seed: an
    expert one and its off-path ones, by their ``sibling`` attribute) and their hand and object
    positions (None where the trajectories do not record them); (None, None) when no trajectory has a
    sibling."""
    episode = {n: str(ds[n].attrs.get("sibling", n)) for n in names}
    if all(e == n for n, e in episode.items()):
        return None, None
    index = {n: i for i, n in enumerate(names)}
    siblings = [[index[m] for m in names if m != n and episode[m] == episode[n]] for n in names]
    keys = [k for k in POSITION_KEYS if all(k in ds[n].group["state"] for n in names)]
    if not keys:  # an adapted env records its own observation: no positions to tell states apart
        return siblings, None
    positions = [np.concatenate([ds[n].state(k).reshape(ds[n].length, -1) for k in keys], axis=1)
                 for n in names]  # fmt: skip
    return siblings, positions


@dataclass
class Batch:
    """uint8 frames (H, W, 3 last) and their indices.

    fpv, tpv: (G, K, H, W, 3); t: (G, K); view: (G,); traj: (G,); neg_mask: (G, K, K) with
    ``|t_i - t_j| >= xi``; positive: (G, K), the index within its group of each item's near positive (its
    pair partner, ``1..pos_window`` steps away; on trajectories too short for K/2 disjoint pairs the last
    items are paired as drawn);
    h_tpv: (G2, M, H, W, 3) one timestep, M views; h_view: (G2, M).
    hard_fpv, hard_tpv: (G, K, H, W, 3) a sibling's frames at the group's timesteps (the group's view);
    hard_mask: (G, K), True where that frame is a negative of the item (None: no hard negatives).
    rows, h_rows: which groups of the global batch these are (a rank of a distributed run holds a slice;
    None: all of them), of ``groups_total`` and ``h_groups_total``: the objectives draw their permutations
    for the whole global batch and keep their rows, so any number of ranks trains on the same numbers.
    """

    fpv: np.ndarray
    tpv: np.ndarray
    t: np.ndarray
    view: np.ndarray
    traj: np.ndarray
    neg_mask: np.ndarray
    positive: np.ndarray
    h_tpv: np.ndarray
    h_view: np.ndarray
    rows: np.ndarray | None = None
    groups_total: int = 0
    h_rows: np.ndarray | None = None
    h_groups_total: int = 0
    hard_fpv: np.ndarray | None = None
    hard_tpv: np.ndarray | None = None
    hard_mask: np.ndarray | None = None

    def shard(self, rank: int, world: int) -> Batch:
        """This rank's groups (``rank, rank + world, ...``) of the global batch."""
        g, g2 = self.fpv.shape[0], self.h_tpv.shape[0]
        if g % world or g2 % world:
            raise ValueError(f"groups {g} and h_groups {g2} must divide among {world} ranks")
        r, r2 = np.arange(rank, g, world), np.arange(rank, g2, world)
        hard = [None if a is None else a[r] for a in (self.hard_fpv, self.hard_tpv, self.hard_mask)]
        return Batch(self.fpv[r], self.tpv[r], self.t[r], self.view[r], self.traj[r], self.neg_mask[r],
                     self.positive[r], self.h_tpv[r2], self.h_view[r2], r, g, r2, g2, *hard)  # fmt: skip


def shift_image(frames: np.ndarray, dy: int, dx: int) -> np.ndarray:
    """Translate (..., H, W, C) frames by (dy, dx) pixels, repeating the edge pixels into the gap."""
    h, w = frames.shape[-3:-1]
    pad = max(abs(int(dy)), abs(int(dx)))
    if pad == 0:
        return frames
    widths = [(0, 0)] * (frames.ndim - 3) + [(pad, pad), (pad, pad), (0, 0)]
    padded = np.pad(frames, widths, mode="edge")
    y0, x0 = pad - int(dy), pad - int(dx)
    return padded[..., y0 : y0 + h, x0 : x0 + w, :]


def color_image(frames: np.ndarray, brightness: float, contrast: float, saturation: float) -> np.ndarray:
    """(..., H, W, 3) uint8 frames with their brightness scaled, their contrast about the mean grey of
    each frame and their saturation about each pixel's grey, by the given factors (1: unchanged)."""
    x = frames.astype(np.float32)
    grey = x @ np.array([0.299, 0.587, 0.114], dtype=np.float32)  # ITU-R 601 luma
    x = grey[..., None] + saturation * (x - grey[..., None])
    mean = grey.mean(axis=(-2, -1), keepdims=True)[..., None]
    x = mean + contrast * (x - mean)
    return np.clip(np.rint(brightness * x), 0, 255).astype(np.uint8)


def _free_pair(taken: set[int], length: int, window: int) -> bool:
    """Whether two free steps of a ``length``-step trajectory lie at most ``window`` apart."""
    steps = ((t, t + d) for t in range(length) for d in range(1, window + 1) if t + d < length)
    return any(a not in taken and b not in taken for a, b in steps)


class MultiViewSampler:
    """Draws :class:`Batch` es from a :class:`FrameStore` with its own seeded generator.

    :param groups: contrastive groups per batch. :param k: timesteps per group (even, >= 2).
    :param xi: minimum distance in steps of a negative. :param pos_window: max distance of a near positive.
    :param h_groups: view groups per batch (0 to skip). :param h_views: TPVs per view group (>= 2).
    :param shift: camera-jitter augmentation, 0 (off) or the largest offset in pixels: every group's K
        frames move by one random (dy, dx) in [-shift, shift] (edge pixels repeated), as if its camera
        had been moved a little; each view of a view group moves on its own (a different viewpoint).
        Drawn after everything else, so ``shift=0`` draws exactly the batches it always did.
    :param color: colour-jitter augmentation, 0 (off) or the largest relative change: every group's K
        frames (and each view of a view group on its own) get one brightness, contrast and saturation
        factor, each uniform in [1 - color, 1 + color], as if filmed by another camera. Drawn after the
        shift.
    :param hard: draw hard negatives from off-path siblings (the store must have them); a group's sibling
        frames move and recolour with the group. :param hard_min: metres between the two trajectories'
        hand (or object) positions at a timestep for the sibling's frame to be a negative there.
    """

    def __init__(
        self,
        store: FrameStore,
        groups: int,
        k: int,
        xi: int,
        pos_window: int = 2,
        h_groups: int = 0,
        h_views: int = 2,
        seed: int = 0,
        shift: int = 0,
        color: float = 0.0,
        hard: bool = False,
        hard_min: float = 0.03,
    ) -> None:
        if shift < 0:
            raise ValueError("shift must be >= 0")
        if not 0.0 <= color < 1.0:
            raise ValueError("color must be in [0, 1)")
        if hard and not store.has_siblings:
            raise DatasetError("--hard-negatives: the train split has no off-path siblings; collect it with "
                               "`tpil collect ... --off-path N`")  # fmt: skip
        if hard and store.positions is None:
            fields = ", ".join(POSITION_KEYS)
            raise DatasetError("--hard-negatives: no hand and object positions recorded to tell a sibling's "
                               f"states from its expert's (state fields {fields})")  # fmt: skip
        if k < 2 or k % 2:
            raise ValueError("k must be even and at least 2")
        if store.min_length < k:
            raise DatasetError(f"trajectories of {store.min_length} frames are shorter than k = {k}")
        if h_groups and store.num_views < h_views:
            raise DatasetError(
                f"the state permutation needs {h_views} TPV views per timestep; "
                f"the data has {store.num_views}"
            )
        self.hard, self.hard_min = bool(hard), float(hard_min)
        self.store, self.groups, self.k, self.xi = store, groups, k, xi
        self.pos_window, self.h_groups, self.h_views = pos_window, h_groups, h_views
        self.shift = int(shift)
        self.color = float(color)
        self.rng = np.random.default_rng(seed)

    def _timesteps(self, length: int) -> np.ndarray:
        """k distinct timesteps as k/2 pairs (t, t + delta), 1 <= delta <= pos_window; once no free pair is
        left (a trajectory not much longer than k), the rest are distinct free steps."""
        chosen: list[int] = []
        taken: set[int] = set()
        while len(chosen) < self.k:
            t = int(self.rng.integers(0, length))
            d = int(self.rng.integers(1, self.pos_window + 1))
            partner = t + d if t + d < length else t - d
            if t in taken or partner in taken or partner < 0:
                if not _free_pair(taken, length, self.pos_window):
                    break  # every draw would miss from here on: 17 frames, k = 16, looped forever
                continue
            chosen += [t, partner]
            taken |= {t, partner}
        if len(chosen) < self.k:  # very short trajectories: fill with distinct free steps
            free = [t for t in range(length) if t not in taken]
            chosen += list(self.rng.choice(free, self.k - len(chosen), replace=False))
        return np.asarray(chosen[: self.k], dtype=np.int64)

    def sample(self) -> Batch:
        s, g = self.store, self.groups
        traj = self.rng.integers(0, len(s.names), size=g)
        view = np.array([self.rng.integers(0, s.tpv[i].shape[0]) for i in traj], dtype=np.int64)
        t = np.stack([self._timesteps(s.fpv[i].shape[0]) for i in traj])  # (G, K)
        fpv = np.stack([s.fpv[i][t[j]] for j, i in enumerate(traj)])  # (G, K, H, W, 3)
        tpv = np.stack([s.tpv[i][view[j], t[j]] for j, i in enumerate(traj)])  # (G, K, H, W, 3)
        dt = np.abs(t[:, :, None] - t[:, None, :])  # (G, K, K)
        neg_mask = dt >= self.xi
        positive = np.broadcast_to(np.arange(self.k) ^ 1, t.shape).copy()  # _timesteps draws (t, t + d) pairs
        g2, m = self.h_groups, self.h_views
        h_tpv = np.zeros((g2, m) + fpv.shape[2:], dtype=np.uint8)
        h_view = np.zeros((g2, m), dtype=np.int64)
        for j in range(g2):
            i = int(self.rng.integers(0, len(s.names)))
            tt = int(self.rng.integers(0, s.fpv[i].shape[0]))
            vs = self.rng.choice(s.tpv[i].shape[0], size=m, replace=False)
            h_tpv[j] = s.tpv[i][vs, tt]
            h_view[j] = vs
        k = self.k
        if self.hard:  # the sibling frames travel with their group through the augmentations
            hard_fpv, hard_tpv, hard_mask = self._hard(traj, view, t, fpv)
            fpv, tpv = np.concatenate([fpv, hard_fpv], axis=1), np.concatenate([tpv, hard_tpv], axis=1)
        if self.shift:
            fpv, tpv = self._jitter(fpv), self._jitter(tpv)  # one offset per group
            h_tpv = self._jitter(h_tpv.reshape(g2 * m, 1, *h_tpv.shape[2:])).reshape(h_tpv.shape)  # per view
        if self.color:
            fpv, tpv = self._recolor(fpv), self._recolor(tpv)
            h_tpv = self._recolor(h_tpv.reshape(g2 * m, 1, *h_tpv.shape[2:])).reshape(h_tpv.shape)
        if not self.hard:
            return Batch(fpv, tpv, t, view, traj, neg_mask, positive, h_tpv, h_view)
        return Batch(fpv[:, :k], tpv[:, :k], t, view, traj, neg_mask, positive, h_tpv, h_view,
                     hard_fpv=fpv[:, k:], hard_tpv=tpv[:, k:], hard_mask=hard_mask)  # fmt: skip

    def _hard(self, traj: np.ndarray, view: np.ndarray, t: np.ndarray, fpv: np.ndarray
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:  # fmt: skip
        """Every group's sibling frames at its timesteps and where they count (groups without a sibling:
        blank frames that count nowhere)."""
        s = self.store
        assert s.siblings is not None and s.positions is not None
        hard_fpv, hard_tpv = np.zeros_like(fpv), np.zeros_like(fpv)
        mask = np.zeros(t.shape, dtype=bool)
        for j, i in enumerate(traj):
            if not s.siblings[i]:
                continue
            o = s.siblings[i][int(self.rng.integers(0, len(s.siblings[i])))]
            tt = np.minimum(t[j], len(s.positions[o]) - 1)
            apart = np.linalg.norm(s.positions[i][t[j]] - s.positions[o][tt], axis=1)
            mask[j] = (t[j] < len(s.positions[o])) & (apart >= self.hard_min)
            hard_fpv[j] = s.fpv[o][tt]
            hard_tpv[j] = s.tpv[o][int(view[j]), tt]
        return hard_fpv, hard_tpv, mask

    def _jitter(self, frames: np.ndarray) -> np.ndarray:
        """(N, K, H, W, 3): the K frames of row n all moved by row n's random offset."""
        offsets = self.rng.integers(-self.shift, self.shift + 1, size=(len(frames), 2))
        if len(frames) == 0:  # no view groups (TCN)
            return frames
        return np.stack([shift_image(f, dy, dx) for f, (dy, dx) in zip(frames, offsets, strict=True)])

    def _recolor(self, frames: np.ndarray) -> np.ndarray:
        """(N, K, H, W, 3): the K frames of row n with row n's random colour factors."""
        factors = self.rng.uniform(1.0 - self.color, 1.0 + self.color, size=(len(frames), 3))
        return (
            np.stack([color_image(f, *fac) for f, fac in zip(frames, factors, strict=True)])
            if len(frames)
            else frames
        )

    def state(self) -> dict[str, Any]:
        return dict(self.rng.bit_generator.state)

    def set_state(self, state: dict[str, Any]) -> None:
        self.rng.bit_generator.state = state
