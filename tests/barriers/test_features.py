"""Barriers that know the objects: geometry features, from training data to the runtime filter."""

from __future__ import annotations

import lightning as L
import numpy as np
import pytest
import torch

import dcbf_zoo
from dcbf_zoo.barriers.configuration_dcbf import BarrierConfig
from dcbf_zoo.barriers.features import GEOMETRY, LEGACY, object_features
from dcbf_zoo.data.collect import CollectRequest, collect
from dcbf_zoo.data.importing import import_steps
from dcbf_zoo.data.steps import write_steps
from dcbf_zoo.runtime import SafetyFilter, SafetyFilterWrapper
from dcbf_zoo.sim.families import family
from dcbf_zoo.training import BarrierDataModule, BarrierModule
from dcbf_zoo.zoo import load_barrier, publish

TINY = {"lstm_hidden": 8, "robot_hidden": (8,), "head_hidden": (16,)}


def test_the_papers_features_are_the_states_and_need_no_geometry():
    history = torch.randn(3, 5, 4)
    assert object_features(history, None, LEGACY) is history
    assert not BarrierConfig().uses_geometry and BarrierConfig(object_features=GEOMETRY).uses_geometry


def test_geometry_features_do_not_depend_on_an_upright_objects_size():
    """Two upright objects of other heights, pushed at the same fraction of their heights, read the same
    state features (dz = 0, push = 0.6); only radius and height tell them apart."""
    short = torch.tensor([[[0.1, 0.0, 0.07, 0.0]] * 4])  # centre at half of 14 cm
    tall = torch.tensor([[[0.1, 0.0, 0.14, 0.0]] * 4])  # centre at half of 28 cm
    a = object_features(short, torch.tensor([[0.04, 0.14, 0.084]]), GEOMETRY)
    b = object_features(tall, torch.tensor([[0.03, 0.28, 0.168]]), GEOMETRY)
    names = list(GEOMETRY)
    same = [names.index(n) for n in ("x", "y", "dz", "tilt", "push")]
    torch.testing.assert_close(a[..., same], b[..., same])
    torch.testing.assert_close(a[0, :, names.index("push")], torch.full((4,), 0.6))
    assert a[0, 0, names.index("radius")] == pytest.approx(0.04) and b[0, 0, names.index("height")] == pytest.approx(0.28)
    with pytest.raises(ValueError, match="use each object's geometry"):
        object_features(short, None, GEOMETRY)
    with pytest.raises(ValueError, match=r"unknown \['colour'\]"):
        BarrierConfig(object_features=("x", "y", "z", "tilt", "colour"))


@pytest.fixture(scope="module")
def mixed_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("mixed") / "mixed"
    collect(root, CollectRequest(scene=family("mixed", n_objects=4, area=(0.4, 0.4)).to_dict(), episodes=6, seed=2), progress=False)
    return root


@pytest.fixture(scope="module")
def geometric_folder(mixed_dataset, tmp_path_factory):
    """A tiny barrier with geometry features, fitted on a mixed-family dataset and published: its folder."""
    folder = tmp_path_factory.mktemp("geometric")
    L.seed_everything(0)
    dm = BarrierDataModule(dataset=str(mixed_dataset), history=6, batch_size=256, val_fraction=0.25)
    module = BarrierModule(BarrierConfig(history=6, object_features=GEOMETRY, **TINY))
    trainer = L.Trainer(max_epochs=1, accelerator="cpu", logger=False, default_root_dir=folder, enable_progress_bar=False, enable_model_summary=False)
    trainer.fit(module, datamodule=dm)
    trainer.save_checkpoint(folder / "geometric.ckpt")
    return publish(folder / "geometric.ckpt", "test-geometric", cards_dir=folder / "cards")


@pytest.fixture(scope="module")
def geometric(geometric_folder):
    return load_barrier(geometric_folder)


def test_a_geometry_barrier_trains_publishes_and_loads_with_its_features(geometric):
    assert geometric.config.object_features == GEOMETRY
    assert geometric.object_mean.shape == (7,)
    assert float(geometric.object_std[GEOMETRY.index("radius")]) < 0.05  # fitted on the family's radii, not left at 1
    assert geometric.record.envelope["radius"][0] < 0.04 and geometric.record.envelope["height"][1] > 0.25


def test_the_filter_needs_the_geometry_of_a_geometry_barrier(geometric):
    safety = SafetyFilter(geometric)
    objects = np.array([[0.05, 0.0, 0.10, 0.0], [0.5, 0.5, 0.07, 0.0]])
    u, info = safety.step([0.0, 0.0], objects, [0.01, 0.0])  # without them: the zero action, and why
    assert np.all(u == 0.0) and "sizes" in info["untrusted"]
    u, info = safety.step([0.0, 0.0], objects, [0.01, 0.0], sizes=[[0.04, 0.2], [0.05, 0.14]], push_height=0.09)
    assert np.all(np.isfinite(u)) and info["n_objects_evaluated"] >= 1 and np.isfinite(info["b_global"])


def test_a_geometry_barrier_runs_behind_the_gymnasium_wrapper_on_a_family_scene(geometric):
    import gymnasium as gym

    env = SafetyFilterWrapper(gym.make("dcbf/Clutter-v0", config=family("mixed", n_objects=6, area=(0.5, 0.5)), max_steps=5), geometric)
    observation, info = env.reset(seed=3)
    assert info["push_height"] == 0.09
    for _ in range(5):
        observation, _, terminated, truncated, info = env.step(np.array([0.01, 0.0]))
        assert np.isfinite(info["filter"]["b_global"]) or info["filter"]["n_objects_evaluated"] == 0
        if terminated or truncated:
            break


def test_the_papers_barriers_behave_as_before_when_given_geometry():
    """A shipped barrier with the paper's features: sizes and push height only feed the envelope checks."""
    barrier = dcbf_zoo.load_barrier("bottles4-hold10-refined-s0.01")
    objects = np.array([[0.07, 0.0, 0.1, 0.05], [0.3, 0.1, 0.1, 0.0]])
    plain = SafetyFilter(barrier).step([0.0, 0.0], objects, [0.01, 0.0])
    given = SafetyFilter(barrier).step([0.0, 0.0], objects, [0.01, 0.0], sizes=[[0.05, 0.2]] * 2, push_height=0.12)
    np.testing.assert_array_equal(plain[0], given[0])
    assert plain[1]["b_global"] == given[1]["b_global"]


def test_geometry_features_refuse_data_without_push_heights(mixed_dataset, tmp_path):
    table = tmp_path / "steps"
    written, _ = write_steps(dcbf_zoo.open_dataset(mixed_dataset), table, parquet=True)
    import pyarrow.parquet as pq

    steps = pq.read_table(str(written)).drop_columns(["push_height"])
    pq.write_table(steps, str(written))
    import_steps(written, tmp_path / "unknown-push", license="cc-by-4.0", source="a table without push heights")
    dm = BarrierDataModule(dataset=str(tmp_path / "unknown-push"), history=6, batch_size=256, val_fraction=0.25)
    module = BarrierModule(BarrierConfig(history=6, object_features=GEOMETRY, **TINY))
    trainer = L.Trainer(max_epochs=1, accelerator="cpu", logger=False, default_root_dir=tmp_path, enable_progress_bar=False, enable_model_summary=False)
    with pytest.raises(ValueError, match="some samples do not record them"):
        trainer.fit(module, datamodule=dm)


def test_a_refinement_round_re_simulates_with_a_geometry_barrier(geometric_folder, mixed_dataset, tmp_path):
    import shutil

    from dcbf_zoo.refinement.round import RefineConfig, refine

    root = tmp_path / "mixed"
    shutil.copytree(mixed_dataset, root)
    entry = refine(root, str(geometric_folder), RefineConfig(samples=3, band=10.0, branches=2, hold=2), progress=False)
    assert entry["kind"] == "refinement" and entry["counts"]["episodes"] >= 1
    assert dcbf_zoo.open_dataset(root).versions[-1] == entry["id"]
