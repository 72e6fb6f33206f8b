import math

import numpy as np
import pytest

from dcbf_zoo.control import APFConfig, ArtificialPotentialField, BackStepping, DoNothing, make_controller
from dcbf_zoo.sim import SceneConfig
from dcbf_zoo.rollout import run_episode


def obs(robot, goal, objects=None):
    objects = np.zeros((0, 4)) if objects is None else np.asarray(objects, dtype=float)
    return {"robot": np.asarray(robot, float), "goal": np.asarray(goal, float), "objects": objects}


def test_do_nothing_goes_straight_at_full_step():
    u = DoNothing().act(obs([0, 0], [0.3, 0.4]))
    np.testing.assert_allclose(u, [0.006, 0.008])
    np.testing.assert_allclose(DoNothing().act(obs([0, 0], [0.003, 0])), [0.003, 0])


def test_backstepping_returns_to_its_previous_waypoints_while_a_tilt_nears_the_threshold():
    ctrl = BackStepping()
    upright = [[0.5, 0, 0.1, 0.0]]
    leaning = [[0.5, 0, 0.1, math.radians(14.5)]]
    positions = [np.array([0.0, 0.0]), np.array([0.01, 0.0]), np.array([0.02, 0.0])]
    for p in positions:
        np.testing.assert_allclose(ctrl.act(obs(p, [1, 0], upright)), [0.01, 0])
    here = np.array([0.03, 0.0])
    np.testing.assert_allclose(ctrl.act(obs(here, [1, 0], leaning)), positions[2] - here)
    np.testing.assert_allclose(ctrl.act(obs(positions[2], [1, 0], leaning)), positions[1] - positions[2])
    # a bottle already lying on the table no longer triggers a step back
    lying = [[0.5, 0, 0.05, math.radians(88)]]
    np.testing.assert_allclose(ctrl.act(obs(positions[1], [1, 0], lying)), [0.01, 0])


def test_backstepping_trigger_is_configurable():
    ctrl = BackStepping(trigger_deg=10)
    u = ctrl.act(obs([0, 0], [1, 0], [[0.5, 0, 0.1, math.radians(11)]]))
    np.testing.assert_allclose(u, [0, 0])  # no waypoint to go back to yet


def test_apf_defaults_are_the_papers_tuning():
    cfg = APFConfig()
    assert (cfg.attractive_gain, cfg.repulsive_gain, cfg.area, cfg.oscillation_length) == (5.0, 50.0, 1.2, 3)
    with pytest.raises(ValueError, match="APFConfig.repulsive_gain"):
        APFConfig(repulsive_gain=-1.0)


def test_apf_goes_straight_in_free_space_and_steers_around_a_bottle_in_its_way():
    apf = ArtificialPotentialField(object_radius=0.05, ee_radius=0.02)
    np.testing.assert_allclose(apf.act(obs([0, 0], [0.5, 0])), [0.01, 0], atol=1e-12)
    apf.reset()
    bottle = [[0.09, 0.0, 0.1, 0.0]]  # dead ahead, 2 cm from contact
    u = apf.act(obs([0, 0], [0.5, 0], bottle))
    assert abs(u[1]) > 0.005  # turned aside
    assert np.linalg.norm([0, 0] + u - np.array(bottle[0][:2])) > np.linalg.norm(np.array(bottle[0][:2]))  - 0.01


def test_apf_freezes_in_a_local_minimum():
    # A wall of bottles across the path: APF cannot pass without contact, oscillates, and stops.
    wall = [[0.1, y, 0.1, 0.0] for y in np.arange(-0.5, 0.51, 0.1)]
    apf = ArtificialPotentialField(object_radius=0.05, ee_radius=0.02)
    robot = np.array([-0.1, 0.0])
    for _ in range(200):
        robot = robot + apf.act(obs(robot, [0.5, 0], wall))
    assert apf.frozen
    assert robot[0] < 0.1


def test_apf_stays_safe_but_freezes_in_dense_clutter():
    cfg = SceneConfig(n_objects=40)
    apf = [run_episode(cfg, s, make_controller("apf", cfg), record_states=False)[0] for s in range(3)]
    assert all(r.safe for r in apf)
    assert all(not r.reached and r.stalled for r in apf)


def test_unknown_controller_is_named():
    with pytest.raises(ValueError, match="unknown controller 'pid'"):
        make_controller("pid", SceneConfig())
