"""Pinned numbers: a 20-step training run of each model and its evaluation, recorded before the code
was reorganised (issue 10). A refactor that changes a seed, an order of operations or a default fails here.

The first steps are pinned to 1e-5: they agree across CPUs. Later steps drift with the CPU's kernels (an
AVX-512 machine and an AVX2 one part at step 6 of the dual AE, by 0.3% at most over 20 steps, and its cycle
error moves by one frame in 36), so the rest of the run is pinned to 2% and the evaluation to two frames.
They are fp32 NCHW numbers: ``auto`` picks bf16 and channels-last on CPUs with native bf16, so the
test names both."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tpil.evaluate import evaluate_run
from tpil.train import TrainConfig, train

EXACT_STEPS = 5  # steps that agree to 1e-5 on every CPU measured

PINNED = {
    "dual-ae": (
        [
            4.5408830642700195,
            3.3544652462005615,
            2.814350128173828,
            3.1853508949279785,
            4.092315196990967,
            2.834510564804077,
            3.0333492755889893,
            2.7196221351623535,
            2.617288827896118,
            2.1581718921661377,
            2.554166078567505,
            1.8548048734664917,
            3.2696828842163086,
            1.525111198425293,
            1.3348721265792847,
            3.3975906372070312,
            2.1734530925750732,
            1.945389747619629,
            1.6042683124542236,
            1.913907766342163,
        ],
        0.125,
        0.6944444444444445,
    ),
    "tcn-multi": (
        [
            0.8957475423812866,
            0.3898521661758423,
            0.47702136635780334,
            0.39105135202407837,
            0.4348909258842468,
            0.43577635288238525,
            0.453152596950531,
            0.40287530422210693,
            0.37849053740501404,
            0.365273654460907,
            0.36691737174987793,
            0.36263635754585266,
            0.3642213046550751,
            0.3457046151161194,
            0.3534494936466217,
            0.33920520544052124,
            0.34184005856513977,
            0.3492487072944641,
            0.32605013251304626,
            0.3174745738506317,
        ],
        0.19675925925925927,
        0.8333333333333334,
    ),
    "tcn-single": (
        [
            0.10601815581321716,
            0.02539660595357418,
            0.00554930092766881,
            0.0,
            0.005685470532625914,
            0.0018668906996026635,
            0.0,
            0.0,
            0.0,
            0.029859624803066254,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0004514895845204592,
            0.00018411129713058472,
            0.006847006734460592,
            0.0004162409750279039,
            0.0,
        ],
        0.27314814814814814,
        0.8888888888888888,
    ),
}


@pytest.mark.parametrize("model", sorted(PINNED))
def test_pinned_loss_sequence_and_alignment(tiny_dataset: Path, tmp_path: Path, model: str) -> None:
    losses, alignment, cycle = PINNED[model]
    cfg = TrainConfig(
        data=str(tiny_dataset), out=str(tmp_path / model), model=model, v_dim=8 if model == "dual-ae" else 0,
        steps=20, k=8, groups=2, h_groups=2, h_views=2, eval_every=10, ckpt_every=20, threads=1,
        precision="fp32", channels_last="off",  # the path the numbers were pinned on, on any CPU
    )  # fmt: skip
    train(cfg, progress=False)
    recorded = json.loads((tmp_path / model / "train_summary.json").read_text())["loss_history"]
    assert recorded[:EXACT_STEPS] == pytest.approx(losses[:EXACT_STEPS], rel=1e-5, abs=1e-7)
    assert recorded == pytest.approx(losses, rel=2e-2, abs=1e-3)
    ev = evaluate_run(tmp_path / model)
    assert ev["alignment_error"] == pytest.approx(alignment, abs=0.06)
    assert ev["cycle_error"] == pytest.approx(cycle, abs=0.06)
