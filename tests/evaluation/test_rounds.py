"""The refinement loop's yardstick builds each seed's scene once: its closed-loop episodes run on
the scenes it pushed, not on scenes built again."""

import numpy as np
from toy_barriers import DiscBarrier

import dcbf_zoo.rollout.episode as episode
from dcbf_zoo.evaluation.closed_loop import filtered_episodes, rates
from dcbf_zoo.evaluation.value_map import pushed_scene
from dcbf_zoo.sim import SceneConfig


def test_filtered_episodes_on_built_scenes_build_none_and_rate_the_same(monkeypatch):
    config = SceneConfig(n_objects=4, area=(0.6, 0.6))
    seeds = [3, 4]
    scenes = [pushed_scene(config, seed, push_steps=5) for seed in seeds]
    barrier = DiscBarrier(clearance=0.08)
    plain = filtered_episodes(barrier, config, seeds)

    def built_again(*args, **kwargs):
        raise AssertionError("a seed's scene was built again")

    monkeypatch.setattr(episode, "make_episode", built_again)
    given = filtered_episodes(barrier, config, seeds, [(s.spec, s.task) for s in scenes])
    assert rates(given) == rates(plain)
    assert [r.steps for r in given] == [r.steps for r in plain]
    np.testing.assert_array_equal(np.concatenate([r.max_tilt_deg for r in given]), np.concatenate([r.max_tilt_deg for r in plain]))
