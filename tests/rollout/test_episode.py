import numpy as np

from dcbf_zoo.control import DoNothing
from dcbf_zoo.sim import REACH_TOLERANCE, SceneConfig, make_episode
from dcbf_zoo.rollout import run_episode
from dcbf_zoo.sim.tasks import segment_distances


def test_tasks_are_seeded_and_their_straight_path_touches_a_bottle(small_config):
    for seed in range(10):
        spec, task = make_episode(small_config, seed)
        again_spec, again_task = make_episode(small_config, seed)
        np.testing.assert_array_equal(task.goal, again_task.goal)
        np.testing.assert_array_equal(spec.positions, again_spec.positions)
        assert task.start[0] < -small_config.area[0] / 2 < small_config.area[0] / 2 < task.goal[0]
        reach = small_config.bottle_radius + small_config.ee_radius
        assert segment_distances(spec.positions, task.start, task.goal).min() < reach


def test_episode_records_every_step(small_config):
    result, record = run_episode(small_config, seed=2, controller=DoNothing())
    t = result.steps
    assert record.robot.shape == (t + 1, 2)
    assert record.actions.shape == (t, 2)
    assert record.objects.shape == (t + 1, 4, 4)
    assert record.states.shape[0] == t + 1
    assert np.all(np.linalg.norm(record.actions, axis=1) <= 0.01 + 1e-12)
    assert result.reached and result.final_distance <= REACH_TOLERANCE
    np.testing.assert_allclose(result.max_tilt_deg, np.degrees(record.objects[:, :, 3].max(axis=0)))
    assert result.safe == bool(np.all(result.max_tilt_deg < 15.0))
    assert result.path_length > 0


def test_going_straight_through_clutter_tips_bottles():
    cfg = SceneConfig(n_objects=10)
    results = [run_episode(cfg, seed, DoNothing(), record_states=False)[0] for seed in range(6)]
    assert all(r.reached for r in results)
    unsafe = [r for r in results if not r.safe]
    assert len(unsafe) >= 2
    assert max(r.max_tilt_deg.max() for r in unsafe) > 60  # tipped over, not just nudged


def test_a_robot_that_does_not_move_stalls(small_config):
    class Still:
        name = "still"

        def reset(self):
            pass

        def act(self, observation):
            return np.zeros(2)

    result, _ = run_episode(small_config, seed=0, controller=Still())
    assert result.stalled and not result.reached and result.steps < 50


def test_controllers_see_the_worlds_one_observation_and_the_record_keeps_it(small_config):
    from dcbf_zoo.sim import ClutterWorld

    class Watching:
        name = "watching"

        def reset(self):
            self.seen = []

        def act(self, observation):
            self.seen.append(observation)
            return DoNothing().act(observation)

    controller = Watching()
    result, record = run_episode(small_config, seed=2, controller=controller)
    first = controller.seen[0]
    assert set(first) == {"robot", "goal", "objects", "object_sizes", "push_height"}
    spec, task = make_episode(small_config, 2)
    world = ClutterWorld(spec, small_config)
    world.reset(task.start)
    expected = world.observation(task.goal)
    for key in ("robot", "goal", "objects", "object_sizes"):
        np.testing.assert_array_equal(first[key], expected[key])
    assert first["push_height"] == small_config.ee_height
    np.testing.assert_array_equal(first["object_sizes"], np.stack([spec.radius, spec.height], axis=1))
    assert len(controller.seen) == result.steps
    np.testing.assert_array_equal(np.array([o["robot"] for o in controller.seen]), record.robot[:-1])
    np.testing.assert_array_equal(np.array([o["objects"] for o in controller.seen]), record.objects[:-1])


def test_an_episode_given_its_built_scene_builds_none_and_runs_the_same(small_config, monkeypatch):
    """`run_episode(scene=)`: a caller that built the seed's scene already (the refinement loop's
    yardstick) hands it over, and the episode neither builds it again nor runs otherwise."""
    import dcbf_zoo.rollout.episode as episode

    scene = make_episode(small_config, 2)
    plain, plain_record = run_episode(small_config, seed=2, controller=DoNothing(), record_states=False)

    def built_again(*args, **kwargs):
        raise AssertionError("the scene was built again")

    monkeypatch.setattr(episode, "make_episode", built_again)
    given, given_record = run_episode(small_config, seed=2, controller=DoNothing(), record_states=False, scene=scene)
    assert (given.steps, given.reached, given.safe) == (plain.steps, plain.reached, plain.safe)
    np.testing.assert_array_equal(given_record.objects, plain_record.objects)
