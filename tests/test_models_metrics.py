from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from tpil.errors import TpilError
from tpil.metrics import alignment_error, cycle_error, kendall_tau, nearest
from tpil.models import TCN, DualAutoEncoder, FrameDecoder, FrameEncoder


def _count(m: nn.Module, kind: type) -> int:
    return sum(isinstance(x, kind) for x in m.modules())


@pytest.mark.parametrize("size", [16, 32, 64])
def test_seven_conv_seven_deconv_and_shapes(size: int) -> None:
    m = DualAutoEncoder(size, h_dim=16, v_dim=8, width=8)
    for enc in (m.enc_fpv, m.enc_tpv):
        assert _count(enc, nn.Conv2d) == 7 and _count(enc, nn.Linear) == 0
    for dec in (m.dec_fpv, m.dec_tpv):
        assert _count(dec, nn.ConvTranspose2d) == 7
    x = torch.rand(3, 3, size, size)
    out = m(x, "tpv")
    assert out.h.shape == (3, 16) and out.v.shape == (3, 8) and out.recon.shape == x.shape
    assert float(out.recon.min()) >= 0.0 and float(out.recon.max()) <= 1.0


def test_v_dim_zero_means_no_split_and_bad_v_dim_is_refused() -> None:
    m = DualAutoEncoder(32, 16, 0, width=8)
    out = m(torch.rand(2, 3, 32, 32), "fpv")
    assert out.h.shape == (2, 16) and out.v.shape == (2, 0)
    with pytest.raises(TpilError, match="v-dim"):
        DualAutoEncoder(32, 16, 5)


def test_two_autoencoders_are_separate_and_tcn_shares_one_encoder() -> None:
    m = DualAutoEncoder(32, 16, 8, width=8)
    x = torch.rand(2, 3, 32, 32)
    assert not torch.allclose(m.embed(x, "fpv"), m.embed(x, "tpv"))
    t = TCN(32, 16, width=8)
    torch.testing.assert_close(t.embed(x, "fpv"), t.embed(x, "tpv"))
    assert torch.allclose(t.embed(x).norm(dim=1), torch.ones(2))
    assert _count(t, nn.ConvTranspose2d) == 0


def test_init_keeps_the_signal_and_embeddings_apart() -> None:
    """He init: every layer's activations keep an RMS near 1 for unit-variance input, and the unit-norm
    TCN embeddings of different frames are not collapsed at step 0 (PyTorch's default init gave cos >= 0.997
    between all frames)."""
    torch.manual_seed(0)
    x = torch.rand(64, 3, 64, 64)
    enc = FrameEncoder(64, 24, 16)
    h = (x - x.mean()) / x.std()
    for m in enc.net:
        h = m(h)
        if isinstance(m, nn.Conv2d):
            assert 0.3 < h.pow(2).mean().sqrt().item() < 3.0
            assert m.bias is not None and not m.bias.any()
    dec = FrameDecoder(64, 24, 16)
    z = torch.randn(64, 24, 1, 1)
    for m in dec.net:
        z = m(z)
        if isinstance(m, nn.ConvTranspose2d):
            assert 0.3 < z.pow(2).mean().sqrt().item() < 3.0
    with torch.no_grad():
        e = TCN(64).embed(x)
    cos = e @ e.T
    assert cos[~torch.eye(64, dtype=torch.bool)].mean().item() < 0.95


def test_unsupported_image_size() -> None:
    with pytest.raises(TpilError, match="image size 48"):
        FrameEncoder(48, 16)
    with pytest.raises(TpilError):
        FrameDecoder(100, 16)


def test_alignment_error_known_answers() -> None:
    h = np.eye(4)
    assert alignment_error(h, h) == 0.0
    # reversed reference: nn(i) = 3 - i, sum |i - nn(i)| = 3 + 1 + 1 + 3 = 8, / L / L = 0.5
    assert alignment_error(h, h[::-1]) == pytest.approx(8 / 4 / 4)
    assert kendall_tau(h, h) == pytest.approx(1.0)
    assert kendall_tau(h, h[::-1]) == pytest.approx(-1.0)
    assert cycle_error(h, h) == 0.0


def test_alignment_error_matches_loop_euclidean() -> None:
    rng = np.random.default_rng(0)
    q, r = rng.normal(size=(9, 5)), rng.normal(size=(9, 5))
    expected = 0.0
    for i in range(9):
        j = min(range(9), key=lambda jj: float(np.linalg.norm(q[i] - r[jj])))
        expected += abs(i - j) / 9
    assert alignment_error(q, r) == pytest.approx(expected / 9)
    np.testing.assert_array_equal(nearest(q, r), [np.argmin(np.linalg.norm(r - qi, axis=1)) for qi in q])
