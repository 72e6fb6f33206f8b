import math

import numpy as np
import pytest

from dcbf_zoo.sim import ActionError, ClutterWorld, clip_action, make_episode, tilt_from_quat


@pytest.fixture
def world(small_config):
    spec, task = make_episode(small_config, seed=3)
    w = ClutterWorld(spec, small_config)
    w.reset(task.start)
    return w, task


def test_bottles_rest_upright_after_reset(world):
    w, task = world
    objects = w.object_states()
    assert objects.shape == (4, 4)
    np.testing.assert_allclose(objects[:, 2], 0.10, atol=2e-3)  # centre at half height
    assert np.all(objects[:, 3] < math.radians(0.5))
    np.testing.assert_array_equal(w.robot_xy, task.start)


def test_tilt_from_quaternion():
    angle = 0.3
    about_x = np.array([math.cos(angle / 2), math.sin(angle / 2), 0.0, 0.0])
    about_z = np.array([math.cos(1.0), 0.0, 0.0, math.sin(1.0)])  # yaw is not tilt
    np.testing.assert_allclose(tilt_from_quat(np.stack([about_x, about_z])), [angle, 0.0], atol=1e-12)
    assert tilt_from_quat(np.array([1.0, 1e-9, 0, 0])) == pytest.approx(2e-9)


def test_long_actions_are_clipped_to_one_centimetre_keeping_direction(world):
    w, _ = world
    start = w.robot_xy
    applied = w.step(np.array([0.03, 0.04]))
    np.testing.assert_allclose(applied, [0.006, 0.008])
    np.testing.assert_allclose(w.robot_xy - start, [0.006, 0.008], atol=1e-15)
    np.testing.assert_array_equal(clip_action(np.array([0.001, -0.002]), 0.01), [0.001, -0.002])


@pytest.mark.parametrize("bad", [[np.nan, 0.0], [0.0, np.inf], [-np.inf, 1.0]])
def test_non_finite_actions_are_refused_and_leave_the_state_untouched(world, bad):
    w, _ = world
    w.step(np.array([0.01, 0.0]))
    before = w.get_state()
    with pytest.raises(ActionError, match="not finite; the simulator state was left untouched"):
        w.step(np.array(bad))
    np.testing.assert_array_equal(w.get_state(), before)


def test_wrong_action_shape_is_refused(world):
    w, _ = world
    with pytest.raises(ActionError, match=r"shape \(3,\), expected \(2,\)"):
        w.step(np.zeros(3))


def test_restoring_a_saved_state_and_replaying_the_actions_reproduces_the_steps_exactly(small_config):
    spec, task = make_episode(small_config, seed=5)
    w = ClutterWorld(spec, small_config)
    w.reset(task.start)
    direction = (task.goal - task.start) / np.linalg.norm(task.goal - task.start)
    actions = [0.01 * direction for _ in range(60)]
    states, objects = [w.get_state()], [w.object_states()]
    for a in actions:
        w.step(a)
        states.append(w.get_state())
        objects.append(w.object_states())
    assert np.abs(objects[-1][:, :2] - objects[0][:, :2]).max() > 0.005  # a bottle was pushed

    replay = ClutterWorld(spec, small_config)  # a fresh model, as a later process would build it
    for t in (0, 17, 40):
        replay.set_state(states[t])
        for k in range(t, len(actions)):
            replay.step(actions[k])
            np.testing.assert_array_equal(replay.get_state(), states[k + 1])
            np.testing.assert_array_equal(replay.object_states(), objects[k + 1])


def test_set_state_checks_its_size(world):
    w, _ = world
    with pytest.raises(ValueError, match="expected"):
        w.set_state(np.zeros(3))
