"""Meta-World through the adapter: collection with the scripted expert on the fixed and the random rig, the
renderer sized to the image, and the bad inputs (one line, exit 2, nothing written)."""

from __future__ import annotations

import importlib.util
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_harness import assert_refused, cli, snapshot

from tpil.errors import TpilError

# not importorskip: importing Meta-World imports MuJoCo, which fixes its OpenGL backend before tpil chose one
if importlib.util.find_spec("metaworld") is None:
    pytest.skip("Meta-World is in the dev extra: pip install -e '.[dev]'", allow_module_level=True)


def test_collect_reach_on_the_fixed_and_the_random_rig(tmp_path: Path) -> None:
    from tpil.data.dataset import open_dataset

    fixed, moving = tmp_path / "fixed.h5", tmp_path / "random.h5"
    r = cli("collect", "metaworld/reach-v3", "--trajectories", "1", "--size", "32", "--out", fixed,
            "--workers", "1", "--quiet")  # fmt: skip
    assert r.code == 0, r.err
    r = cli("collect", "metaworld/reach-v3", "--trajectories", "2", "--size", "32", "--out", moving, "--rig",
            "random", "--workers", "1", "--quiet")  # fmt: skip
    assert r.code == 0, r.err
    with open_dataset(fixed) as ds:
        assert ds.env_id == "tpil/metaworld-reach-v3" and ds.summary()["success_rate"] == 1.0
        cams = json.loads(ds.attrs["tpv_cameras"])
        assert [c["name"] for c in cams] == ["corner", "corner2", "corner3", "corner4", "topview"]
        t = ds["traj_0000"]
        assert t.tpv.shape[0] == 5 and t.fpv.shape[1:] == (32, 32, 3)
        assert t.length <= 150 and t.fpv[0].std() > 5  # a real image, not a blank buffer
        pos = t.state("observation")
        assert pos.shape == (t.length, 39)
    with open_dataset(moving) as ds:
        a, b = ds["traj_0000"], ds["traj_0001"]
        ca, cb = (json.loads(x.attrs["tpv_cameras"]) for x in (a, b))
        assert len(ca) == 9 and ca[0]["azimuth"] != cb[0]["azimuth"]  # drawn per trajectory
        # camera k's azimuth lies in the k-th of 9 sectors of the circle
        for k, c in enumerate(ca):
            assert -180 + 40 * k <= c["azimuth"] <= -180 + 40 * (k + 1)


def test_same_seed_same_positions_and_the_goal_moves_between_seeds() -> None:
    import gymnasium as gym

    from tpil.envs import resolve

    env = gym.make(resolve("metaworld/reach-v3"), image_size=16).unwrapped
    goals = []
    for seed in (0, 0, 1):
        env.reset(seed=seed)
        goals.append(np.asarray(env.inner._target_pos).copy())
    env.close()
    np.testing.assert_array_equal(goals[0], goals[1])
    assert np.linalg.norm(goals[0] - goals[2]) > 1e-3


def test_the_renderer_is_sized_to_the_image_without_multisampling() -> None:
    import gymnasium as gym

    from tpil.envs import resolve

    env = gym.make(resolve("metaworld/drawer-open-v3"), image_size=24).unwrapped
    env.reset(seed=0)
    assert env.render_fpv().shape == (24, 24, 3) and env.render_tpv([4]).shape == (1, 24, 24, 3)
    r = env.cams._renderers[(-1, 24)]
    assert (r.width, r.height) == (24, 24) and env.cams.model.vis.quality.offsamples == 0
    env.close()


def test_a_sphere_is_outside_the_view_only_when_wholly_beyond_a_plane() -> None:
    from types import SimpleNamespace

    from tpil.envs.metaworld.culling import outside_view

    # at the origin looking along +y, up +z (so right is +x); 90 degrees high, 2:1 wide (half-width slope 2)
    cam = SimpleNamespace(pos=[0, 0, 0], forward=[0, 1, 0], up=[0, 0, 1], frustum_near=0.1, frustum_top=0.1,
                          frustum_bottom=-0.1, frustum_center=0.0, frustum_width=0.0)  # fmt: skip
    centres = np.array([
        [0, 5, 0],  # straight ahead
        [0, -1, 0],  # behind, radius 0.5: outside
        [0, -1, 0],  # behind, radius 2 (reaches past the near plane at y 0.1): kept
        [0, 1, 1.5],  # above the top plane z = y: its distance (1.5 - 1) / sqrt(2) = 0.354
        [0, 1, 1.5],  # the same with radius 0.36: it touches the view
        [2.5, 1, 0],  # beyond the right plane x = 2y at (2.5 - 2) / sqrt(5) = 0.224 (radius 0.2)
        [1.5, 1, 0],  # inside the wide image's side plane although beyond the top's slope
        [0, -3, 0],  # behind with radius 0: a plane, never culled
    ], float)  # fmt: skip
    radii = np.array([0.1, 0.5, 2.0, 0.35, 0.36, 0.2, 0.1, 0.0])
    got = outside_view(centres, radii, cam, aspect=2.0)
    np.testing.assert_array_equal(got, [False, True, False, True, False, True, False, False])


def test_culling_the_scene_leaves_every_camera_image_the_same() -> None:
    import gymnasium as gym

    from tpil.envs import resolve

    env = gym.make(resolve("metaworld/drawer-open-v3"), image_size=32).unwrapped
    env.reset(seed=3)
    rng, dropped = np.random.default_rng(0), []
    for t in range(24):
        env.step(rng.uniform(-1, 1, 4).astype(np.float32))
        if t % 6:
            continue
        images, counts = [], []
        for cull in (True, False):
            env.cams.cull = cull
            images.append((env.render_fpv(), env.render_tpv(list(range(5)))))
            counts.append([r.scene.ngeom for r in env.cams._renderers.values()])
        np.testing.assert_array_equal(images[0][0], images[1][0])
        np.testing.assert_array_equal(images[0][1], images[1][1])
        dropped.append(np.subtract(counts[1], counts[0]))
    env.close()
    # the wrist camera's view leaves out the arm behind it (its links, pedestal and head: 11 geoms); the
    # five fixed cameras film the table and keep all but a geom or so at an image's edge
    assert all(d[0] >= 10 and d[1:].max() <= 1 for d in dropped) and len(dropped[0]) == 6


def test_bad_meta_world_inputs_are_one_line_and_write_nothing(tmp_path: Path) -> None:
    before = snapshot(tmp_path)
    out = tmp_path / "x.h5"
    assert_refused(
        cli("collect", "metaworld/reach-v9", "--out", out), "ENV", "no task 'reach-v9'", "reach-v3"
    )
    assert_refused(cli("collect", "metaworld/reach-v3", "--rig", "corner,cornerX", "--out", out),
                   "--rig", "no fixed camera 'cornerX'", "corner2")  # fmt: skip
    assert_refused(cli("collect", "metaworld/reach-v3", "--rig", "gripperPOV", "--out", out), "--rig")
    assert_refused(cli("collect", "metaworld/reach-v3", "--size", "1024", "--out", out), "--size")
    assert snapshot(tmp_path) == before


def _fresh(code: str, **env: str) -> subprocess.CompletedProcess[str]:
    """``code`` in a new interpreter whose environment is a user's: no GL settings but ``env``'s."""
    user = {
        k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "EGL_PLATFORM")
    }
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120,
                          env={**user, **env})  # fmt: skip


def test_no_gl_backend_and_no_meta_world_are_one_line(tmp_path: Path) -> None:
    run = ("from tpil.cli import entry; import sys; "
           "sys.argv = ['tpil', 'collect', 'metaworld/reach-v3', '--out', {!r}]; entry()")  # fmt: skip
    out = str(tmp_path / "x.h5")
    r = _fresh(run.format(out), MUJOCO_GL="osmesa")  # OSMesa is not installed here
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "MUJOCO_GL=osmesa: no working OpenGL backend" in r.stderr and "Traceback" not in r.stderr
    hide = ("import importlib.util as u; f = u.find_spec; "
            "u.find_spec = lambda n, *a: None if n == 'metaworld' else f(n, *a); ")  # fmt: skip
    r = _fresh(hide + run.format(out))
    assert r.returncode == 2 and "install tpil[metaworld]" in r.stderr and "Traceback" not in r.stderr, (
        r.stderr
    )
    assert not any(tmp_path.iterdir())


def test_reproduce_takes_an_adapted_env_for_the_representation_tables() -> None:
    from tpil.reproduce.command import ReproduceConfig
    from tpil.reproduce.representation import table_rows

    cfg = ReproduceConfig(table="1", env="metaworld/reach-v3", rows=("multiview_TCN", "ours_8d_v"))
    assert cfg.data_path == "data/metaworld/reach-v3.h5" and cfg.out_dir == "results/metaworld/reach-v3"
    assert [slug for slug, _ in table_rows("1", cfg.rows).values()] == ["multiview_TCN", "ours_8d_v"]
    with pytest.raises(TpilError, match="only tables 1, 2 and demos"):
        ReproduceConfig(table="3", env="metaworld/reach-v3")
    with pytest.raises(TpilError, match="--env must be one of panda, blockworld or an adapted env"):
        ReproduceConfig(table="1", env="nowhere")
    with pytest.raises(TpilError, match=r"--rows: unknown \['ours_9d_v'\]"):
        ReproduceConfig(table="1", env="metaworld/reach-v3", rows=("ours_9d_v",))


def test_ppo_discount_of_an_adapted_env_not_yet_registered_in_this_process() -> None:
    # A run records "tpil/metaworld-TASK"; imitate and reward-check read its discount before anything in
    # the process has registered the adapter (a bug once gave Panda's 0.95 to Meta-World's 150 steps).
    import tpil.envs as envs
    from tpil.rl.config import env_gamma

    envs.ADAPTERS.pop("tpil/metaworld-drawer-close-v3", None)
    assert env_gamma("tpil/metaworld-drawer-close-v3") == 0.99
    assert env_gamma("tpil/metaworld-drawer-close-v3", 0.9) == 0.9


def test_imitation_on_meta_world_defaults_to_the_ladders_learner_settings() -> None:
    """PPO solved drawer-open-v3 from the env's reward on h+proprio at the action repeat 3, seeing its last
    4 observations, its Gaussian starting at std 1 (BENCHMARKS, "The learner's ladder"); a flag given still
    wins, the privileged state keeps one observation, and tpil's own envs keep theirs."""
    import tpil.envs as envs
    from tpil.rl.presets import env_action_repeat, env_frame_stack, env_log_std_init, env_obs

    envs.ADAPTERS.pop("tpil/metaworld-drawer-close-v3", None)  # read before anything registered it
    assert env_obs("tpil/metaworld-drawer-close-v3") == "h+proprio"
    assert env_action_repeat("tpil/metaworld-drawer-close-v3") == 3
    assert env_action_repeat("tpil/metaworld-drawer-close-v3", 1) == 1
    assert env_obs("tpil/metaworld-drawer-close-v3", "h") == "h"
    assert (env_obs("tpil/PandaPick-v0"), env_action_repeat("tpil/PandaPick-v0")) == ("h", 1)
    mw = "tpil/metaworld-drawer-close-v3"
    assert (env_frame_stack(mw, "h+proprio"), env_frame_stack(mw, "h"), env_log_std_init(mw)) == (4, 4, 0.0)
    assert (env_frame_stack(mw, "state"), env_frame_stack(mw, "h+proprio", 1), env_log_std_init(mw, -1)) == (
        1,
        1,
        -1.0,
    )
    assert (env_frame_stack("tpil/PandaPick-v0", "h"), env_log_std_init("tpil/BlockWorldReach-v0")) == (
        1,
        -1.0,
    )


def test_proprio_is_the_hand_and_the_gripper_of_meta_worlds_own_observation() -> None:
    import tpil.envs as envs

    env = envs.make("metaworld/drawer-open-v3", observation="state")
    try:
        obs, info = env.reset(seed=3)
        np.testing.assert_allclose(info["proprio"], obs[:4])
        obs, _, _, _, info = env.step(np.array([1.0, 0.0, 0.0, 1.0], np.float32))  # right, gripper closing
        np.testing.assert_allclose(info["proprio"], obs[:4])
        assert info["proprio"][3] < 1.0 and info["proprio"].dtype == np.float32
    finally:
        env.close()
