"""Pinned numbers: a 20-step training run of each model and its evaluation. A refactor that changes a
seed, an order of operations, a default or a weight by 1e-4 fails here.

The run is in float64 (torch's default dtype set for the test): there the CPU kernels of AVX-512 and AVX2
machines give the same losses to the last bit over all 20 steps, where fp32 runs part at step 6 (by 0.3%
over 20 steps). The AVX2 kernels are checked on any x86 machine by forcing them
(``ATEN_CPU_CAPABILITY=avx2``, ``ONEDNN_MAX_CPU_ISA=AVX2``)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import torch

import tpil.train.trainer
from tpil.evaluate import evaluate_run
from tpil.models import build
from tpil.train import TrainConfig, train

REL = 1e-9  # float64 rounding differences stay far below it; a 1e-4 change is far above it

PINNED = {  # float64: loss per step, test alignment error, cycle error
    "dual-ae": (
        [
            8.018967277616888,
            5.709848717971629,
            4.269937847862057,
            4.961048642684963,
            4.845747279794307,
            5.245584079433712,
            5.031196217542049,
            4.741909203661738,
            4.2078047573651185,
            4.048135127088768,
            3.6068178874357795,
            2.6390079669536206,
            2.365652994153737,
            5.6197710456438985,
            1.9059267196107692,
            4.535093606302205,
            4.795200628967999,
            2.32061807415372,
            2.9654512296124773,
            3.201492972935714,
        ],
        0.2222222222222222,
        0.8888888888888888,
    ),
    "tcn-multi": (
        [
            1.8926706810501432,
            0.5533766659167074,
            0.44275827920153443,
            0.38400513062683406,
            0.5089861281840841,
            0.5526841565564973,
            0.4864171583752416,
            0.37658799794227604,
            0.4131382220091666,
            0.4352405734399112,
            0.3862786590392624,
            0.36213474860470884,
            0.3814357383599657,
            0.37121592138863435,
            0.3907751034512353,
            0.36379290585470914,
            0.3772343035696473,
            0.3750174882617881,
            0.3772757126146389,
            0.37589580908817105,
        ],
        0.1365740740740741,
        0.75,
    ),
    "tcn-single": (
        [
            0.05132331032299874,
            0.028389317522409016,
            0.013999487111315224,
            0.0,
            0.0036821092077056632,
            0.0,
            0.005900763187591494,
            0.00328915740607052,
            0.0,
            0.026892568132585414,
            0.0022994739301520836,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0005473169356118845,
            0.00032449716670698614,
            0.000919429780512629,
        ],
        0.3148148148148148,
        0.8888888888888888,
    ),
}


@pytest.fixture
def float64() -> Iterator[None]:
    old = torch.get_default_dtype()
    torch.set_default_dtype(torch.float64)
    try:
        yield
    finally:
        torch.set_default_dtype(old)


def _run(data: Path, out: Path, model: str) -> tuple[list[float], dict[str, Any]]:
    cfg = TrainConfig(
        data=str(data), out=str(out), model=model, v_dim=8 if model == "dual-ae" else 0, steps=20, k=8,
        groups=2, h_groups=2, h_views=2, eval_every=10, ckpt_every=20, threads=1,
        precision="fp32", channels_last="off",  # no autocast, no layout change: the default dtype rules
    )  # fmt: skip
    train(cfg, progress=False)
    recorded = json.loads((out / "train_summary.json").read_text())["loss_history"]
    return recorded, evaluate_run(out)


@pytest.mark.parametrize("model", sorted(PINNED))
def test_pinned_loss_sequence_and_alignment(tiny_dataset: Path, tmp_path: Path, model: str, float64: None
                                            ) -> None:  # fmt: skip
    losses, alignment, cycle = PINNED[model]
    recorded, ev = _run(tiny_dataset, tmp_path / model, model)
    assert recorded == pytest.approx(losses, rel=REL, abs=1e-12)
    assert ev["alignment_error"] == alignment and ev["cycle_error"] == cycle


def test_a_weight_moved_by_1e4_fails_the_pin(tiny_dataset: Path, tmp_path: Path, float64: None,
                                             monkeypatch: pytest.MonkeyPatch) -> None:  # fmt: skip
    def nudged(spec: Any) -> torch.nn.Module:
        model = build(spec)
        with torch.no_grad():
            next(model.parameters()).view(-1)[0] += 1e-4  # one weight of the first convolution
        return model

    monkeypatch.setattr(tpil.train.trainer, "build", nudged)
    recorded, _ = _run(tiny_dataset, tmp_path / "nudged", "dual-ae")
    losses = PINNED["dual-ae"][0]
    assert recorded != pytest.approx(losses, rel=REL, abs=1e-12)
    assert max(abs(a - b) for a, b in zip(recorded, losses, strict=True)) > 1e-7  # not a rounding difference


def test_the_pin_holds_on_avx2_kernels(tiny_dataset: Path, tmp_path: Path) -> None:
    """The same run with PyTorch and oneDNN forced to their AVX2 kernels (what an AVX2-only CPU runs)."""
    if os.uname().machine not in ("x86_64", "AMD64"):
        pytest.skip("AVX2 kernels exist on x86 only")
    code = (
        "import json, sys, torch; torch.set_default_dtype(torch.float64)\n"
        "from pathlib import Path; from tests.test_pinned import _run\n"
        "losses, ev = _run(Path(sys.argv[1]), Path(sys.argv[2]), 'dual-ae')\n"
        "print(json.dumps([losses, ev['alignment_error'], ev['cycle_error']]))\n"
    )
    env = {**os.environ, "ATEN_CPU_CAPABILITY": "avx2", "ONEDNN_MAX_CPU_ISA": "AVX2"}
    root = Path(__file__).resolve().parents[1]
    r = subprocess.run([sys.executable, "-c", code, str(tiny_dataset), str(tmp_path / "avx2")], env=env,
                       cwd=root, capture_output=True, text=True, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr[-2000:]
    losses, alignment, cycle = json.loads(r.stdout.splitlines()[-1])
    assert losses == pytest.approx(PINNED["dual-ae"][0], rel=REL, abs=1e-12)
    assert (alignment, cycle) == PINNED["dual-ae"][1:]
