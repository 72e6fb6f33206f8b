"""The pure pieces behind the filter's handling of noisy and missing states."""

import numpy as np
import pytest

from dcbf_zoo.runtime.estimate import FOLD, NoiseLevel, differences, estimate, line_fit, moving
from dcbf_zoo.runtime.tracks import approach, backfill


def test_steady_motion_gives_no_noise_samples_and_white_noise_gives_its_std():
    steady = np.cumsum(np.full((3, 5, 4), 0.01), axis=0)  # every coordinate moving at 1 cm a step
    np.testing.assert_allclose(differences(steady), 0.0, atol=1e-15)
    rng = np.random.default_rng(0)
    states = 0.003 * rng.standard_normal((12, 40, 4))
    samples = np.stack([differences(states[t - 2 : t + 1]) for t in range(2, 12)])
    level = estimate(samples)
    assert level.position == pytest.approx(0.003, rel=0.1) and level.objects == 40 and level.seen
    assert level.tilt == pytest.approx(0.003 / FOLD, rel=0.1)  # unfolded: these tilts were not folded at 0


def test_a_few_pushed_objects_do_not_pass_for_noise():
    samples = np.zeros((10, 8, 4))
    samples[:, :2, :2] = 0.01  # two of eight objects accelerating hard, in x and y
    assert estimate(samples).position == 0.0 and not estimate(samples).seen


def test_a_line_is_its_own_fit_and_jitter_about_it_shrinks():
    t = np.arange(10, dtype=np.float32)[:, None, None]
    line = np.concatenate([0.5 + 0.002 * t, np.full((10, 1, 1), -0.3), np.full((10, 1, 1), 0.1), 0.01 + 0.001 * t], axis=2).astype(np.float32)
    np.testing.assert_allclose(line_fit(line), line, atol=1e-6)
    jitter = line + np.random.default_rng(1).normal(0, 0.004, line.shape).astype(np.float32)
    assert np.abs(line_fit(jitter)[:, :, :3] - line[:, :, :3]).mean() < 0.6 * np.abs(jitter[:, :, :3] - line[:, :, :3]).mean()
    assert np.all(line_fit(np.abs(jitter))[..., 3] >= 0)


def test_motion_under_noise_is_judged_above_it():
    window = np.zeros((10, 2, 4))
    window[-1, 0, 0] = 0.02  # 2 cm: above 2 mm of noise (threshold 4.3 x 1.41 x 2 mm = 12 mm)
    window[-1, 1, 0] = 0.008  # 8 mm: within it
    np.testing.assert_array_equal(moving(window, NoiseLevel(position=0.002), 0.002, 1.0), [True, False])
    np.testing.assert_array_equal(moving(window, NoiseLevel(), 0.002, 1.0), [True, True])  # no noise: the tolerance


def test_an_object_appearing_mid_window_is_padded_with_its_first_state():
    window = np.full((4, 3, 4), np.nan)
    window[:, 0] = 1.0
    window[2:, 1] = [[2.0, 0, 0.1, 0], [2.1, 0, 0.1, 0]]
    out = backfill(window)
    np.testing.assert_array_equal(out[:, 1, 0], [2.0, 2.0, 2.0, 2.1])
    assert np.isnan(out[:, 2]).all() and np.array_equal(out[:, 0], window[:, 0])
    complete = np.zeros((4, 2, 4))
    assert backfill(complete) is complete


def test_the_approach_rule_lets_the_robot_stand_pass_or_leave_but_not_close_in():
    moves = np.array([[0.0, 0.0], [0.01, 0.0], [0.0, 0.01], [-0.01, 0.0], [0.007, 0.007]])
    b = approach(np.array([0.3, 0.4]), moves, np.array([[0.45, 0.4]]), margin=0.05)[0]
    assert b[0] == 0.05  # standing still meets the margin exactly
    assert b[1] < 0.05 and b[4] < 0.05 and b[2] >= 0.05 and b[3] > 0.05
