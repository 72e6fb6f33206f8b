"""dcbf/PandaClutter-v0: Clutter-v0's surface with a Panda, and the zoo's filters on it unchanged."""

import gymnasium as gym
import numpy as np
from gymnasium.utils.env_checker import check_env

import dcbf_zoo  # noqa: F401  (registers the envs)
from dcbf_zoo.control.base import step_towards
from dcbf_zoo.envs.panda_clutter import END_EFFECTOR
from dcbf_zoo.runtime.mujoco_filter import MujocoSafetyFilter
from dcbf_zoo.runtime.wrappers import SafetyFilterWrapper
from toy_barriers import DiscBarrier


def test_passes_gymnasiums_own_checker():
    check_env(gym.make("dcbf/PandaClutter-v0", n_objects=3).unwrapped, skip_render_check=True)


def test_observation_and_info_extend_the_sphere_envs():
    sphere, panda = gym.make("dcbf/Clutter-v0", n_objects=3), gym.make("dcbf/PandaClutter-v0", n_objects=3)
    obs_s, info_s = sphere.reset(seed=2)
    obs_p, info_p = panda.reset(seed=2)
    assert set(obs_p) == set(obs_s) | {"joint_positions", "joint_velocities"}
    np.testing.assert_allclose(obs_p["goal"], obs_s["goal"])
    np.testing.assert_allclose(obs_p["robot"], obs_s["robot"], atol=1e-3)  # the same task
    _, _, _, _, step_s = sphere.step(np.array([0.01, 0.0]))
    _, _, _, _, step_p = panda.step(np.array([0.01, 0.0]))
    assert set(step_s) <= set(step_p)
    assert {"arm_contact", "tracking_error", "commanded_robot", "arm_contact_steps", "tracking_error_median"} <= set(step_p)
    assert step_p["arm_contact_steps"] == 0 and step_p["tracking_error"] < 8e-3  # from rest: the worst step


def test_the_zoos_filters_run_on_it_unchanged():
    barrier = DiscBarrier(clearance=0.12)
    env = SafetyFilterWrapper(gym.make("dcbf/PandaClutter-v0", n_objects=4), barrier)
    obs, info = env.reset(seed=1)
    for _ in range(5):
        obs, _, _, _, info = env.step(step_towards(obs["robot"], obs["goal"], 0.01))
    assert "filter" in info and np.isfinite(obs["robot"]).all()

    bare = gym.make("dcbf/PandaClutter-v0", n_objects=4).unwrapped
    obs, _ = bare.reset(seed=1)
    safety = MujocoSafetyFilter(barrier, bare.world.model, bare.world.data, end_effector=END_EFFECTOR, objects="bottle_")
    np.testing.assert_allclose(safety.robot_xy(), obs["robot"])
    np.testing.assert_allclose(safety.object_states(), obs["objects"])
    assert abs(safety.push_height() - bare.config.ee_height) < 2e-3
    u, _ = safety.filter(step_towards(obs["robot"], obs["goal"], 0.01))
    bare.step(u)

