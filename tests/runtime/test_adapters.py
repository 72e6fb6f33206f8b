import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from toy_barriers import DiscBarrier

import dcbf_zoo
from dcbf_zoo.runtime import SafetyFilter, SafetyFilterWrapper
from dcbf_zoo.runtime.mujoco_filter import ModelReadWarning, MujocoSafetyFilter
from dcbf_zoo.runtime.oracle import PhysicsOracleFilter
from dcbf_zoo.sim import ClutterWorld, SceneConfig, SceneSpec

# A model unlike the package's: a slide-jointed gripper with a site, boxes and capsules named
# "crate_*" on a raised shelf, another body that is not an object, and a different timestep.
FOREIGN = """
<mujoco model="shelf">
  <compiler angle="radian"/>
  <option timestep="0.005"/>
  <worldbody>
    <geom name="shelf" type="box" size="1 1 0.02" pos="0 0 0.5"/>
    <body name="carriage" pos="0.3 -0.2 0.7">
      <joint name="gx" type="slide" axis="1 0 0"/>
      <joint name="gy" type="slide" axis="0 1 0"/>
      <geom type="box" size="0.02 0.02 0.05" mass="0.5"/>
      <site name="tool_tip" pos="0.05 0 -0.04"/>
    </body>
    <body name="crate_left" pos="0.45 0.0 0.6" euler="0 0.2 0"><freejoint/><geom type="box" size="0.04 0.04 0.08" mass="1"/></body>
    <body name="crate_right" pos="-0.4 0.3 0.6"><freejoint/><geom type="capsule" size="0.03 0.06" mass="1"/></body>
    <body name="lamp" pos="0 0 1.5"><geom type="sphere" size="0.05" contype="0" conaffinity="0"/></body>
  </worldbody>
</mujoco>
"""


@pytest.fixture
def foreign():
    model = mujoco.MjModel.from_xml_string(FOREIGN)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def test_mujoco_filter_reads_a_foreign_model(foreign):
    model, data = foreign
    # crate_left starts tipped 0.2 rad (in the air above the shelf): stated as up=, it reads so
    mf = MujocoSafetyFilter(DiscBarrier(clearance=0.05), model, data, end_effector="tool_tip", objects="crate_", up=(0, 0, 1))
    np.testing.assert_allclose(mf.robot_xy(), [0.35, -0.2])
    states = mf.object_states()
    assert states.shape == (2, 4)
    np.testing.assert_allclose(states[:, :2], [[0.45, 0.0], [-0.4, 0.3]])
    assert states[0, 3] == pytest.approx(0.2) and states[1, 3] == pytest.approx(0.0, abs=1e-9)
    # not stated, its up is how it stood at the first call (tilt 0), and the filter says why
    read = MujocoSafetyFilter(DiscBarrier(clearance=0.05), model, data, end_effector="tool_tip", objects="crate_")
    with pytest.warns(ModelReadWarning, match=r"crate_left \(11 deg\).*give up="):
        assert read.object_states()[0, 3] == pytest.approx(0.0, abs=1e-9)
    u, info = mf.filter(np.array([0.01, 0.0]))
    reference = SafetyFilter(DiscBarrier(clearance=0.05)).step(mf.robot_xy(), states, [0.01, 0.0])
    np.testing.assert_array_equal(u, reference[0])
    assert info["n_objects_evaluated"] == 1  # crate_left is within 0.3 m of the tool tip
    by_names = MujocoSafetyFilter(DiscBarrier(), model, data, end_effector="carriage", objects=["crate_right"])
    np.testing.assert_allclose(by_names.robot_xy(), [0.3, -0.2])


def test_mujoco_filter_reads_the_one_observation_and_hands_it_to_the_filter(foreign):
    model, data = foreign
    mf = MujocoSafetyFilter(DiscBarrier(clearance=0.05), model, data, end_effector="tool_tip", objects="crate_")
    seen = mf.observation()
    assert set(seen) == {"robot", "objects", "object_sizes", "push_height"}  # no goal: the user's task is not ours
    np.testing.assert_array_equal(seen["robot"], mf.robot_xy())
    np.testing.assert_array_equal(seen["objects"], mf.object_states())
    np.testing.assert_array_equal(seen["object_sizes"], mf.sizes)
    assert seen["push_height"] == mf.push_height()
    u, _ = mf.filter(np.array([0.01, 0.0]))
    reference = SafetyFilter(DiscBarrier(clearance=0.05)).step(
        seen["robot"], seen["objects"], [0.01, 0.0], time=float(data.time), sizes=seen["object_sizes"], push_height=seen["push_height"]
    )
    np.testing.assert_array_equal(u, reference[0])


def test_the_controller_and_the_wrapper_give_the_filter_the_whole_observation():
    from dcbf_zoo.control import DoNothing
    from dcbf_zoo.runtime.wrappers import FilteredController, env_observation

    class Recording:
        def reset(self):
            self.calls = []

        def step(self, robot_xy, objects, u_nom, **extras):
            self.calls.append(extras)
            return np.asarray(u_nom, float), {}

    env = gym.make("dcbf/Clutter-v0", n_objects=3)
    obs, info = env.reset(seed=1)
    seen = env_observation(obs, info)
    assert seen["push_height"] == info["push_height"] and seen["object_sizes"] is obs["object_sizes"]
    recording = Recording()
    controller = FilteredController(DoNothing(), recording)  # any nominal: the test is of what the filter is handed
    controller.reset()
    controller.act(env.unwrapped.world.observation(env.unwrapped.task.goal))
    extras = recording.calls[0]
    np.testing.assert_array_equal(extras["sizes"], obs["object_sizes"])
    assert extras["push_height"] == info["push_height"] and extras["time"] is None


def test_mujoco_filter_with_the_published_barrier_runs_in_a_control_loop(foreign):
    model, data = foreign
    mf = MujocoSafetyFilter(dcbf_zoo.load_barrier("bottles4-initial"), model, data, end_effector="tool_tip", objects="crate_")
    for _ in range(5):
        u, info = mf.filter(np.array([0.01, 0.01]))
        assert np.all(np.isfinite(u)) and np.linalg.norm(u) <= 0.01 + 1e-12
        data.qpos[:2] += u
        mujoco.mj_step(model, data)


def test_mujoco_filter_names_what_it_cannot_find(foreign):
    model, data = foreign
    with pytest.raises(ValueError, match="end_effector='hand' is neither a site nor a body"):
        MujocoSafetyFilter(DiscBarrier(), model, data, end_effector="hand", objects="crate_")
    with pytest.raises(ValueError, match="no body name starts with 'bottle'"):
        MujocoSafetyFilter(DiscBarrier(), model, data, end_effector="tool_tip", objects="bottle")
    with pytest.raises(ValueError, match=r"no body named \['crate_middle'\]"):
        MujocoSafetyFilter(DiscBarrier(), model, data, end_effector="tool_tip", objects=["crate_middle"])


def test_gymnasium_wrapper_filters_actions_and_reports_in_info():
    env = SafetyFilterWrapper(gym.make("dcbf/Clutter-v0", n_objects=6), DiscBarrier(clearance=0.09))
    obs, _ = env.reset(seed=4)
    seen_rejection = False
    for _ in range(120):
        nominal = np.clip(obs["goal"] - obs["robot"], -0.01, 0.01)
        obs, _, terminated, truncated, info = env.step(nominal)
        assert "filter" in info and np.linalg.norm(info["applied_action"]) <= 0.01 + 1e-12
        if not info["filter"]["nominal_kept"]:
            seen_rejection = True
            assert not np.allclose(info["applied_action"], info["nominal_action"])
        if terminated or truncated:
            break
    assert seen_rejection


def test_wrapper_refuses_an_env_without_the_keys():
    with pytest.raises(ValueError, match="needs observation keys 'robot' and 'objects'"):
        SafetyFilterWrapper(gym.make("CartPole-v1"), DiscBarrier())


def test_oracle_rejects_a_push_that_tips_a_bottle_and_leaves_the_state_untouched():
    config = SceneConfig(n_objects=1)
    world = ClutterWorld(SceneSpec.uniform(np.zeros((1, 2)), config, friction=0.6), config)
    world.reset(np.array([-0.075, 0.0]))
    push = np.array([0.01, 0.0])
    for _ in range(6):  # lean it to about 20 degrees
        world.step(push)
    oracle = PhysicsOracleFilter(world)
    before = world.get_state()
    assert math.degrees(oracle.peak_tilt(push)) >= 15
    u, info = oracle.step(world.robot_xy, world.object_states(), push)
    np.testing.assert_array_equal(world.get_state(), before)
    assert not info["nominal_kept"] and info["n_candidates"] > 1
    assert math.degrees(oracle.peak_tilt(u)) < 15 or info["fallback"]


def test_a_table_that_is_not_at_z0_and_bodies_whose_origin_is_their_base_read_as_the_package_reads_them():
    def scene(table: float, base_origin: bool) -> str:
        z, offset = (table, 0.1) if base_origin else (table + 0.1, 0.0)
        return f"""<mujoco><worldbody>
          <geom type="box" size="1 1 0.05" pos="0 0 {table - 0.05}"/>
          <body name="jar" pos="0.2 0.1 {z}"><freejoint/><geom type="cylinder" size="0.04 0.1" pos="0 0 {offset}" mass="1"/></body>
          <body name="tip" mocap="true" pos="0 0 {table + 0.12}"><geom type="sphere" size="0.02" contype="0" conaffinity="0"/></body>
        </worldbody></mujoco>"""

    states = []
    for table, base_origin in ((0.0, False), (0.75, False), (0.75, True)):
        model = mujoco.MjModel.from_xml_string(scene(table, base_origin))
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        safety = MujocoSafetyFilter(DiscBarrier(clearance=0.01), model, data, end_effector="tip", objects=["jar"])
        states.append((safety.object_states(), safety.push_height()))
    for objects, push in states:
        np.testing.assert_allclose(objects, [[0.2, 0.1, 0.1, 0.0]], atol=1e-9)  # the centre, 10 cm above the table, upright
        assert push == pytest.approx(0.12)
