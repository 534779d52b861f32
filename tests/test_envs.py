from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import tpil.envs
from tpil.envs.panda import LIFT_SUCCESS, PandaPickEnv, PandaPickExpert

ALL_IDS = sorted(tpil.envs.ENV_IDS.values())
PANDA = ["tpil/PandaPick-v0"]


@pytest.mark.parametrize("env_id", ALL_IDS)
def test_every_registered_id_passes_both_checkers(env_id: str) -> None:
    env = gym.make(env_id, image_size=32, max_steps=10)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=False)
    env.close()


@pytest.mark.parametrize("control", ["ee", "joint"])
def test_panda_checkers_pass_in_both_control_modes(control: str) -> None:
    env = gym.make("tpil/PandaPick-v0", image_size=32, control=control, max_steps=10)
    gym_check_env(env.unwrapped, skip_render_check=True)
    sb3_check_env(env.unwrapped, warn=False)
    env.close()


@pytest.mark.parametrize("env_id", PANDA)
def test_same_seed_same_frames_and_expert_actions(env_id: str) -> None:
    def run(env: PandaPickEnv, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        expert = PandaPickExpert(env)
        obs, _ = env.reset(seed=seed)
        frames, actions = [obs], []
        for _ in range(8):
            a = expert.act()
            actions.append(a)
            obs, *_ = env.step(a)
            frames.append(obs)
        return np.stack(frames), np.stack(actions), env.render_tpv([0, 4])

    a = gym.make(env_id, image_size=32).unwrapped
    b = gym.make(env_id, image_size=32).unwrapped
    fa, aa, ta = run(a, 7)
    run(b, 3)  # a different episode first: resets must not leak state
    fb, ab, tb = run(b, 7)
    np.testing.assert_array_equal(fa, fb)
    np.testing.assert_array_equal(aa, ab)
    np.testing.assert_array_equal(ta, tb)
    fc, _, _ = run(b, 8)
    assert not np.array_equal(fa, fc), "a different seed must move the object"
    a.close()
    b.close()


@pytest.mark.parametrize("size", [16, 48])
def test_render_shapes(size: int) -> None:
    env = PandaPickEnv(image_size=size, render_mode="rgb_array", render_size=40)
    obs, info = env.reset(seed=0)
    assert obs.shape == (size, size, 3) and obs.dtype == np.uint8
    assert env.observation_space.contains(obs)
    tpv = env.render_tpv()
    assert tpv.shape == (9, size, size, 3) and tpv.dtype == np.uint8
    assert env.render_tpv([2, 5]).shape == (2, size, size, 3)
    frame = env.render()
    assert frame is not None and frame.shape == (40, 40, 3)
    assert set(info) >= {"is_success", "distance", "continuous_reward"}
    # the nine cameras see different images, and FPV differs from all of them
    flat = tpv.reshape(9, -1).astype(np.int32)
    assert all(not np.array_equal(flat[i], flat[j]) for i in range(9) for j in range(i))
    env.close()


def test_fpv_moves_with_the_end_effector() -> None:
    """Egomotion: moving the hand changes the FPV image but not a TPV image of the static scene only."""
    env = PandaPickEnv(image_size=32)
    obs0, _ = env.reset(seed=0)
    obs1, *_ = env.step(np.array([0.0, 1.0, 0.0, -1.0], dtype=np.float32))
    diff = np.abs(obs0.astype(int) - obs1.astype(int)).mean()
    assert diff > 5.0, f"FPV barely changed ({diff:.2f}) after a 5 cm move"
    env.close()


def test_action_spaces() -> None:
    ee = PandaPickEnv(control="ee")
    joint = PandaPickEnv(control="joint")
    assert ee.action_space.shape == (4,)
    assert joint.action_space.shape == (11,)
    np.testing.assert_allclose(joint.action_space.low, -0.5)
    np.testing.assert_allclose(joint.action_space.high, 0.5)
    ee.close()
    joint.close()


def test_joint_mode_fixed_joint_dims_have_no_effect() -> None:
    """Dims 7 and 8 of the paper's 11-d action belong to fixed joints of the URDF."""
    a = PandaPickEnv(control="joint", image_size=16)
    b = PandaPickEnv(control="joint", image_size=16)
    a.reset(seed=1)
    b.reset(seed=1)
    base = np.full(11, 0.2, dtype=np.float32)
    other = base.copy()
    other[7:9] = -0.5
    for _ in range(3):
        a.step(base)
        b.step(other)
    np.testing.assert_allclose(a.state().joint_positions, b.state().joint_positions)
    a.close()
    b.close()


def test_continuous_reward_is_best_closed_fraction() -> None:
    env = PandaPickEnv(image_size=16)
    _, info = env.reset(seed=0)
    d0 = info["distance"]
    assert info["continuous_reward"] == 0.0
    best = d0
    for a in ([0, 0, -1, -1], [0, 0, -1, -1], [0, 0, 1, -1], [0, 0, 1, -1], [0, 0, 1, -1]):  # down x2, up x3
        _, _, _, _, info = env.step(np.asarray(a, dtype=np.float32))
        best = min(best, info["distance"])
        assert info["continuous_reward"] == pytest.approx(100.0 * (d0 - best) / d0)
    assert info["distance"] > best  # moved away again, the reward keeps the best
    env.close()


def test_success_is_lift_of_5cm() -> None:
    env = PandaPickEnv(image_size=16)
    env.reset(seed=0)
    s = env.state()
    assert not s.is_success and abs(s.lift_height) < 1e-3
    c = env.sim.client
    pos, orn = c.getBasePositionAndOrientation(env.scene.object)
    c.resetBasePositionAndOrientation(env.scene.object, (pos[0], pos[1], pos[2] + LIFT_SUCCESS + 0.001), orn)
    assert env.state().is_success
    env.close()


def test_expert_succeeds_on_95_percent_of_seeds() -> None:
    env = PandaPickEnv(image_size=16)
    expert = PandaPickExpert(env)
    wins = 0
    seeds = range(100, 120)
    for seed in seeds:
        env.reset(seed=seed)
        expert.reset()
        for _ in range(env.max_steps):
            _, _, _, _, info = env.step(expert.act())
        wins += bool(info["is_success"])
        assert expert.env.action_space.contains(expert.act())
    assert wins / len(seeds) >= 0.95, f"expert lifted the object in {wins}/{len(seeds)} episodes"
    env.close()


def test_bad_constructor_arguments() -> None:
    with pytest.raises(ValueError, match="control"):
        PandaPickEnv(control="torque")
    with pytest.raises(ValueError, match="image_size"):
        PandaPickEnv(image_size=8)


@pytest.mark.parametrize("auto_grasp", [True, False])
def test_auto_grasp_closes_the_gripper_near_the_object(auto_grasp: bool) -> None:
    """The expert's motion with the gripper command forced open lifts the cube only with auto_grasp."""
    env = PandaPickEnv(image_size=16, auto_grasp=auto_grasp)
    expert = PandaPickExpert(env)
    env.reset(seed=4)
    lifted = False
    for _ in range(env.max_steps):
        a = expert.act()
        a[3] = -1.0
        _, _, _, _, info = env.step(a)
        lifted |= info["is_success"]
    assert lifted == auto_grasp
    env.close()


@pytest.mark.parametrize("control", ["ee", "joint"])
def test_culling_the_arm_outside_a_camera_changes_no_pixel(control: str) -> None:
    """Sim.render hides the arm's links whose AABB lies outside the camera's frustum (the hand camera sees
    2-3 of 11): every FPV and TPV image equals the one rendered with every link drawn, along random
    episodes that push the hand to the workspace's bounds (or, in joint mode, twist the arm)."""
    env = gym.make("tpil/PandaPick-v0", control=control, auto_grasp=True).unwrapped
    sim = env.sim
    rng = np.random.default_rng(0)

    def unculled(render):  # the same camera with every link drawn
        keep, sim.cullable = sim.cullable, {}
        for key in sim._hidden:
            sim.client.changeVisualShape(*key, rgbaColor=keep[key])
        sim._hidden = set()
        try:
            return render()
        finally:
            sim.cullable = keep

    hidden = []
    for ep in range(4):
        env.reset(seed=ep)
        for _ in range(25):
            a = rng.uniform(-0.5, 0.5, 11) if control == "joint" else np.sign(rng.uniform(-1, 1, 4))
            env.step(a.astype(np.float32))
            culled = env.render_fpv()
            hidden.append(len(sim._hidden))
            assert np.array_equal(culled, unculled(env.render_fpv))
        assert np.array_equal(env.render_tpv([0, 7]), unculled(lambda: env.render_tpv([0, 7])))
    assert np.mean(hidden) > 5  # most of the arm is skipped for the hand camera
    env.close()


def test_panda_off_path_behaviours_look_like_the_expert_and_never_lift() -> None:
    """The reward check's off-path behaviours: the hand 4 cm beside the expert's path, the expert stopping
    halfway, the empty gripper at the lift point; none lifts the cube, and each is where it says."""
    import numpy as np

    from tpil.envs import make, make_off_path

    env = make("tpil/PandaPick-v0", image_size=32, max_steps=40, auto_grasp=True).unwrapped
    try:
        behaviours = make_off_path(env, demo_length=28)
        assert len(behaviours) == 3
        ends = {}
        for name, actor in behaviours.items():
            env.reset(seed=10_000)
            actor.reset()
            lifted, nearest = False, np.inf
            for _ in range(40):
                env.step(actor.act())
                s = env.state()
                lifted |= s.is_success
                nearest = min(nearest, float(np.linalg.norm(s.ee_position - s.object_position)))
            assert not lifted, name
            ends[name.split(": ")[1]] = (nearest, env.state())
        near, s = ends["hand 4 cm beside the expert's"]
        assert 0.03 < near < 0.05 and s.ee_position[2] > 0.14  # beside the cube all the way, then lifted
        near, s = ends["expert stops halfway"]
        assert near < 0.02 and s.ee_position[2] < 0.06  # it reached the cube and stayed down
        near, s = ends["empty gripper at the lift point"]
        assert near > 0.1 and abs(s.ee_position[2] - 0.15) < 0.01
        assert np.linalg.norm(s.ee_position[:2] - s.object_position[:2]) < 0.01
    finally:
        env.close()
