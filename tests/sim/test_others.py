"""Objects moved by others (issue 34.2): a person's hand sweeping a lane of the table, in real MuJoCo."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from dcbf_zoo.data import open_dataset
from dcbf_zoo.data.collect import CollectRequest, collect
from dcbf_zoo.data.validate import validate_dataset
from dcbf_zoo.sim import ClutterWorld, SceneConfig, SceneSpec
from dcbf_zoo.sim.config import SceneConfigError
from dcbf_zoo.sim.others import hand_path
from dcbf_zoo.sim.panda.world import PandaWorld
from dcbf_zoo.sim.scene import scene_mjcf
from dcbf_zoo.sim.tasks import make_episode

HAND = SceneConfig(n_objects=3, area=(1.0, 1.0), others="hand", hand_lane=0.3)
"""A 1 m table whose hand sweeps the lane y = 0.3 m from x = -0.53 m at 7.5 cm/s (3 mm a control step)."""
IN_LANE, BESIDE, ROBOT = (-0.35, 0.3), (-0.35, -0.2), np.array([0.3, -0.3])


def lane_world(config: SceneConfig) -> ClutterWorld:
    """Bottles in the hand's lane and beside it, the robot well away from both."""
    world = ClutterWorld(SceneSpec.uniform([IN_LANE, BESIDE, (0.3, 0.3)], config), config)
    world.reset(ROBOT)
    return world


def test_the_hand_slides_what_stands_in_its_lane_while_the_robot_stands_still():
    world = lane_world(HAND)
    before = world.object_states()
    for _ in range(120):  # 36 cm of the hand's path: it meets the first bottle after about 5 cm
        assert np.array_equal(world.step(np.zeros(2)), np.zeros(2))
    after = world.object_states()
    np.testing.assert_allclose(world.robot_xy, ROBOT)
    assert after[0, 0] - before[0, 0] > 0.1  # pushed along the lane
    assert abs(after[0, 1] - before[0, 1]) < 0.03 and after[0, 3] < math.radians(15)  # slid, not tipped
    np.testing.assert_allclose(after[1:, :2], before[1:, :2], atol=1e-4)  # beside the lane: untouched
    np.testing.assert_allclose(world.hand_xy, (-0.53 + 120 * 0.003, 0.3), atol=1e-9)


def test_a_still_hand_moves_nothing_and_a_scene_without_one_has_none():
    still = lane_world(replace(HAND, hand_speed=0.0))
    before = still.object_states()
    for _ in range(60):
        still.step(np.zeros(2))
    np.testing.assert_allclose(still.object_states()[:, :2], before[:, :2], atol=1e-4)
    assert lane_world(replace(HAND, others="none")).hand_xy is None
    assert "hand" not in scene_mjcf(SceneSpec.uniform([IN_LANE], HAND), replace(HAND, others="none"))


def test_a_restored_state_replays_the_hand_and_what_it_pushes_exactly():
    world = lane_world(HAND)
    for _ in range(70):
        world.step(np.zeros(2))
    saved = world.get_state()
    run = [world.step(np.array([0.01, 0.0])) is not None and world.get_state() for _ in range(20)]
    world.set_state(saved)
    again = [world.step(np.array([0.01, 0.0])) is not None and world.get_state() for _ in range(20)]
    assert np.array_equal(np.array(run), np.array(again))


def test_the_hand_s_lane_turns_with_the_scene():
    path = hand_path(HAND, math.pi / 2)
    np.testing.assert_allclose(path.at(0.0), (-0.3, -0.53), atol=1e-12)  # (-0.53, 0.3) turned a quarter
    np.testing.assert_allclose(path.at(2 * path.length / HAND.hand_speed), path.start, atol=1e-9)  # there and back
    with pytest.raises(SceneConfigError, match=r"hand_lane=0.6 m is off the area"):
        replace(HAND, hand_lane=0.6)
    with pytest.raises(SceneConfigError, match=r"others='tray': expected one of none, hand"):
        replace(HAND, others="tray")


def test_only_the_sphere_s_world_drives_the_hand():
    spec, _ = make_episode(HAND, 1)
    with pytest.raises(SceneConfigError, match=r"only the sphere's world drives the hand"):
        PandaWorld(spec, HAND)


def test_a_tiny_collection_with_the_hand_writes_a_valid_dataset(tmp_path):
    config = replace(HAND, n_objects=4, area=(0.6, 0.6), hand_lane=0.25)
    collect(tmp_path / "hand", CollectRequest(scene=config.to_dict(), episodes=2, seed=1), progress=False)
    assert validate_dataset(tmp_path / "hand") == []
    part = open_dataset(tmp_path / "hand").parts[0]
    assert part.scene_config == config and part.scene_config.others == "hand"
    states, actions = part.read("steps/sim_state"), part.read("steps/action")
    world = ClutterWorld(part.scene_spec(0), part.scene_config)  # rebuilt as relabelling and refinement rebuild it
    assert states.shape[1] == world.state_size  # the hand's place is in every stored state
    rows = part.episode_rows(0)
    k = (rows.start + rows.stop) // 2
    world.set_state(states[k])
    world.step(actions[k])
    assert np.array_equal(world.get_state(), states[k + 1])  # a stored state replays the hand and the physics exactly
