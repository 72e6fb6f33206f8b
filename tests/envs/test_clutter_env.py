import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import dcbf_zoo  # noqa: F401  (registers dcbf/Clutter-v0)
from dcbf_zoo.sim import ActionError, SceneConfigError


def test_import_registers_the_env():
    assert "dcbf/Clutter-v0" in gym.registry


@pytest.mark.parametrize("n", [1, 4, 12])
def test_passes_gymnasiums_own_checker(n):
    env = gym.make("dcbf/Clutter-v0", n_objects=n)
    check_env(env.unwrapped, skip_render_check=True)


def test_spaces_and_observation_keys():
    env = gym.make("dcbf/Clutter-v0", n_objects=6)
    obs, info = env.reset(seed=0)
    assert set(obs) == {"robot", "goal", "objects", "object_sizes"}
    assert obs["robot"].shape == (2,) and obs["goal"].shape == (2,) and obs["objects"].shape == (6, 4)
    np.testing.assert_allclose(obs["object_sizes"], np.tile([0.05, 0.20], (6, 1)))
    assert env.action_space == gym.spaces.Box(-0.01, 0.01, (2,), np.float64)
    assert {"tilt_deg", "safe", "reached", "distance", "time"} <= set(info) and info["time"] == 0.0
    assert info["tilt_deg"].shape == (6,)


def test_the_observation_and_the_push_height_in_info_are_the_worlds_one_observation():
    env = gym.make("dcbf/Clutter-v0", n_objects=4)
    obs, info = env.reset(seed=3)
    for _ in range(3):
        world = env.unwrapped.world
        seen = world.observation(env.unwrapped.task.goal)
        assert set(seen) - set(obs) == {"push_height"}
        for key in obs:
            np.testing.assert_array_equal(obs[key], seen[key])
        assert info["push_height"] == seen["push_height"] == env.unwrapped.config.ee_height
        assert env.observation_space.contains(obs)
        obs, _, _, _, info = env.step(np.clip(obs["goal"] - obs["robot"], -0.01, 0.01))


def rollout(seed: int, steps: int = 40):
    env = gym.make("dcbf/Clutter-v0", n_objects=5)
    obs, _ = env.reset(seed=seed)
    trace = [obs["objects"]]
    for _ in range(steps):
        obs, reward, terminated, truncated, info = env.step(np.clip(obs["goal"] - obs["robot"], -0.01, 0.01))
        trace.append(obs["objects"])
    return np.array(trace), info


def test_same_seed_same_trajectory():
    a, info_a = rollout(11)
    b, info_b = rollout(11)
    c, _ = rollout(12)
    np.testing.assert_array_equal(a, b)
    assert info_a["distance"] == info_b["distance"]
    assert not np.array_equal(a[0], c[0])


def test_reaching_the_goal_terminates_and_tipping_is_reported():
    env = gym.make("dcbf/Clutter-v0", n_objects=10)
    for seed in range(6):
        obs, info = env.reset(seed=seed)
        terminated = truncated = False
        while not (terminated or truncated):
            obs, reward, terminated, truncated, info = env.step(np.clip(obs["goal"] - obs["robot"], -0.01, 0.01))
        assert terminated and info["reached"] and info["distance"] <= 0.02
        assert info["safe"] == bool(np.all(info["max_tilt_deg"] < 15.0))
        if not info["safe"]:
            return
    pytest.fail("going straight through 10 bottles never tipped one in 6 seeds")


def test_bad_actions_and_settings():
    env = gym.make("dcbf/Clutter-v0", n_objects=3)
    obs, _ = env.reset(seed=1)
    before = env.unwrapped.world.get_state()
    with pytest.raises(ActionError, match="not finite"):
        env.step(np.array([np.nan, 0.0]))
    np.testing.assert_array_equal(env.unwrapped.world.get_state(), before)
    _, _, _, _, info = env.step(np.array([0.01, 0.01]))  # a corner of the box: 1.41 cm, clipped to 1 cm
    assert np.linalg.norm(info["applied_action"]) == pytest.approx(0.01)
    with pytest.raises(SceneConfigError, match="n_objects=500 is out of range"):
        gym.make("dcbf/Clutter-v0", n_objects=500)


def test_a_bottle_count_given_twice_must_agree():
    from dcbf_zoo.envs.clutter import ClutterEnv
    from dcbf_zoo.sim import SceneConfig

    assert ClutterEnv().config.n_objects == 4
    assert ClutterEnv(n_objects=7).config.n_objects == 7
    assert ClutterEnv(config=SceneConfig(n_objects=6)).config.n_objects == 6
    assert ClutterEnv(n_objects=6, config=SceneConfig(n_objects=6)).config.n_objects == 6
    with pytest.raises(ValueError, match=r"n_objects=5.*n_objects=6.*give one of them"):
        ClutterEnv(n_objects=5, config=SceneConfig(n_objects=6))
