"""The imitation loop's speed work keeps its results: codes encoded in the workers equal the main
process's, workers forked from the fork server build the same envs, the cached PyBullet client calls the
same functions, and the plateau stop counts evaluations as documented."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest

from tpil.envs.sim import Sim
from tpil.errors import TpilError
from tpil.rl.config import ImitateConfig
from tpil.rl.stops import Plateau

ENV = "tpil/PandaPick-v0"


def test_the_cached_client_binds_each_function_once_to_its_own_client() -> None:
    a, b = Sim(), Sim()
    try:
        a.create_box((0.1, 0.1, 0.1), (0, 0, 0), (1, 0, 0, 1))
        assert a.client.getNumBodies() == 1 and b.client.getNumBodies() == 0  # each its own world
        assert "getNumBodies" in vars(a.client)  # found in the instance from now on
        bound = vars(a.client)["getNumBodies"]
        assert bound.keywords == {"physicsClientId": a.client._client}
        assert a.client.getNumBodies is bound
    finally:
        a.close()
        b.close()
    assert "disconnect" not in vars(a.client)  # a later disconnect still marks the client closed


def test_plateau_counts_evaluations_without_a_gain_above_delta() -> None:
    p = Plateau(patience=3, delta=1.0)
    # -30 sets the anchor; -29.5 and -29.2 gain less than 1; -28.9 gains 1.1 (new anchor); then three flat
    returns = [-30.0, -29.5, -29.2, -28.9, -28.5, -29.0, -28.0]
    assert [p.update(r) for r in returns] == [False, False, False, False, False, False, True]
    assert p.anchor == -28.9
    assert not Plateau(patience=1, delta=0.0).update(-5.0)  # the first evaluation never stops a run
    with pytest.raises(TpilError, match="--stop-on-plateau"):
        ImitateConfig(run="r", stop_on_plateau=-1)


def test_plateau_delta_is_a_share_of_the_checks_gap() -> None:
    from tpil.rl.stops import PLATEAU_SHARE, plateau_delta

    check = {"learned_return": {"expert": -18.0, "random": -38.0}}
    assert plateau_delta(check) == pytest.approx(PLATEAU_SHARE * 20.0)
    assert plateau_delta(None) == 0.0


@pytest.fixture(scope="module")
def tiny_run(tiny_dataset: Path, tmp_path_factory: pytest.TempPathFactory) -> Path:
    from tpil.train import TrainConfig, train

    run = tmp_path_factory.mktemp("speed") / "rep"
    train(TrainConfig(data=str(tiny_dataset), out=str(run), steps=2, k=4, xi=2, groups=2, h_groups=2,
                      h_views=2, width=4), progress=False)  # fmt: skip
    return run


def test_workers_send_the_codes_the_main_process_would_compute(tiny_run: Path) -> None:
    """Two fork-server workers with the encoder (``--encode workers``) against the same seeded envs in
    this process, encoded here in one batch: the same codes to float rounding, resets included."""
    from tpil.rl.demo import Encoders
    from tpil.rl.envs import env_kwargs, make_vec_env, start_method

    assert start_method() == "forkserver"  # Linux: workers start from the preloaded server
    enc = Encoders(str(tiny_run))
    kw = env_kwargs(ENV)
    coded = make_vec_env(ENV, enc.size, 5, 2, 7, "subproc", kw, encoder_run=str(tiny_run))
    frames = make_vec_env(ENV, enc.size, 5, 2, 7, "dummy", kw)
    try:
        assert coded.observation_space.shape == (enc.h_dim,)
        np.testing.assert_allclose(coded.reset(), enc.fpv(frames.reset()), atol=1e-5)
        rng = np.random.default_rng(0)
        for _ in range(7):  # past one 5-step episode: the auto-reset's first code and the terminal one
            a = rng.uniform(-1, 1, (2, 4)).astype(np.float32)
            h, _, done_h, info_h = coded.step(a)
            f, _, done_f, info_f = frames.step(a)
            np.testing.assert_array_equal(done_h, done_f)
            np.testing.assert_allclose(h, enc.fpv(f), atol=1e-5)
            for i in np.flatnonzero(done_h):
                np.testing.assert_allclose(
                    info_h[i]["terminal_observation"],
                    enc.fpv(info_f[i]["terminal_observation"][None])[0],
                    atol=1e-5,
                )
    finally:
        coded.close()
        frames.close()


def test_auto_encodes_in_the_main_process_unless_every_worker_has_a_core(monkeypatch: pytest.MonkeyPatch
                                                                        ) -> None:  # fmt: skip
    import tpil.rl.envs as envs

    cfg = ImitateConfig(run="r", n_envs=8, vec="subproc", device="cpu")
    monkeypatch.setattr(envs, "available_cores", lambda: 2)
    assert not envs.encode_in_workers(cfg)
    monkeypatch.setattr(envs, "available_cores", lambda: 16)
    assert envs.encode_in_workers(cfg)
    assert not envs.encode_in_workers(ImitateConfig(run="r", n_envs=8, vec="dummy", encode="workers"))
    assert envs.encode_in_workers(ImitateConfig(run="r", n_envs=8, vec="subproc", encode="workers"))
    with pytest.raises(TpilError, match="--encode"):
        ImitateConfig(run="r", encode="gpu")


def test_grouped_workers_give_what_one_process_gives(tiny_run: Path) -> None:
    """5 envs in 2 grouped workers (2 + 3) against SB3's DummyVecEnv of the same seeded envs: the same
    frames, rewards, dones, infos and reset infos bit for bit; with the encoder, the codes of those frames
    (terminal ones included) to float rounding."""
    from stable_baselines3.common.vec_env import DummyVecEnv

    from tpil.rl.demo import Encoders
    from tpil.rl.envs import _env_fn, env_kwargs, start_method
    from tpil.rl.grouped import GroupedVecEnv

    enc = Encoders(str(tiny_run))
    fns = [_env_fn(ENV, enc.size, 4, 3 + i, env_kwargs(ENV)) for i in range(5)]
    one = DummyVecEnv(fns)
    frames = GroupedVecEnv(fns, 2, None, start_method())
    coded = GroupedVecEnv(fns, 2, str(tiny_run), start_method())
    try:
        assert [s.stop - s.start for s in frames.slices] == [2, 3] and coded.observation_space.shape == (16,)
        for v in (one, frames, coded):
            v.seed(11)
        o, f, h = one.reset(), frames.reset(), coded.reset()
        np.testing.assert_array_equal(f, o)
        np.testing.assert_allclose(h, enc.fpv(o), atol=1e-5)
        assert same_infos(frames.reset_infos, one.reset_infos)
        rng = np.random.default_rng(1)
        for _ in range(6):  # past one 4-step episode
            a = rng.uniform(-1, 1, (5, 4)).astype(np.float32)
            o, r, d, i = one.step(a)
            f, rf, df, i_f = frames.step(a)
            h, _, _, ih = coded.step(a)
            np.testing.assert_array_equal(f, o)
            np.testing.assert_array_equal(rf, r)
            np.testing.assert_array_equal(df, d)
            np.testing.assert_allclose(h, enc.fpv(o), atol=1e-5)
            for k in np.flatnonzero(d):
                np.testing.assert_array_equal(i_f[k]["terminal_observation"], i[k]["terminal_observation"])
                np.testing.assert_allclose(
                    ih[k]["terminal_observation"], enc.fpv(i[k]["terminal_observation"][None])[0], atol=1e-5
                )
            assert same_infos(i_f, i) and same_infos(frames.reset_infos, one.reset_infos)
        assert frames.get_attr("max_steps", [4]) == [4] and len(frames.env_is_wrapped(gym.Wrapper)) == 5
    finally:
        for v in (one, frames, coded):
            v.close()


def test_grouped_workers_close_after_a_step_cut_short(tiny_run: Path) -> None:
    """Ctrl-C or SIGTERM inside ``step_wait`` after the first worker's reply was read and before the
    second's: ``close`` must not wait for a reply already read (it hung there), and ends every worker."""
    import threading

    from tpil.rl.demo import Encoders
    from tpil.rl.envs import _env_fn, env_kwargs, start_method
    from tpil.rl.grouped import GroupedVecEnv

    size = Encoders(str(tiny_run)).size
    venv = GroupedVecEnv(
        [_env_fn(ENV, size, 4, i, env_kwargs(ENV)) for i in range(4)], 2, None, start_method()
    )
    venv.reset()
    venv.step_async(np.zeros((4, 4), np.float32))
    venv.remotes[0].recv()  # step_wait read the first worker's reply, then the signal came
    closing = threading.Thread(target=venv.close, daemon=True)
    closing.start()
    closing.join(60)
    assert not closing.is_alive(), "close() waited for a reply that had been read"
    assert venv.closed and not any(p.is_alive() for p in venv.processes)


def same_infos(a: list[dict], b: list[dict]) -> bool:  # type: ignore[type-arg]
    """Equal info dicts, arrays compared by value."""
    return len(a) == len(b) and all(
        x.keys() == y.keys() and all(np.array_equal(x[k], y[k]) for k in x) for x, y in zip(a, b, strict=True)
    )


def test_the_selection_names_its_step_and_the_stops_say_why() -> None:
    from tpil.rl.stops import Stops, selected, selected_step

    sel = {"best": {"step": 40, "success_rate": 0.9}, "last": {"step": 100, "success_rate": 0.7}}
    last = selected(sel, "last")
    assert last == {"success_rate": 0.7, "select": "last", "selected_step": 100}  # not the best's step
    assert selected_step(last) == 100 and selected_step({"best_step": 40}) == 40  # older results
    # the exploit bound: expert -20 + half of its gap to random -40 = -10
    check = {"learned_return": {"expert": -20.0, "random": -40.0}}
    cfg = type("Cfg", (), {"stop_on_exploit": True, "stop_on_plateau": 2})()
    s = Stops.of(cfg, check, last_try=True)
    assert s.stop_above == -10.0 and s.delta == pytest.approx(0.4)  # 2% of the gap of 20
    assert s.at_evaluation(10, -12.0) is None  # the first evaluation sets the plateau's anchor
    exploit = {"reason": "exploit", "step": 20, "learned_return": -9.0, "bound": -10.0}
    assert s.at_evaluation(20, -9.0) == exploit
    assert s.at_evaluation(30, -11.9) is None  # +0.1 over -12: no gain, 1 of 2
    assert s.at_evaluation(40, -11.8)["reason"] == "plateau"  # type: ignore[index]
    assert not s.abandons({"reason": "exploit"})  # the last try always finishes
    plain = type("Cfg", (), {"stop_on_exploit": False, "stop_on_plateau": 0})()
    auto = Stops.of(plain, check, last_try=False)
    assert auto.stop_above == -10.0 and auto.abandons({"reason": "exploit"})
    assert not auto.abandons({"reason": "plateau"}) and not auto.abandons(None)
