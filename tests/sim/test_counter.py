"""Long counters (issue 34.3): 150 to 400 objects on 3 m x 2 m, 2.5 m paths whose ends lie inside the area."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from dcbf_zoo.sim.config import SceneConfig, SceneConfigError
from dcbf_zoo.sim.families import family, scene_for
from dcbf_zoo.sim.heading import FULL_CIRCLE, turn_points
from dcbf_zoo.sim.tasks import END_CLEARANCE, make_episode


def clearances(spec) -> np.ndarray:
    """Each pair's gap between the discs, m (the diagonal left out)."""
    gaps = np.hypot(*(spec.positions[:, None] - spec.positions[None]).transpose(2, 0, 1)) - spec.radius[:, None] - spec.radius[None]
    return gaps[~np.eye(len(gaps), dtype=bool)]


@pytest.mark.parametrize("n", [150, 400])
def test_a_counter_places_its_objects_on_3_by_2_metres_and_its_path_is_2_5_metres_clear_at_both_ends(n):
    config = scene_for(n, family_name="counter")
    assert config.area == (3.0, 2.0) and config.n_objects == n
    spec, task = make_episode(config, 10)
    assert clearances(spec).min() >= config.placement_gap - 1e-12
    assert np.all(np.abs(spec.positions) + spec.radius[:, None] <= np.array(config.area) / 2 + 1e-12)
    assert task.start[0] == -1.25 and task.goal[0] == 1.25  # 2.5 m along the counter
    assert np.all((-0.9 <= np.array([task.start[1], task.goal[1]])) & (np.array([task.start[1], task.goal[1]]) <= -0.45))
    for end in (task.start, task.goal):
        room = np.linalg.norm(spec.positions - end, axis=1) - spec.radius - config.ee_radius
        assert room.min() >= END_CLEARANCE - 1e-12  # the end effector starts and stops clear of every object
    again, _ = make_episode(config, 10)
    assert np.array_equal(spec.positions, again.positions)  # same seed, same counter


def test_a_counter_at_a_drawn_heading_is_the_untouched_counter_turned():
    config = scene_for(150, family_name="counter")
    spec, task = make_episode(config, 12)
    turned_spec, turned_task = make_episode(replace(config, heading=FULL_CIRCLE), 12)
    np.testing.assert_allclose(turned_spec.positions, turn_points(spec.positions, turned_spec.heading), atol=1e-12)
    np.testing.assert_allclose(turned_task.goal, turn_points(task.goal, turned_spec.heading), atol=1e-12)


def test_a_counter_keeps_its_size_at_every_count_and_says_when_a_count_does_not_fit():
    assert scene_for(40, family_name="counter").area == scene_for(400, family_name="counter").area == (3.0, 2.0)
    assert scene_for(160, 0.02, family_name="counter-hand").substeps == 10
    with pytest.raises(SceneConfigError, match=r"n_objects=600 is out of range: an area of 3.0 x 2.0 m holds 1 to 4\d\d"):
        scene_for(600, family_name="counter")


def test_path_settings_are_checked_and_round_trip():
    config = family("counter", n_objects=150)
    assert SceneConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    assert not {"path_length", "path_band", "others", "hand_lane", "hand_speed"} & set(SceneConfig().to_dict())  # old dicts unchanged
    with pytest.raises(SceneConfigError, match=r"path_length=3.0 m does not fit inside the area's 3.0 m length"):
        family("counter", path_length=3.0)
    with pytest.raises(SceneConfigError, match=r"path_band=\(0.5, -0.5\) is out of range"):
        SceneConfig(path_band=(0.5, -0.5))
