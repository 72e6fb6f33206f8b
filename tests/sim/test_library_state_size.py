"""Scenes of a library whose models nest their geoms in different numbers of bodies have one state size."""

from __future__ import annotations

import numpy as np

from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.scene import sample_scene
from dcbf_zoo.sim.world import ClutterWorld

NESTED = """<mujoco><worldbody><body><body name="object">
  <geom type="box" size="0.03 0.03 0.06" mass="0.4"/>
</body></body></worldbody></mujoco>"""
"""A box inside a wrapper body, as LIBERO's models come: two bodies."""
FLAT = """<mujoco><worldbody><body>
  <geom type="cylinder" size="0.03 0.05" mass="0.2"/>
</body></worldbody></mujoco>"""
"""A cylinder in one body."""


def test_every_scene_of_a_mixed_library_has_the_same_state_size(tmp_path):
    (tmp_path / "nested.xml").write_text(NESTED)
    (tmp_path / "flat.xml").write_text(FLAT)
    config = SceneConfig(objects_from=(str(tmp_path),), n_objects=3, area=(0.4, 0.4), ee_height=0.05)
    sizes, drawn = set(), set()
    for seed in range(6):
        spec = sample_scene(config, np.random.default_rng(seed))
        drawn.add(tuple(sorted(spec.model.tolist())))
        world = ClutterWorld(spec, config)
        sizes.add(world.get_state().shape)
        world.step(np.zeros(2))
        assert np.all(np.isfinite(world.object_states()))
    assert len(drawn) > 1, "the seeds drew the same mix of models: the test would prove nothing"
    assert len(sizes) == 1, f"state sizes {sorted(sizes)}: a dataset part stores one"
