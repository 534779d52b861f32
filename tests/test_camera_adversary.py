"""The adversarial camera classifier (``--camera-adv``): the reversed gradient, its place in the
objectives, and a run that trains, resumes exactly and loads without it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

from tpil.data.dataset import open_dataset
from tpil.data.samplers import FrameStore, MultiViewSampler
from tpil.errors import TpilError
from tpil.models import build, to_images
from tpil.train import dual_ae_objective, tcn_multi_objective, train
from tpil.train.adversary import CameraAdversary, reverse_gradient
from tpil.train.config import TrainConfig

TINY = dict(steps=4, groups=2, k=4, xi=2, h_groups=2, h_views=2, eval_every=100, ckpt_every=2, width=8,
            h_dim=8, threads=1, precision="fp32", channels_last="off")  # fmt: skip


def cfg_for(data: Path, out: Path, **kw: object) -> TrainConfig:
    return TrainConfig(data=str(data), out=str(out), **{**TINY, **kw})  # type: ignore[arg-type]


def test_reverse_gradient_is_identity_forward_and_minus_weight_backward() -> None:
    x = torch.tensor([1.0, -2.0, 3.0], requires_grad=True)
    y = reverse_gradient(x, 0.5)
    assert torch.equal(y, x)
    (y * torch.tensor([2.0, 4.0, -6.0])).sum().backward()
    assert torch.equal(x.grad, torch.tensor([-1.0, -2.0, 3.0]))  # type: ignore[arg-type]


def test_adversary_learns_the_camera_while_the_encoder_gets_the_opposite_gradient() -> None:
    torch.manual_seed(0)
    adv = CameraAdversary(4, 3, weight=2.0)
    h = torch.randn(12, 4, requires_grad=True)
    cam = torch.arange(12) % 3
    ce, m = adv.loss(h, cam)
    ce.backward()
    rev = h.grad.clone()  # type: ignore[union-attr]
    h.grad = None
    torch.nn.functional.cross_entropy(adv(h), cam).backward()  # the same loss, no reversal
    torch.testing.assert_close(rev, -2.0 * h.grad)  # type: ignore[operator]
    assert m["loss/camera_adv"] == pytest.approx(ce.item())
    logits = adv(h.detach())
    assert m["adv/camera_accuracy"] == pytest.approx(float((logits.argmax(1) == cam).float().mean()))


@pytest.mark.parametrize("model", ["dual-ae", "tcn-multi"])
def test_the_objective_adds_the_camera_loss_on_the_tpv_codes(tiny_dataset: Path, model: str) -> None:
    with open_dataset(tiny_dataset) as ds:
        store = FrameStore.load(ds, "train")
    cfg = cfg_for(tiny_dataset, Path("unused"), model=model, v_dim=8 if model == "dual-ae" else 0)
    objective = dual_ae_objective if model == "dual-ae" else tcn_multi_objective
    torch.manual_seed(0)
    net = build(cfg.model_spec(32))
    adv = CameraAdversary(cfg.h_dim, store.num_views, weight=1.0)
    b = MultiViewSampler(store, 2, 4, 2, h_groups=2, h_views=2, seed=0).sample()
    base, _ = objective(net, b, cfg, torch.Generator().manual_seed(0), None)
    total, m = objective(net, b, cfg, torch.Generator().manual_seed(0), adv)
    # by hand: the classifier's cross-entropy on the TPV codes of the contrastive groups (and, for the
    # dual AE, the view groups), each labelled with its camera
    h_t = net.encode(to_images(b.tpv), "tpv")[0] if model == "dual-ae" else net(to_images(b.tpv)).h
    codes, cams = [h_t], [np.repeat(b.view, 4)]
    if model == "dual-ae":
        codes.append(net.encode(to_images(b.h_tpv), "tpv")[0])
        cams.append(b.h_view.reshape(-1))
    ce = torch.nn.functional.cross_entropy(adv(torch.cat(codes)), torch.from_numpy(np.concatenate(cams)))
    assert m["loss/camera_adv"] == pytest.approx(ce.item(), rel=1e-5)
    assert total.item() == pytest.approx(base.item() + ce.item(), rel=1e-5)


def test_a_run_with_the_adversary_resumes_exactly_and_keeps_it_out_of_the_weights(
    tiny_dataset: Path, tmp_path: Path
) -> None:
    a, c = tmp_path / "a", tmp_path / "c"
    train(cfg_for(tiny_dataset, a, camera_adv=1.0), progress=False)
    train(cfg_for(tiny_dataset, c, camera_adv=1.0, steps=2), progress=False)
    train(cfg_for(tiny_dataset, c, camera_adv=1.0), resume=True, progress=False)
    wa, wc = (load_file(str(p / "model.safetensors")) for p in (a, c))
    assert not any("adversary" in k for k in wa)
    for k in wa:
        torch.testing.assert_close(wa[k], wc[k], rtol=0, atol=0)  # the adversary's state came back too
    assert any(k.startswith("model.adversary.") for k in load_file(str(a / "trainer.safetensors")))
    plain = tmp_path / "plain"
    train(cfg_for(tiny_dataset, plain), progress=False)
    wp = load_file(str(plain / "model.safetensors"))
    assert any(not torch.equal(wa[k], wp[k]) for k in wa)  # the reversed gradient reached the encoder


def test_camera_adv_is_refused_where_there_are_no_tpv_codes() -> None:
    with pytest.raises(TpilError, match="--camera-adv needs TPV codes"):
        TrainConfig(data="d.h5", out="r", model="tcn-single", v_dim=0, camera_adv=1.0)
