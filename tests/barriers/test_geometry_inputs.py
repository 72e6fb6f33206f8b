"""The optional geometry inputs (issue 33.3): mass, footprint extent along the push, centre-of-mass
height; read from a real MuJoCo scene, fed to a barrier, and absent from every barrier trained before."""

from __future__ import annotations

from dataclasses import replace

import lightning as L
import numpy as np
import pytest
import torch

from dcbf_zoo.barriers.configuration_dcbf import BarrierConfig
from dcbf_zoo.barriers.features import EXTRA, GEOMETRY, object_features
from dcbf_zoo.data.collect import CollectRequest, collect
from dcbf_zoo.sim.config import ObjectKind, SceneConfig
from dcbf_zoo.sim.families import family
from dcbf_zoo.sim.scene import sample_scene
from dcbf_zoo.sim.world import ClutterWorld
from dcbf_zoo.training import BarrierDataModule, BarrierModule
from dcbf_zoo.training.geometry_inputs import episode_extras
from dcbf_zoo.zoo import load_barrier

BUTTER = """<mujoco><worldbody><body name="butter">
  <geom type="box" size="0.06 0.0085 0.03" mass="0.1"/>
</body></worldbody></mujoco>"""
"""A butter box stood on its long edge: 12 cm long, 1.7 cm thick, 6 cm tall, 100 g."""


def test_extra_features_read_the_three_further_columns_as_documented():
    history = torch.zeros(2, 3, 4)
    geometry = torch.tensor([[0.05, 0.2, 0.1, 0.5, 0.02, 0.06], [0.03, 0.1, 0.05, 0.01, 0.03, 0.05]])
    values = object_features(history, geometry, (*GEOMETRY, *EXTRA))
    names = [*GEOMETRY, *EXTRA]
    torch.testing.assert_close(values[:, 0, names.index("mass")], torch.log10(geometry[:, 3]))
    torch.testing.assert_close(values[:, 0, names.index("extent")], geometry[:, 4])
    torch.testing.assert_close(values[:, 0, names.index("com")], geometry[:, 5] / geometry[:, 1])
    # a barrier of the older features reads the first three columns only, whatever follows them
    torch.testing.assert_close(object_features(history, geometry, GEOMETRY), object_features(history, geometry[:, :3], GEOMETRY))


def test_a_barrier_that_reads_extent_refuses_three_columns_and_names_them():
    config = BarrierConfig(object_features=(*GEOMETRY, "extent"))
    assert config.geometry_columns == 6 and BarrierConfig(object_features=GEOMETRY).geometry_columns == 3
    with pytest.raises(ValueError, match="read 6 geometry columns.*mass.*extent.*got 3"):
        object_features(torch.zeros(1, 3, 4), torch.ones(1, 3), config.object_features)


def test_shipped_barriers_load_as_before_and_read_three_columns():
    barrier = load_barrier("recommended")
    assert barrier.config.geometry_columns == 3 and not set(EXTRA) & set(barrier.config.object_features)


def test_a_thin_box_reads_its_half_thickness_pushed_on_its_face_and_half_length_on_its_end(tmp_path):
    (tmp_path / "butter.xml").write_text(BUTTER)
    config = SceneConfig(objects_from=(str(tmp_path),), n_objects=1, area=(0.3, 0.3), ee_height=0.03)
    spec = sample_scene(config, np.random.default_rng(0))
    spec = replace(spec, positions=np.zeros((1, 2)), yaw=np.zeros(1))  # the box's long side along x
    world = ClutterWorld(spec, config)
    objects = np.array([[[0.0, 0.0, 0.03, 0.0]]] * 2)
    robot = np.array([[0.0, -0.2], [-0.2, 0.0]])  # pushing along +y (the thin way), then along +x (the long way)
    extras = episode_extras(world, objects, robot, spec.radius)
    mass, extent, com = extras[..., 0], extras[..., 1], extras[..., 2]
    assert mass == pytest.approx(0.1)
    assert extent[0, 0] == pytest.approx(0.0085, abs=1e-4) and extent[1, 0] == pytest.approx(0.06, abs=1e-4)
    assert com == pytest.approx(0.03, abs=1e-3)


def test_a_barrier_reading_extent_trains_on_a_collected_dataset_with_six_columns(tmp_path):
    """Collected in real MuJoCo (generated light objects), cut with extra_geometry: every sample's
    geometry has six finite columns whose mass is the drawn one, and a barrier naming `extent` fits."""
    kind = ObjectKind(radius=(0.02, 0.03), height=(0.06, 0.12), mass=(0.01, 0.2))
    scene = family("bottles", n_objects=3, area=(0.3, 0.3), ee_height=0.04, kinds=(kind,))
    collect(tmp_path / "light", CollectRequest(scene=scene.to_dict(), episodes=3, seed=0), progress=False)
    dm = BarrierDataModule(dataset=str(tmp_path / "light"), history=4, batch_size=128, val_fraction=0.34, extra_geometry=True)
    dm.setup()
    w = dm.transitions.windows(np.arange(len(dm.transitions)))
    assert w["geometry"].shape == (len(dm.transitions), 6) and np.isfinite(w["geometry"]).all()
    assert 0.01 <= w["geometry"][:, 3].min() and w["geometry"][:, 3].max() <= 0.2
    assert np.allclose(w["geometry"][:, 4], w["geometry"][:, 0], atol=1e-3), "a cylinder reaches its radius along any push"
    module = BarrierModule(BarrierConfig(history=4, object_features=(*GEOMETRY, "extent"), lstm_hidden=8, robot_hidden=(8,), head_hidden=(8,)))
    L.Trainer(max_epochs=1, accelerator="cpu", logger=False, enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False).fit(
        module, datamodule=dm
    )
    assert module.barrier.object_mean.shape == (8,) and torch.isfinite(module.barrier.object_std).all()
