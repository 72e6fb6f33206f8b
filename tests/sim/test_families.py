"""Scene families: object kinds drawn per object, and the uniform, rows and clusters layouts."""

from __future__ import annotations

import json

import numpy as np
import pytest

from dcbf_zoo.data import open_dataset
from dcbf_zoo.data.collect import CollectRequest, collect
from dcbf_zoo.data.validate import validate_dataset
from dcbf_zoo.runtime.envelope import Envelope
from dcbf_zoo.sim import ClutterWorld
from dcbf_zoo.sim.config import FAMILY_DEFAULTS, ObjectKind, SceneConfig, SceneConfigError
from dcbf_zoo.sim.families import FAMILIES, family, push_fraction
from dcbf_zoo.sim.tasks import make_episode

KINDS = (ObjectKind(radius=(0.03, 0.035), height=(0.25, 0.30), mass=(0.5, 1.0), share=1.0), ObjectKind(radius=(0.05, 0.06), height=(0.12, 0.16), mass=(1.0, 2.0), share=3.0))


def clearances(spec) -> np.ndarray:
    """Each pair's gap between the discs, m (the diagonal left out)."""
    gaps = np.hypot(*(spec.positions[:, None] - spec.positions[None]).transpose(2, 0, 1)) - spec.radius[:, None] - spec.radius[None]
    return gaps[~np.eye(len(gaps), dtype=bool)]


def test_the_paper_scene_reads_writes_and_samples_as_before():
    config = SceneConfig(n_objects=10, area=(0.8, 0.8))
    assert not set(FAMILY_DEFAULTS) & set(config.to_dict())  # old dicts, run ids and cards unchanged
    assert SceneConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    spec, _ = make_episode(config, 7)
    assert np.all(spec.radius == 0.05) and np.all(spec.height == 0.20)
    assert family("bottles", n_objects=10, area=(0.8, 0.8)) == config


@pytest.mark.parametrize("layout", ["uniform", "rows", "clusters"])
def test_every_layout_places_objects_of_every_kind_apart_and_inside_the_area(layout):
    config = SceneConfig(n_objects=30, area=(1.2, 1.2), kinds=KINDS, layout=layout)
    spec, _ = make_episode(config, 11)
    again, _ = make_episode(config, 11)
    assert np.array_equal(spec.positions, again.positions) and np.array_equal(spec.mass, again.mass)  # same seed, same scene
    assert clearances(spec).min() >= config.placement_gap - 1e-12
    assert np.all(np.abs(spec.positions) + spec.radius[:, None] <= np.array(config.area) / 2 + 1e-12)
    thin = spec.radius <= 0.035
    assert np.all((spec.height[thin] >= 0.25) & (spec.height[thin] <= 0.30) & (spec.mass[thin] <= 1.0))
    assert np.all((spec.height[~thin] >= 0.12) & (spec.height[~thin] <= 0.16) & (spec.mass[~thin] >= 1.0))
    assert 10 <= int((~thin).sum()) <= 29  # share 3:1


def test_rows_stand_across_the_tasks_with_small_gaps():
    config = SceneConfig(n_objects=24, area=(1.0, 1.0), kinds=(ObjectKind(radius=(0.04, 0.04), height=(0.2, 0.2)),), layout="rows")
    spec, task = make_episode(config, 3)
    rows = np.unique(spec.positions[:, 0].round(9))
    assert 2 <= len(rows) <= 3  # rows along y, so a task from -x to +x crosses every one
    assert abs(task.goal[0] - task.start[0]) > 1.0
    for x in rows:
        y = np.sort(spec.positions[np.isclose(spec.positions[:, 0], x), 1])
        gaps = np.diff(y) - 0.08
        assert np.all((gaps >= 0.005 - 1e-9) & (gaps <= 0.03 + 1e-9))
    between = np.diff(rows) - 0.08
    assert np.all((between >= 0.02 - 1e-9) & (between <= 0.04 + 1e-9))


def test_family_fields_are_checked_by_name():
    with pytest.raises(SceneConfigError, match=r"SceneConfig.kinds\[1\].radius=\(0.03, 0.9\) is out of range"):
        SceneConfig(kinds=(KINDS[0], {"radius": (0.03, 0.9)}))
    with pytest.raises(SceneConfigError, match=r"SceneConfig.kinds\[0\]: unknown ObjectKind field\(s\) \['size'\]"):
        SceneConfig(kinds=({"size": 1},))
    with pytest.raises(SceneConfigError, match="SceneConfig.layout='grid': expected one of uniform, rows, clusters"):
        SceneConfig(layout="grid")
    with pytest.raises(SceneConfigError, match=r"SceneConfig.clusters=0 is out of range"):
        SceneConfig(clusters=0)
    with pytest.raises(SceneConfigError, match=r"SceneConfig.row_gap=\(0.03, 0.01\) is out of range"):
        SceneConfig(row_gap=(0.03, 0.01))
    with pytest.raises(SceneConfigError, match=r"holds 1 to \d+ objects of these kinds"):
        SceneConfig(n_objects=40, area=(0.5, 0.5), kinds=KINDS)
    with pytest.raises(SceneConfigError, match=r"need \d rows, .* m deep along x; the area is 0.2 m"):
        make_episode(SceneConfig(n_objects=6, area=(0.2, 0.4), kinds=KINDS[:1], layout="rows", row_spacing=(0.08, 0.1)), 0)
    with pytest.raises(SceneConfigError, match="scene family 'pantry': expected one of bottles"):
        family("pantry")


def test_every_named_family_pushes_between_a_third_and_four_fifths_of_its_objects_heights():
    for name in FAMILIES:
        if "objects_from" in FAMILIES[name]:
            continue  # a library's household items (2-25 cm) span more than one push height can meet so
        low, high = push_fraction(family(name))
        assert 0.3 <= low <= high <= 0.8, name


def test_a_mixed_family_scene_settles_upright_and_collects_into_a_valid_dataset(tmp_path):
    config = family("mixed", n_objects=6, area=(0.5, 0.5))
    spec, _ = make_episode(config, 2)
    world = ClutterWorld(spec, config)
    world.reset(np.array([-0.3, 0.0]))
    objects = world.object_states()
    assert np.all(objects[:, 3] < 1e-3)  # every object stands after the settle steps
    np.testing.assert_allclose(objects[:, 2], spec.height / 2, atol=2e-3)
    collect(tmp_path / "mixed", CollectRequest(scene=config.to_dict(), episodes=2, seed=1), progress=False)
    assert validate_dataset(tmp_path / "mixed") == []
    version = open_dataset(tmp_path / "mixed")
    assert version.parts[0].scene_config == config
    envelope = Envelope.of_dataset(version)
    radius = version.parts[0].read("episodes/radius")
    assert envelope.radius == (radius.min(), radius.max()) and envelope.mass == (0.5, 2.0) and envelope.push_height == (0.09, 0.09)
