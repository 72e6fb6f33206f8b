import math

import numpy as np
import pytest

from dcbf_zoo.data import TransitionConfig, build_transitions, cut_windows, open_dataset, window_rows


def test_window_rows_clip_at_the_episode_start():
    rows, mask = window_rows(np.array([10, 3]), np.array([0, 2]), history=4)
    np.testing.assert_array_equal(rows, [[7, 8, 9, 10], [2, 2, 2, 3]])
    np.testing.assert_array_equal(mask, [[True] * 4, [False, False, True, True]])


def test_cut_windows_uses_the_oldest_position_of_the_window_as_origin():
    tracks = np.array([[1.0, 2.0, 0.1, 0.0], [1.5, 2.0, 0.1, 0.1], [2.0, 3.0, 0.1, 0.2]], np.float32)
    robot = np.array([[0.0, 0.0], [5.0, 5.0], [6.0, 7.0]], np.float32)
    robot_next, hist, mask, _ = cut_windows(tracks, robot, np.array([1]), np.array([0]), np.array([1]), history=2)
    np.testing.assert_allclose(hist[0], [[0, 0, 0.1, 0.0], [0.5, 0, 0.1, 0.1]])
    np.testing.assert_allclose(robot_next[0], [6.0 - 1.0, 7.0 - 2.0])  # robot at t + 1, same frame
    assert mask.all()


def test_samples_match_a_direct_computation(dataset):
    version = open_dataset(dataset)
    part = version.part("base")
    objects, robot, ends = part.read("steps/objects"), part.read("steps/robot"), part.ends
    ts = build_transitions(version, TransitionConfig(history=5, free_space_keep=1.0))
    assert len(ts) == version.counts()["transitions"]  # nothing dropped at keep fraction 1
    rng = np.random.default_rng(0)
    for k in rng.choice(len(ts), size=25, replace=False):
        t, i = int(ts.index.step[k]), int(ts.index.object[k])
        episode = int(np.searchsorted(ends, t, side="right"))
        start = int(ends[episode - 1]) if episode else 0
        rows = [max(r, start) for r in range(t - 4, t + 1)]
        origin = objects[rows[0], i, :2]
        w = ts.windows(np.array([k]))
        expected = objects[rows, i].copy()
        expected[:, :2] -= origin
        np.testing.assert_allclose(w["history"][0], expected, atol=1e-6)
        np.testing.assert_allclose(w["robot"][0], robot[t + 1] - origin, atol=1e-6)
        assert w["label"][0] == int(objects[t + 1, i, 3] >= math.radians(15))
        assert w["has_next"][0] == (t + 2 < ends[episode])
        if w["has_next"][0]:
            nxt = ts.windows(np.array([k]))
            rows1 = [max(r, start) for r in range(t - 3, t + 2)]
            np.testing.assert_allclose(nxt["next_robot"][0], robot[t + 2] - objects[rows1[0], i, :2], atol=1e-6)


def test_free_space_subsampling_keeps_the_fraction_and_every_interaction(dataset):
    version = open_dataset(dataset)
    full = build_transitions(version, TransitionConfig(free_space_keep=1.0))
    some = build_transitions(version, TransitionConfig(free_space_keep=0.25, seed=3))
    none = build_transitions(version, TransitionConfig(free_space_keep=0.0))
    free = full.stats["free_space"]
    assert free > 50
    assert len(none) == len(full) - free
    assert abs(some.stats["free_space_kept"] - 0.25 * free) < 0.1 * free + 5
    assert none.balance["unsafe"] == full.balance["unsafe"]  # unsafe samples are never free space
    again = build_transitions(version, TransitionConfig(free_space_keep=0.25, seed=3))
    np.testing.assert_array_equal(again.index.track_row, some.index.track_row)
    assert some.stats["config"]["free_space_keep"] == 0.25


def test_batches_are_torch_and_cover_an_epoch_once(dataset):
    ts = build_transitions(open_dataset(dataset))
    seen = 0
    for batch in ts.batches(64, seed=1):
        assert batch["history"].dtype.is_floating_point and batch["history"].shape[1:] == (10, 4)
        seen += len(batch["label"])
    assert seen == len(ts)


def test_bad_config_is_named():
    with pytest.raises(ValueError, match="free_space_keep=1.5"):
        TransitionConfig(free_space_keep=1.5)
