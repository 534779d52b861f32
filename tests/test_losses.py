"""Each loss against a naive per-sample loop written from the paper's equation, and stop-gradient checks."""

from __future__ import annotations

import math

import pytest
import torch

from tpil import losses

torch.manual_seed(0)


def _cos(a: torch.Tensor, b: torch.Tensor) -> float:
    return float(a @ b / (a.norm() * b.norm()))


def test_time_contrastive_matches_the_paper_equation() -> None:
    B, N, D, tau = 5, 7, 16, 3.0
    a, p, n = torch.randn(B, D), torch.randn(B, D), torch.randn(B, N, D)
    mask = torch.rand(B, N) > 0.3
    mask[:, 0] = True
    expected = 0.0
    for i in range(B):
        d_pos = math.exp(_cos(a[i], p[i]) * tau)
        d_neg = sum(math.exp(_cos(a[i], n[i, j]) * tau) for j in range(N) if mask[i, j])
        expected += -math.log(d_pos / (d_pos + d_neg))
    expected /= B
    got = losses.time_contrastive(a, p, n, tau, mask)
    assert float(got) == pytest.approx(expected, rel=1e-5)
    unmasked = sum(
        -math.log(
            math.exp(_cos(a[i], p[i]) * tau)
            / (math.exp(_cos(a[i], p[i]) * tau) + sum(math.exp(_cos(a[i], n[i, j]) * tau) for j in range(N)))
        )
        for i in range(B)
    )
    assert float(losses.time_contrastive(a, p, n, tau)) == pytest.approx(unmasked / B, rel=1e-5)


def test_time_contrastive_known_answer() -> None:
    """Positive identical to the anchor, 3 orthogonal negatives: -log(e^tau / (e^tau + 3))."""
    a = torch.tensor([[1.0, 0.0, 0.0, 0.0]])
    n = torch.tensor([[[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]]])
    tau = 2.0
    expected = -math.log(math.exp(tau) / (math.exp(tau) + 3.0))
    assert float(losses.time_contrastive(a, a.clone(), n, tau)) == pytest.approx(expected, rel=1e-6)


def test_time_contrastive_stop_gradient() -> None:
    a = torch.randn(4, 8, requires_grad=True)
    p = torch.randn(4, 8, requires_grad=True)
    n = torch.randn(4, 3, 8, requires_grad=True)
    losses.time_contrastive(a, p, n, 5.0).backward()
    assert a.grad is not None and a.grad.abs().sum() > 0
    assert p.grad is None and n.grad is None


def test_match_is_mean_l2_with_fpv_reference() -> None:
    ht = torch.randn(6, 16, requires_grad=True)
    hf = torch.randn(6, 16, requires_grad=True)
    expected = sum(float(torch.sqrt(((ht[i] - hf[i]) ** 2).sum())) for i in range(6)) / 6
    out = losses.match(ht, hf)
    assert float(out) == pytest.approx(expected, rel=1e-6)
    out.backward()
    assert ht.grad is not None and hf.grad is None


def test_view_spread_by_hand() -> None:
    # one group of two views with unit codes (1, 0) and (0, 1): the mean is (0.5, 0.5), each view
    # sqrt(0.5) away; a second group whose views point the same way (lengths 1 and 5) spreads 0
    h = torch.tensor([[[1.0, 0.0], [0.0, 3.0]], [[0.6, 0.8], [3.0, 4.0]]])
    assert losses.view_spread(h).item() == pytest.approx((2 * 0.5**0.5 + 0 + 0) / 4)
    h3 = torch.tensor([[[2.0, 0.0], [-1.0, 0.0], [-1.0, 0.0]]])  # units 1, -1, -1: mean -1/3: 4/3, 2/3, 2/3
    assert losses.view_spread(h3).item() == pytest.approx(8 / 9)
    assert losses.view_spread(0.01 * h3).item() == pytest.approx(8 / 9)  # scale-free


def test_reconstruction_is_mean_per_image_sse() -> None:
    r, x = torch.rand(3, 3, 4, 4), torch.rand(3, 3, 4, 4)
    expected = sum(float(((r[i] - x[i]) ** 2).sum()) for i in range(3)) / 3
    assert float(losses.reconstruction(r, x)) == pytest.approx(expected, rel=1e-6)
    assert float(losses.reconstruction(x, x)) == 0.0


def test_permutation_is_mean_l2_norm() -> None:
    r, x = torch.rand(4, 3, 5, 5), torch.rand(4, 3, 5, 5)
    expected = sum(math.sqrt(float(((r[i] - x[i]) ** 2).sum())) for i in range(4)) / 4
    assert float(losses.permutation(r, x)) == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("groups,k", [(1, 2), (3, 5), (4, 16)])
def test_derangement_stays_in_group_and_moves_every_item(groups: int, k: int) -> None:
    g = torch.Generator().manual_seed(1)
    for _ in range(20):
        perm = losses.derangement(groups, k, g)
        idx = torch.arange(groups * k)
        assert torch.all(perm != idx)
        assert torch.all(perm // k == idx // k)
        assert sorted(perm.tolist()) == idx.tolist()  # a permutation
    with pytest.raises(ValueError):
        losses.derangement(2, 1)


def test_triplet_matches_loop() -> None:
    a, p, n = torch.randn(6, 4), torch.randn(6, 4), torch.randn(6, 4)
    m = 0.5
    expected = sum(
        max(0.0, float(((a[i] - p[i]) ** 2).sum()) - float(((a[i] - n[i]) ** 2).sum()) + m) for i in range(6)
    )
    assert float(losses.triplet(a, p, n, m)) == pytest.approx(expected / 6, rel=1e-6)
    # an easy triplet costs nothing
    z = torch.zeros(1, 2)
    assert float(losses.triplet(z, z, torch.tensor([[3.0, 0.0]]), 1.0)) == 0.0


def test_vmatch_matches_loop() -> None:
    v = torch.randn(6, 4)
    view = torch.tensor([0, 0, 1, 1, 2, 0])
    sims, dis = [], []
    for i in range(6):
        for j in range(6):
            if i == j:
                continue
            c = _cos(v[i], v[j])
            (sims if view[i] == view[j] else dis).append(1 - c if view[i] == view[j] else max(c, 0.0))
    expected = sum(sims) / len(sims) + sum(dis) / len(dis)
    assert float(losses.vmatch(v, view)) == pytest.approx(expected, rel=1e-5)
    same = torch.tensor([[1.0, 0.0], [2.0, 0.0], [0.0, 1.0]])  # views 0, 0 parallel; view 1 orthogonal
    assert float(losses.vmatch(same, torch.tensor([0, 0, 1]))) == pytest.approx(0.0, abs=1e-6)


def test_per_pixel_scaling() -> None:
    r, x = torch.rand(2, 3, 4, 4), torch.rand(2, 3, 4, 4)
    n = 3 * 4 * 4
    assert float(losses.reconstruction(r, x, per_pixel=True)) == pytest.approx(
        float(losses.reconstruction(r, x)) / n, rel=1e-6
    )
    assert float(losses.permutation(r, x, per_pixel=True)) == pytest.approx(
        float(losses.permutation(r, x)) / math.sqrt(n), rel=1e-6
    )


def test_a_negative_of_weight_w_counts_as_w_copies_of_it() -> None:
    from tpil.losses import time_contrastive

    g = torch.Generator().manual_seed(0)
    a, p, n = (
        torch.randn(5, 4, generator=g),
        torch.randn(5, 4, generator=g),
        torch.randn(5, 3, 4, generator=g),
    )
    mask = torch.ones(5, 3, dtype=torch.bool)
    twice = torch.cat([n, n[:, 2:]], dim=1)  # the last negative twice
    want = time_contrastive(a, p, twice, 10.0, torch.ones(5, 4, dtype=torch.bool))
    got = time_contrastive(a, p, n, 10.0, mask, torch.tensor([1.0, 1.0, 2.0]))
    assert torch.allclose(got, want, atol=1e-6)
    assert torch.allclose(
        time_contrastive(a, p, n, 10.0, mask, torch.ones(3)), time_contrastive(a, p, n, 10.0, mask)
    )
