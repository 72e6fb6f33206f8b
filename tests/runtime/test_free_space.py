"""In free space (no object within 10 cm of the robot, none moving) the recommended barrier keeps
the nominal on every step: its B there clears its card's margin."""

import numpy as np

from dcbf_zoo import load_barrier
from dcbf_zoo.runtime import SafetyFilter


def test_the_nominal_is_kept_on_every_step_in_free_space():
    rng = np.random.default_rng(5)
    barrier = load_barrier("recommended")
    # 30 resting objects of the envelope's sizes around a 1 m path, none nearer it than 10 cm
    xs, ys = rng.uniform(-0.6, 0.6, 400), rng.uniform(-0.4, 0.4, 400)
    keep = np.abs(ys) >= 0.1 + 1e-3
    xs, ys = xs[keep][:30], ys[keep][:30]
    radius, height = rng.uniform(0.03, 0.06, 30), rng.uniform(0.12, 0.3, 30)
    objects = np.stack([xs, ys, height / 2, np.zeros(30)], axis=1)
    sizes = np.stack([radius, height], axis=1)
    for heading in (0.0, 1.1, 3.0):  # and turned: free space is free at any heading
        c, s = np.cos(heading), np.sin(heading)
        turn = np.array([[c, -s], [s, c]])
        seen = objects.copy()
        seen[:, :2] = objects[:, :2] @ turn.T
        safety = SafetyFilter(barrier)
        robot = np.array([-0.5, 0.0])
        for _ in range(100):
            u_nom = turn @ np.array([0.01, 0.0])
            u, info = safety.step(turn @ robot, seen, u_nom, sizes=sizes, push_height=0.1)
            assert info["nominal_kept"], (heading, robot, info["b_nominal"], info["n_objects_evaluated"])
            assert np.allclose(u, u_nom)
            robot = robot + np.array([0.01, 0.0])
