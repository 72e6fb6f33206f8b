"""Tasks at any heading: the whole world turned about the table's centre, drawn per episode."""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import replace

import numpy as np
import pytest

from dcbf_zoo.control import ArtificialPotentialField, DoNothing
from dcbf_zoo.rollout.episode import run_episode
from dcbf_zoo.sim import ClutterWorld, SceneConfig, make_episode
from dcbf_zoo.sim.config import LATER_DEFAULTS, SceneConfigError
from dcbf_zoo.sim.families import FAMILIES, family
from dcbf_zoo.sim.heading import FULL_CIRCLE, episode_heading, setting_range, turn_points
from dcbf_zoo.sim.panda.world import PandaWorld
from dcbf_zoo.sim.probes import push_single_bottle
from dcbf_zoo.sim.scene import scene_mjcf

TINY = SceneConfig(n_objects=4, area=(0.36, 0.36), table_margin=0.06)
"""Four bottles a 48 cm straight path crosses: about 40 control steps."""

HEADING_ZERO_SCENES = "d227c1553e7c196ed54da6e7342cd58e148bb13a87da8c11c108445764d5c853"
"""sha256 of the MJCF, start and goal of episode 7 of every family (12 objects, 0.8 m) as they were
before headings existed: a heading-0 scene must compile from the very same text."""
HASHED_FAMILIES = ("bottles", "thin-tall", "short-jars", "mixed", "shelf", "clusters", "medium")
"""The families `HEADING_ZERO_SCENES` was made on."""


def test_heading_zero_leaves_every_family_s_scenes_and_dicts_as_they_were():
    digest = hashlib.sha256()
    for name in HASHED_FAMILIES:  # the generated families, as they were; the library ones and the counters came later
        config = family(name, n_objects=12, area=(0.8, 0.8))
        assert "heading" not in config.to_dict() and "heading" in LATER_DEFAULTS  # old dicts, run ids and cards unchanged
        spec, task = make_episode(config, 7)
        digest.update(scene_mjcf(spec, config).encode() + task.start.tobytes() + task.goal.tobytes())
    assert digest.hexdigest() == HEADING_ZERO_SCENES


def test_a_heading_range_is_checked_and_round_trips():
    config = replace(TINY, heading=(-180, 180))
    assert config.heading == FULL_CIRCLE and config.to_dict()["heading"] == FULL_CIRCLE
    assert SceneConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    for bad in [("abc", 10), (10, 400), (90, 10), (0.0,), 45]:
        with pytest.raises(SceneConfigError, match=r"SceneConfig\.heading="):
            replace(TINY, heading=bad)


@pytest.mark.parametrize("heading", [90.0, 33.0, -150.0])
def test_a_turned_task_is_the_untouched_task_turned(heading):
    spec, task = make_episode(TINY, 4)
    turned, turned_task = make_episode(replace(TINY, heading=(heading, heading)), 4)
    angle = math.radians(heading)
    np.testing.assert_allclose(turned.positions, turn_points(spec.positions, angle), atol=1e-9)
    np.testing.assert_allclose(turned_task.start, turn_points(task.start, angle), atol=1e-9)
    np.testing.assert_allclose(turned_task.goal, turn_points(task.goal, angle), atol=1e-9)
    assert turned.heading == pytest.approx(angle)
    for name in ("radius", "height", "mass", "static_friction", "dynamic_friction"):
        assert np.array_equal(getattr(turned, name), getattr(spec, name))  # the same objects, only moved
    # the world is turned too: each bottle's yaw, so that the bottle's own frame turns with its position
    model = ClutterWorld(turned, TINY).model
    quat = np.array([model.body(f"bottle_{i}").quat for i in range(turned.n_objects)])
    np.testing.assert_allclose(2 * np.arctan2(quat[:, 3], quat[:, 0]), angle, atol=1e-12)


def test_the_drawn_heading_comes_from_the_seed_on_a_stream_of_its_own():
    config = replace(TINY, heading=FULL_CIRCLE)
    headings = [make_episode(config, seed)[0].heading for seed in range(8)]
    assert headings == [make_episode(config, seed)[0].heading for seed in range(8)]  # reproducible
    assert headings == [episode_heading(FULL_CIRCLE, seed) for seed in range(8)]
    assert len(set(headings)) == 8 and all(-math.pi <= h <= math.pi for h in headings)
    for seed, heading in enumerate(headings):  # the untouched scene is the heading-0 one: the scene's stream is untouched
        plain, task = make_episode(TINY, seed)
        np.testing.assert_allclose(make_episode(config, seed)[0].positions, turn_points(plain.positions, heading), atol=1e-12)
    assert setting_range("random") == FULL_CIRCLE and setting_range("90") == (90.0, 90.0)


def test_same_seed_same_trajectory_at_a_drawn_heading():
    config = replace(TINY, heading=FULL_CIRCLE)
    _, first = run_episode(config, 3, DoNothing(config.max_step))
    _, again = run_episode(config, 3, DoNothing(config.max_step))
    assert np.array_equal(first.objects, again.objects) and np.array_equal(first.states, again.states)


def test_going_straight_at_heading_90_tips_what_it_tips_at_heading_0():
    # a turn by 90 deg is a symmetry of MuJoCo's friction pyramid too; only contacts' float order differs
    seed = 6  # the path tips two bottles over and leans a third by 8 deg
    plain, record = run_episode(TINY, seed, DoNothing(TINY.max_step), record_states=False)
    turned, turned_record = run_episode(replace(TINY, heading=(90, 90)), seed, DoNothing(TINY.max_step), record_states=False)
    assert plain.steps == turned.steps and plain.reached and turned.reached
    tipped = plain.max_tilt_deg >= 15
    assert tipped.any() and np.array_equal(tipped, turned.max_tilt_deg >= 15)
    np.testing.assert_allclose(turned.max_tilt_deg, plain.max_tilt_deg, atol=1.0)
    np.testing.assert_allclose(turned_record.robot, turn_points(record.robot, math.pi / 2), atol=1e-9)


def test_apf_keeps_to_the_turned_table():
    config = SceneConfig(n_objects=4, area=(0.6, 0.6))
    apf = lambda: ArtificialPotentialField(config.bottle_radius, config.ee_radius, config.max_step)  # noqa: E731
    _, record = run_episode(config, 2, apf())
    _, turned = run_episode(replace(config, heading=(90, 90)), 2, apf())
    np.testing.assert_allclose(turned.robot, turn_points(record.robot, math.pi / 2), atol=1e-6)
    # its square turns with the table: at 45 deg, (0.8, 0) is on it and (0.5, 0.5) off it
    points = np.array([[0.8, 0.0], [0.5, 0.5]])
    unbound, bound = apf(), apf()
    bound.bind(ClutterWorld(make_episode(replace(config, heading=(45, 45)), 2)[0], config))
    assert unbound._on_table(points).tolist() == [False, True] and bound._on_table(points).tolist() == [True, False]


def test_the_panda_refuses_a_turned_task_in_one_line():
    spec, _ = make_episode(replace(TINY, heading=(30, 30)), 0)
    with pytest.raises(ValueError, match=r"^robot panda: its gantry runs along x, .* heading 30 deg; use robot sphere") as error:
        PandaWorld(spec, TINY)
    assert "\n" not in str(error.value)


def test_the_pyramidal_cone_is_weaker_along_a_diagonal_and_the_elliptic_one_is_not():
    # the package's own push (mu 0.55 > r / h = 0.42): a tip along +x; at 45 deg the pyramid's edges
    # give it 0.55 / sqrt(2) = 0.39 < 0.42, so it slides; the elliptic cone tips it at every heading
    pyramidal, elliptic = SceneConfig(), SceneConfig(friction_cone="elliptic")
    assert "friction_cone" not in pyramidal.to_dict() and elliptic.to_dict()["friction_cone"] == "elliptic"
    assert 'cone="elliptic"' in scene_mjcf(make_episode(elliptic, 0)[0], elliptic) and "cone=" not in scene_mjcf(make_episode(pyramidal, 0)[0], pyramidal)
    outcome = {(cone.friction_cone, h): push_single_bottle(0.55, 0.12, config=cone, heading=math.radians(h)).observed for cone in (pyramidal, elliptic) for h in (0, 45)}
    assert outcome == {("pyramidal", 0): "tip", ("pyramidal", 45): "slide", ("elliptic", 0): "tip", ("elliptic", 45): "tip"}
    with pytest.raises(SceneConfigError, match=r"SceneConfig\.friction_cone='round': expected one of pyramidal, elliptic"):
        SceneConfig(friction_cone="round")
