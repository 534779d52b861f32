from __future__ import annotations

import dataclasses
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from cli_harness import cli as in_process
from safetensors.torch import load_file

from tpil import train as train_mod
from tpil.data.dataset import open_dataset
from tpil.data.samplers import FrameStore, MultiViewSampler
from tpil.errors import DatasetError, TpilError
from tpil.evaluate import evaluate_run
from tpil.models import build
from tpil.train import TrainConfig, dual_ae_objective, train

TINY = {"steps": 3, "k": 4, "xi": 2, "groups": 2, "h_groups": 2, "h_views": 2, "width": 4, "eval_every": 2}


def tiny_cfg(data: Path, out: Path, **kw: object) -> TrainConfig:
    return TrainConfig(data=str(data), out=str(out), **{**TINY, **kw})  # type: ignore[arg-type]


def test_sampler_respects_the_method(tiny_dataset: Path) -> None:
    with open_dataset(tiny_dataset) as ds:
        store = FrameStore.load(ds, "train")
        assert store.names == ds.split_names("train") and len(store.names) == 4
        s = MultiViewSampler(store, groups=3, k=6, xi=3, pos_window=2, h_groups=2, h_views=3, seed=0)
        for _ in range(5):
            b = s.sample()
            assert b.fpv.shape == (3, 6, 32, 32, 3) and b.tpv.shape == (3, 6, 32, 32, 3)
            for g in range(3):
                ti = b.t[g]
                assert len(set(ti.tolist())) == 6  # distinct timesteps
                np.testing.assert_array_equal(b.fpv[g], store.fpv[b.traj[g]][ti])
                np.testing.assert_array_equal(b.tpv[g], store.tpv[b.traj[g]][b.view[g], ti])
                dt = np.abs(ti[:, None] - ti[None, :])
                np.testing.assert_array_equal(b.neg_mask[g], dt >= 3)
                pairs = np.abs(ti[0::2] - ti[1::2])
                assert np.all((pairs >= 1) & (pairs <= 2))  # near positives for single-view TCN
            assert b.h_tpv.shape == (2, 3, 32, 32, 3)
            for j in range(2):
                assert len(set(b.h_view[j].tolist())) == 3  # different TPVs at one timestep


def test_sampler_finishes_on_trajectories_barely_longer_than_k() -> None:
    """A 17-frame trajectory with k = 16 (the block world's shortest expert runs to the pillar): drawing 8
    pairs (t, t + d <= 2) by rejection can leave free frames no pair fits; the sampler then fills with
    free steps instead of drawing forever (it hung `tpil train` on such data)."""
    import signal

    length, k = 17, 16
    fpv = [np.zeros((length, 4, 4, 3), np.uint8)]
    store = FrameStore(["a"], fpv, [np.zeros((2, length, 4, 4, 3), np.uint8)], [[]], None)
    sampler = MultiViewSampler(store, groups=1, k=k, xi=2, h_groups=0, seed=0)

    def hung(*_: object) -> None:
        raise AssertionError("the sampler did not return")

    old = signal.signal(signal.SIGALRM, hung)
    signal.alarm(60)
    try:
        for _ in range(300):
            t = sampler._timesteps(length)
            assert len(set(t.tolist())) == k and t.min() >= 0 and t.max() < length  # distinct, in range
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    pairs = sampler._timesteps(40).reshape(-1, 2)  # a long one: every timestep comes with its positive
    assert (np.abs(pairs[:, 0] - pairs[:, 1]) <= 2).all() and (pairs[:, 0] != pairs[:, 1]).all()


def test_shift_image_by_hand() -> None:
    from tpil.data.samplers import shift_image

    f = np.arange(16, dtype=np.uint8).reshape(4, 4, 1)
    down = shift_image(f, 1, 0)[..., 0]  # content moves down one row, the top row repeats
    np.testing.assert_array_equal(down, [[0, 1, 2, 3], [0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11]])
    left = shift_image(f, 0, -2)[..., 0]  # content moves left two columns, the right column repeats
    np.testing.assert_array_equal(left[0], [2, 3, 3, 3])
    np.testing.assert_array_equal(shift_image(f, 0, 0), f)


def test_camera_jitter_moves_each_group_as_one_camera(tiny_dataset: Path) -> None:
    from tpil.data.samplers import shift_image

    with open_dataset(tiny_dataset) as ds:
        store = FrameStore.load(ds, "train")
    kw = {"groups": 3, "k": 6, "xi": 3, "h_groups": 2, "h_views": 3, "seed": 4}
    plain, jit = MultiViewSampler(store, **kw), MultiViewSampler(store, **kw, shift=3)
    a, b = plain.sample(), jit.sample()
    np.testing.assert_array_equal(a.t, b.t)  # same draws: the offsets come after everything else

    def offset_of(moved: np.ndarray, orig: np.ndarray) -> tuple[int, int]:
        hits = [
            (dy, dx)
            for dy in range(-3, 4)
            for dx in range(-3, 4)
            if np.array_equal(shift_image(orig, dy, dx), moved)
        ]
        assert hits, "not a translation of the original frames"
        return hits[0]

    for g in range(3):  # a group's K frames, stacked, are ONE translation of the plain ones
        offset_of(b.fpv[g], a.fpv[g])
        offset_of(b.tpv[g], a.tpv[g])
    for j in range(2):
        for v in range(3):
            offset_of(b.h_tpv[j, v], a.h_tpv[j, v])
    assert not np.array_equal(a.tpv, b.tpv)
    np.testing.assert_array_equal(MultiViewSampler(store, **kw, shift=0).sample().fpv, a.fpv)
    no_views = MultiViewSampler(store, groups=3, k=6, xi=3, h_groups=0, seed=4, shift=3).sample()  # TCN
    assert no_views.h_tpv.shape[0] == 0 and no_views.fpv.shape == a.fpv.shape


def test_color_image_by_hand() -> None:
    from tpil.data.samplers import color_image

    f = np.array([[[100, 50, 200], [20, 40, 60]]], dtype=np.uint8)  # (1, 2, 3): two pixels
    np.testing.assert_array_equal(color_image(f, 1.0, 1.0, 1.0), f)
    np.testing.assert_array_equal(color_image(f, 0.5, 1.0, 1.0), [[[50, 25, 100], [10, 20, 30]]])
    grey = color_image(f, 1.0, 1.0, 0.0)  # saturation 0: each pixel its luma, 0.299 r + 0.587 g + 0.114 b
    np.testing.assert_array_equal(grey[0, :, 0], [82, 36])  # 29.9 + 29.35 + 22.8 = 82.05; 35.8
    assert np.all(grey[..., 0] == grey[..., 2])
    flat = color_image(f, 1.0, 0.0, 1.0)  # contrast 0: every pixel the frame's mean luma (59.0)
    np.testing.assert_array_equal(flat, np.full_like(f, 59))


def test_color_jitter_recolours_each_view_on_its_own(tiny_dataset: Path) -> None:
    from tpil.data.samplers import color_image

    with open_dataset(tiny_dataset) as ds:
        store = FrameStore.load(ds, "train")
    kw = {"groups": 3, "k": 6, "xi": 3, "h_groups": 2, "h_views": 3, "seed": 4}
    a, b = MultiViewSampler(store, **kw).sample(), MultiViewSampler(store, **kw, color=0.4).sample()
    np.testing.assert_array_equal(a.t, b.t)  # same draws: the factors come after everything else
    ratios = []
    for g in range(3):  # one brightness factor per group: the recoloured frames' grey level moves as one
        lit = a.tpv[g].astype(float).mean(axis=(1, 2, 3)), b.tpv[g].astype(float).mean(axis=(1, 2, 3))
        ratios.append(lit[1] / lit[0])
        assert np.ptp(ratios[-1]) < 0.05, ratios[-1]
    assert np.ptp([r.mean() for r in ratios]) > 0.02  # and another one for another group (view)
    assert not np.array_equal(a.h_tpv[0, 0], b.h_tpv[0, 0])
    assert color_image(a.fpv, 1.0, 1.0, 1.0).dtype == np.uint8


def test_permutation_never_touches_the_fpv_branch(tiny_dataset: Path) -> None:
    """beta * L_permute alone (alpha = 0, no recon) trains only the TPV auto-encoder."""
    cfg = tiny_cfg(tiny_dataset, Path("unused"), alpha=0.0, recon=False)
    with open_dataset(tiny_dataset) as ds:
        store = FrameStore.load(ds, "train")
    model = build(cfg.model_spec(32))
    sampler = MultiViewSampler(store, 2, 4, 2, h_groups=2, h_views=2, seed=0)
    loss, metrics = dual_ae_objective(model, sampler.sample(), cfg, torch.Generator().manual_seed(0))
    assert metrics["loss/permute_v"] > 0 and metrics["loss/permute_h"] > 0
    loss.backward()
    grads = {n: p.grad for n, p in model.named_parameters()}
    assert all(g is None or float(g.abs().sum()) == 0 for n, g in grads.items() if "fpv" in n)
    assert any(
        g is not None and float(g.abs().sum()) > 0 for n, g in grads.items() if n.startswith("enc_tpv")
    )
    assert any(
        g is not None and float(g.abs().sum()) > 0 for n, g in grads.items() if n.startswith("dec_tpv")
    )


def test_view_match_adds_its_weighted_spread(tiny_dataset: Path) -> None:
    with open_dataset(tiny_dataset) as ds:
        store = FrameStore.load(ds, "train")
    out = {}
    for w in (0.0, 2.0):
        cfg = tiny_cfg(tiny_dataset, Path("unused"), view_match=w)
        torch.manual_seed(0)
        model = build(cfg.model_spec(32))
        sampler = MultiViewSampler(store, 2, 4, 2, h_groups=2, h_views=3, seed=0)
        out[w] = dual_ae_objective(model, sampler.sample(), cfg, torch.Generator().manual_seed(0))
    (l0, m0), (l2, m2) = out[0.0], out[2.0]
    assert "loss/view_spread" not in m0 and m2["loss/view_spread"] > 0
    assert l2.item() == pytest.approx(l0.item() + 2.0 * m2["loss/view_spread"], rel=1e-5)


def test_tc_only_trains_no_decoder(tiny_dataset: Path) -> None:
    cfg = tiny_cfg(tiny_dataset, Path("unused"), recon=False, permute="none")
    with open_dataset(tiny_dataset) as ds:
        store = FrameStore.load(ds, "train")
    model = build(cfg.model_spec(32))
    loss, m = dual_ae_objective(model, MultiViewSampler(store, 2, 4, 2).sample(), cfg, torch.Generator())
    loss.backward()
    assert m["loss/recon"] == 0.0 and m["loss/permute"] == 0.0
    for n, p in model.named_parameters():
        if n.startswith("dec_"):
            assert p.grad is None
        else:
            assert p.grad is not None and float(p.grad.abs().sum()) > 0, n


@pytest.mark.parametrize("model,v_dim", [("dual-ae", 8), ("dual-ae", 0), ("tcn-multi", 0), ("tcn-single", 0)])
def test_train_evaluate_smoke(tiny_dataset: Path, tmp_path: Path, model: str, v_dim: int) -> None:
    out = tmp_path / "run"
    res = train(tiny_cfg(tiny_dataset, out, model=model, v_dim=v_dim), progress=False)
    per_view = res["per_view_alignment_error"]  # every view has the same trajectories: the mean of means
    assert res["alignment_error"] == pytest.approx(sum(per_view.values()) / len(per_view))
    for f in (
        "config.json",
        "model.safetensors",
        "trainer.safetensors",
        "trainer.json",
        "train_summary.json",
    ):
        assert (out / f).exists(), f
    assert list((out / "tb").iterdir())
    ev = evaluate_run(out)
    assert ev["alignment_error"] == pytest.approx(res["alignment_error"])
    assert json.loads((out / "eval.json").read_text())["alignment_error"] == ev["alignment_error"]
    # the train split, for telling overfitting from not learning: its own trajectories and file
    tr = evaluate_run(out, split="train")
    with open_dataset(tiny_dataset) as ds:
        assert tr["trajectories"] == ds.split_names("train") != ev["trajectories"]
    assert json.loads((out / "eval-train.json").read_text())["split"] == "train"
    with pytest.raises(TpilError, match="--split"):
        evaluate_run(out, split="val")


def test_same_seed_same_weights_and_resume_is_exact(tiny_dataset: Path, tmp_path: Path) -> None:
    a, b, c = tmp_path / "a", tmp_path / "b", tmp_path / "c"
    train(tiny_cfg(tiny_dataset, a, steps=4, ckpt_every=2), progress=False)
    train(tiny_cfg(tiny_dataset, b, steps=4, ckpt_every=2), progress=False)
    train(tiny_cfg(tiny_dataset, c, steps=2, ckpt_every=2), progress=False)
    train(tiny_cfg(tiny_dataset, c, steps=4, ckpt_every=2), resume=True, progress=False)
    wa, wb, wc = (load_file(str(p / "model.safetensors")) for p in (a, b, c))
    for k in wa:
        torch.testing.assert_close(wa[k], wb[k], rtol=0, atol=0)
        torch.testing.assert_close(wa[k], wc[k], rtol=0, atol=0)
    other = tmp_path / "d"
    train(tiny_cfg(tiny_dataset, other, steps=4, seed=1), progress=False)
    wd = load_file(str(other / "model.safetensors"))
    assert any(not torch.equal(wa[k], wd[k]) for k in wa)


def test_nan_stops_and_keeps_last_good_checkpoint(
    tiny_dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    calls = {"n": 0}
    real = train_mod.OBJECTIVES["dual-ae"]

    def poisoned(*args: object) -> tuple[torch.Tensor, dict[str, float]]:
        calls["n"] += 1
        loss, m = real(*args)  # type: ignore[arg-type]
        if calls["n"] == 3:
            return loss * float("nan"), {**m, "loss/recon": float("nan")}
        return loss, m

    monkeypatch.setitem(train_mod.OBJECTIVES, "dual-ae", poisoned)
    out = tmp_path / "run"
    with pytest.raises(train_mod.TrainingDiverged, match="loss/recon is nan at step 2.*step 2"):
        train(tiny_cfg(tiny_dataset, out, steps=5, ckpt_every=1), progress=False)
    meta = json.loads((out / "trainer.json").read_text())
    assert meta["step"] == 2
    w = load_file(str(out / "model.safetensors"))
    assert all(torch.isfinite(t).all() for t in w.values())


def test_bad_training_inputs(tiny_dataset: Path, tmp_path: Path) -> None:
    with pytest.raises(TpilError, match="--v-dim"):
        train(tiny_cfg(tiny_dataset, tmp_path / "x", v_dim=5), progress=False)
    with pytest.raises(TpilError, match="--model"):
        train(tiny_cfg(tiny_dataset, tmp_path / "x", model="vae"), progress=False)
    # a dataset without a test split
    from tpil.data.collect import CollectConfig, collect

    no_test = tmp_path / "no_test.h5"
    collect(
        CollectConfig(
            trajectories=1, views=1, size=32, out=str(no_test), workers=1, env_kwargs={"max_steps": 6}
        ),
        progress=False,
    )
    with pytest.raises(DatasetError, match="no test split"):
        train(tiny_cfg(no_test, tmp_path / "y"), progress=False)
    one_view = tmp_path / "one_view.h5"
    collect(
        CollectConfig(
            trajectories=2, views=1, size=32, out=str(one_view), workers=1, env_kwargs={"max_steps": 6}
        ),
        progress=False,
    )
    with pytest.raises(DatasetError, match="at least 2 TPV views"):
        train(tiny_cfg(one_view, tmp_path / "z"), progress=False)
    # resume with different settings is refused
    run = tmp_path / "r"
    train(tiny_cfg(tiny_dataset, run, steps=2), progress=False)
    with pytest.raises(TpilError, match="other settings"):
        train(dataclasses.replace(tiny_cfg(tiny_dataset, run), tau=1.0), resume=True, progress=False)
    with pytest.raises(TpilError, match="not empty"):
        train(tiny_cfg(tiny_dataset, run), progress=False)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "tpil.cli", *args], capture_output=True, text=True, timeout=300
    )


def test_cli_train_evaluate_and_bad_runs(tiny_dataset: Path, tmp_path: Path) -> None:
    out = tmp_path / "run"
    r = _cli(
        "train",
        "--data",
        str(tiny_dataset),
        "--out",
        str(out),
        "--steps",
        "2",
        "--k",
        "4",
        "--xi",
        "2",
        "--width",
        "4",
        "--quiet",
    )
    assert r.returncode == 0, r.stderr
    assert "alignment" in r.stdout
    q = in_process("evaluate", str(out))
    assert q.code == 0 and "runs" not in q.err
    # image size mismatch between data and checkpoint
    from tpil.data.collect import CollectConfig, collect

    other = tmp_path / "s16.h5"
    collect(
        CollectConfig(
            trajectories=2, views=2, size=16, out=str(other), workers=1, env_kwargs={"max_steps": 6}
        ),
        progress=False,
    )
    for args, needle in [
        (("evaluate", str(out), "--data", str(other)), "trained on 32x32"),
        (("evaluate", str(tmp_path)), "not a run directory"),
        (("evaluate", str(tmp_path / "nope")), "not a run directory"),
        (("train", "--data", str(tiny_dataset), "--out", str(tmp_path / "q"), "--v-dim", "3"), "--v-dim"),
    ]:
        q = in_process(*args)  # the command line ran above; its refusals in this process (no start-up)
        assert q.code == 2, (args, q.err)
        lines = q.err.strip().splitlines()
        assert len(lines) == 1 and needle in lines[0], q.err


def test_lazy_frames_read_what_numpy_indexing_gives(tiny_dataset: Path) -> None:
    from tpil.data.samplers import LazyFrames

    with open_dataset(tiny_dataset) as ds:
        traj = ds[ds.names[0]]
        fpv, tpv = np.asarray(traj.fpv), np.asarray(traj.tpv)
        lf, lt = LazyFrames(traj.fpv), LazyFrames(traj.tpv)
        t = np.array([7, 2, 9, 2, 0])  # unsorted, with a repeat
        np.testing.assert_array_equal(lf[t], fpv[t])
        np.testing.assert_array_equal(lt[1, t], tpv[1, t])
        np.testing.assert_array_equal(lt[np.array([2, 0]), 5], tpv[[2, 0], 5])
        assert lt.shape == tpv.shape


def test_streamed_training_gives_the_in_memory_numbers(tiny_dataset: Path, tmp_path: Path) -> None:
    runs = {}
    for mode in ("off", "on"):
        cfg = dataclasses.replace(tiny_cfg(tiny_dataset, tmp_path / mode, steps=6), stream=mode, threads=1)
        train(cfg, progress=False)
        runs[mode] = json.loads((tmp_path / mode / "train_summary.json").read_text())
    assert runs["on"]["loss_history"] == runs["off"]["loss_history"]
    assert runs["on"]["alignment_error"] == runs["off"]["alignment_error"]


def test_a_kill_between_the_checkpoints_files_resumes_from_the_last_whole_one(
    tiny_dataset: Path, tmp_path: Path
) -> None:
    """A kill -9 after model.safetensors and trainer.json of step 4 were written but before
    trainer.safetensors was: resuming must continue from step 2's whole checkpoint and end bit for bit
    where an uninterrupted run ends (it used to take step 4's step counter with step 2's optimizer)."""
    import shutil

    whole, cut = tmp_path / "whole", tmp_path / "cut"
    train(tiny_cfg(tiny_dataset, whole, steps=6, ckpt_every=2), progress=False)
    train(tiny_cfg(tiny_dataset, cut, steps=2, ckpt_every=2), progress=False)
    step2 = tmp_path / "trainer-step2.safetensors"
    shutil.copy(cut / "trainer.safetensors", step2)
    train(tiny_cfg(tiny_dataset, cut, steps=4, ckpt_every=2), resume=True, progress=False)
    assert json.loads((cut / "trainer.json").read_text())["step"] == 4
    shutil.copy(step2, cut / "trainer.safetensors")  # the kill: only this file is still step 2's
    train(tiny_cfg(tiny_dataset, cut, steps=6, ckpt_every=2), resume=True, progress=False)
    a, b = (load_file(str(p / "model.safetensors")) for p in (whole, cut))
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=0, atol=0)


def test_auto_precision_and_layout_follow_the_cpu_and_runs_record_them(
    tiny_dataset: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``auto`` is bf16 + channels-last only where the CPU has native bf16 (AVX-512 for the layout); the
    run's config records what it trained with, and auto with native bf16 computes what explicit bf16 does."""
    from tpil.models import native_bf16
    from tpil.train import config as config_mod

    assert not native_bf16(torch.device("cuda"))  # unmeasured on GPUs: auto keeps fp32 there
    base = tiny_cfg(tiny_dataset, tmp_path / "x")
    for bf16, avx512, want in ((True, True, ("bf16", "on")), (False, True, ("fp32", "on")),
                               (False, False, ("fp32", "off"))):  # fmt: skip
        monkeypatch.setattr(config_mod, "native_bf16", lambda device, v=bf16: v)
        monkeypatch.setattr(config_mod, "fast_channels_last", lambda device, v=avx512: v)
        r = base.resolved()
        assert (r.precision, r.channels_last) == want
        explicit = dataclasses.replace(base, precision="fp32", channels_last="off").resolved()
        assert (explicit.precision, explicit.channels_last) == ("fp32", "off")  # explicit choices win
    assert TrainConfig.from_dict({**vars(base), "channels_last": True}).channels_last == "on"  # old configs
    with pytest.raises(TpilError, match="--channels-last"):
        dataclasses.replace(base, channels_last="nhwc")
    with pytest.raises(TpilError, match="--precision"):
        dataclasses.replace(base, precision="fp16")

    def run(name: str, native: bool, **kw: str) -> dict:
        monkeypatch.setattr(config_mod, "native_bf16", lambda device: native)
        monkeypatch.setattr(config_mod, "fast_channels_last", lambda device: native)
        cfg = dataclasses.replace(tiny_cfg(tiny_dataset, tmp_path / name, steps=3), threads=1, **kw)
        train(cfg, progress=False)
        saved = json.loads((tmp_path / name / "config.json").read_text())["train"]
        return {**json.loads((tmp_path / name / "train_summary.json").read_text()), "saved": saved}

    auto_bf16, auto_fp32 = run("auto-native", True), run("auto-avx2", False)
    explicit_bf16 = run("bf16", False, precision="bf16", channels_last="on")
    assert (auto_bf16["saved"]["precision"], auto_bf16["saved"]["channels_last"]) == ("bf16", "on")
    assert (auto_fp32["saved"]["precision"], auto_fp32["saved"]["channels_last"]) == ("fp32", "off")
    assert auto_bf16["loss_history"] == explicit_bf16["loss_history"]
    assert auto_bf16["loss_history"] != auto_fp32["loss_history"]  # autocast really ran
    # resuming with auto on a machine that would pick otherwise goes on as the run began
    monkeypatch.setattr(config_mod, "native_bf16", lambda device: True)
    monkeypatch.setattr(config_mod, "fast_channels_last", lambda device: True)
    train(dataclasses.replace(tiny_cfg(tiny_dataset, tmp_path / "auto-avx2", steps=4), threads=1),
          resume=True, progress=False)  # fmt: skip
    saved = json.loads((tmp_path / "auto-avx2" / "config.json").read_text())["train"]
    assert saved["precision"] == "fp32" and saved["steps"] == 4


def test_the_training_curve_can_run_on_a_validation_set(tiny_dataset: Path, tmp_path: Path) -> None:
    """``--val-data``: the curve (``history``) on another dataset's trajectories; the final on the test
    split."""
    from tpil.data.collect import CollectConfig, collect
    from tpil.evaluate import evaluate_model
    from tpil.models import load

    val = tmp_path / "val.h5"
    collect(CollectConfig(trajectories=2, views=3, size=32, out=str(val), workers=1, test_fraction=0.0,
                          seed=70, env_kwargs={"max_steps": 12}), progress=False)  # fmt: skip
    run = tmp_path / "run"
    train(dataclasses.replace(tiny_cfg(tiny_dataset, run, steps=2), eval_every=2, val_data=str(val)),
          progress=False)  # fmt: skip
    summary = json.loads((run / "train_summary.json").read_text())
    model, _ = load(run)
    with open_dataset(val) as ds:
        on_val = evaluate_model(model, FrameStore.load(ds, "all"))["alignment_error"]
    with open_dataset(tiny_dataset) as ds:
        on_test = evaluate_model(model, FrameStore.load(ds, "test"))["alignment_error"]
    assert on_val != on_test
    assert summary["history"][-1]["alignment_error"] == pytest.approx(on_val, abs=1e-9)
    assert summary["alignment_error"] == pytest.approx(on_test, abs=1e-9)
    assert summary["history_data"] == str(val.resolve())
    small = tmp_path / "small.h5"
    collect(CollectConfig(trajectories=1, views=3, size=16, out=str(small), workers=1, test_fraction=0.0,
                          env_kwargs={"max_steps": 12}), progress=False)  # fmt: skip
    for bad, needle in ((small, "16x16"), (tmp_path / "missing.h5", "does not exist")):
        with pytest.raises(TpilError, match=needle):
            train(
                dataclasses.replace(tiny_cfg(tiny_dataset, tmp_path / "bad"), val_data=str(bad)),
                progress=False,
            )
        assert not (tmp_path / "bad").exists()
