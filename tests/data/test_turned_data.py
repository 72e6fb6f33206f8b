"""Datasets of tasks at drawn headings: what is stored rebuilds the turned scene, so relabelling
and refinement re-simulate turned episodes exactly."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from dcbf_zoo.data import open_dataset
from dcbf_zoo.data.collect import CollectRequest, collect, episode_seed
from dcbf_zoo.data.relabel import HoldLabelConfig, relabel
from dcbf_zoo.data.validate import validate_dataset
from dcbf_zoo.refinement import RefineConfig, refine
from dcbf_zoo.sim import ClutterWorld, SceneConfig, make_episode
from dcbf_zoo.sim.heading import FULL_CIRCLE

TURNED = SceneConfig(n_objects=4, area=(0.4, 0.4), heading=FULL_CIRCLE)


@pytest.fixture(scope="module")
def turned_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("turned") / "tiny-turned"
    collect(root, CollectRequest(scene=TURNED.to_dict(), episodes=3, seed=2), progress=False)
    return root


def test_each_episode_keeps_its_turned_scene_and_task(turned_dataset):
    part = open_dataset(turned_dataset).part("base")
    assert part.scene_config == TURNED
    headings = []
    for episode in range(part.n_episodes):
        spec, task = make_episode(TURNED, episode_seed(2, episode))
        stored = part.scene_spec(episode)
        assert stored.heading == spec.heading  # drawn again from the stored seed and scene config
        assert np.array_equal(stored.positions, spec.positions)
        assert np.array_equal(part.task(episode).start, task.start) and np.array_equal(part.task(episode).goal, task.goal)
        headings.append(stored.heading)
    assert len(set(headings)) == 3 and any(abs(h) > 0.5 for h in headings)


def test_a_restored_state_of_a_turned_episode_replays_bit_for_bit(turned_dataset):
    part = open_dataset(turned_dataset).part("base")
    actions = part.read("steps/action")
    for episode in range(part.n_episodes):
        rows = part.episode_rows(episode)
        world = ClutterWorld(part.scene_spec(episode), part.scene_config)
        for t in (rows.start, rows.start + 9, rows.stop - 2):
            world.set_state(part.sim_state(t))
            world.step(actions[t])
            np.testing.assert_array_equal(world.get_state(), part.sim_state(t + 1))


def test_relabelling_runs_on_turned_data(turned_dataset, tmp_path):
    root = tmp_path / "copy"
    shutil.copytree(turned_dataset, root)
    entry = relabel(root, HoldLabelConfig(hold=3), progress=False)
    assert (entry is None or entry["kind"] == "labels") and validate_dataset(root) == []


def test_a_refinement_round_resimulates_turned_episodes_in_their_turned_scenes(turned_dataset, tmp_path):
    root = tmp_path / "copy"
    shutil.copytree(turned_dataset, root)
    entry = refine(root, "bottles4-initial", RefineConfig(band=0.5, steps=2, samples=2, branches=2, seed=1), progress=False)
    assert entry["kind"] == "refinement" and validate_dataset(root) == []
    delta = open_dataset(root).part(entry["id"])
    actions = delta.read("steps/action")
    for episode in range(delta.n_episodes):  # the delta's own record rebuilds the scene its steps were simulated in
        rows = delta.episode_rows(episode)
        first = rows.start + delta.context_rows(episode)
        world = ClutterWorld(delta.scene_spec(episode), delta.scene_config)
        world.set_state(delta.sim_state(first))
        for t in range(first, rows.stop - 1):
            world.step(actions[t])
            np.testing.assert_array_equal(world.get_state(), delta.sim_state(t + 1))
