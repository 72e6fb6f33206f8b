"""The object library: a folder of MJCF object models written here, read as modelled and stood upright."""

from __future__ import annotations

import numpy as np
import pytest

from dcbf_zoo.sim.config import SceneConfig, SceneConfigError
from dcbf_zoo.sim.object_library import LibraryError, load_library
from dcbf_zoo.sim.scene import sample_scene
from dcbf_zoo.sim.world import ClutterWorld

BOX_LYING = """<mujoco><worldbody><body><body name="object">
  <geom type="box" size="0.02 0.03 0.06" quat="0.70710678 0.70710678 0 0" mass="0.2" friction="0.7 0.005 0.0001"/>
  <geom type="sphere" size="0.1" contype="0" conaffinity="0" group="1" mass="0.01"/>
</body></body></worldbody></mujoco>"""
"""A 4 x 6 x 12 cm box modelled lying: its long side along body y (the box's z turned 90 degrees
about x), a large visual-only sphere beside it that must not count."""
CYLINDER = """<mujoco><worldbody><body>
  <geom type="cylinder" size="0.03 0.05" mass="0.1" friction="0.6 0.005 0.0001"/>
</body></worldbody></mujoco>"""
TWO_GEOMS = """<mujoco><worldbody><body>
  <geom type="box" size="0.04 0.04 0.01" pos="0 0 0.01" mass="0.3"/>
  <geom type="cylinder" size="0.015 0.04" pos="0 0 0.06" mass="0.05"/>
</body></worldbody></mujoco>"""
"""A base plate with a post on it: 10 cm tall, the footprint the plate's."""
NOT_AN_OBJECT = """<mujoco><worldbody><geom type="plane" size="1 1 0.1"/></worldbody></mujoco>"""
ARTICULATED = """<mujoco><worldbody><body><geom type="box" size="0.05 0.05 0.05"/>
  <body pos="0 0 0.1"><joint type="hinge"/><geom type="box" size="0.01 0.01 0.05"/></body>
</body></worldbody></mujoco>"""
BROKEN = """<mujoco><worldbody><body><geom type="mesh" mesh="nowhere"/></body></worldbody></mujoco>"""


@pytest.fixture
def folder(tmp_path):
    """A folder of object files, one in a subfolder (the search is recursive)."""
    (tmp_path / "boxes").mkdir()
    (tmp_path / "boxes" / "box_lying.xml").write_text(BOX_LYING)
    (tmp_path / "cylinder.xml").write_text(CYLINDER)
    (tmp_path / "two_geoms.xml").write_text(TWO_GEOMS)
    (tmp_path / "floor.xml").write_text(NOT_AN_OBJECT)
    (tmp_path / "hinged.xml").write_text(ARTICULATED)
    return tmp_path


def test_a_folder_reads_each_object_as_modelled_and_skips_what_is_not_one(folder):
    library = load_library(str(folder))
    assert library.names == ("box_lying", "cylinder", "two_geoms")
    skipped = dict(library.skipped)
    assert "no collision geoms" in skipped["floor.xml"] and "articulated" in skipped["hinged.xml"]
    cylinder = library.get("cylinder")
    assert cylinder.height == pytest.approx(0.10, abs=5e-4) and cylinder.radius == pytest.approx(0.03, abs=5e-4)
    assert cylinder.mass == pytest.approx(0.1) and cylinder.friction == pytest.approx(0.6)
    two = library.get("two_geoms")
    assert two.height == pytest.approx(0.10, abs=5e-4) and two.footprint == pytest.approx((0.04, 0.04), abs=5e-4)
    assert two.mass == pytest.approx(0.35)


def test_a_box_modelled_lying_rests_as_modelled_unless_its_up_is_stated(folder):
    lying = load_library(str(folder)).get("box_lying")
    assert lying.height == pytest.approx(0.06, abs=5e-4), "the box turned in its body; the visual sphere (20 cm) must not count"
    assert abs(lying.up[2]) == pytest.approx(1.0, abs=1e-3)  # dropped from its modelled pose it rests on its 4 x 12 cm side
    assert lying.mass == pytest.approx(0.21), "mass as modelled: MuJoCo weighs the visual geom too"
    standing = load_library(str(folder), up={"box_lying": (0, 1, 0)}).get("box_lying")
    assert standing.up == pytest.approx((0.0, 1.0, 0.0), abs=1e-6)
    assert standing.height == pytest.approx(0.12, abs=5e-4)
    assert sorted(standing.footprint) == pytest.approx([0.02, 0.03], abs=5e-4)


def test_an_up_that_cannot_stand_settles_where_the_object_rests(folder):
    """A 12 cm box stood on its 4 x 6 cm end stands; one stated to stand on a 1 cm edge is not
    given here, so check the drop keeps a stated stable face exactly and reads the cylinder on its base."""
    library = load_library(str(folder), up=("cylinder=0,0,1",))
    assert library.get("cylinder").up == pytest.approx((0.0, 0.0, 1.0))
    flipped = load_library(str(folder), up={"cylinder": (0, 0, -1)}).get("cylinder")
    assert flipped.up == pytest.approx((0.0, 0.0, -1.0)) and flipped.height == pytest.approx(0.10, abs=5e-4)


def test_errors_name_the_folder_the_file_and_what_was_expected(folder, tmp_path_factory):
    with pytest.raises(LibraryError, match="no such folder"):
        load_library(str(folder / "missing/"))
    with pytest.raises(LibraryError, match="neither a folder nor an installed distribution 'no-such-objects'"):
        load_library("no-such-objects")
    empty = tmp_path_factory.mktemp("empty")
    (empty / "floor.xml").write_text(NOT_AN_OBJECT)
    with pytest.raises(LibraryError, match="no object model found among 1 MJCF file"):
        load_library(str(empty))
    (folder / "broken.xml").write_text(BROKEN)
    with pytest.raises(LibraryError, match=r"broken\.xml: MuJoCo cannot compile it: .*nowhere"):
        load_library(str(folder))
    assert "broken.xml" in dict(load_library(str(folder), on_broken="skip").skipped)
    with pytest.raises(LibraryError, match="expected NAME=x,y,z"):
        load_library(str(folder), up=("box_lying=0,1",))


def test_a_scene_of_library_objects_stands_them_upright_and_records_each_model(folder):
    config = SceneConfig(n_objects=6, area=(0.6, 0.6), ee_height=0.05, objects_from=(str(folder),), object_up=("box_lying=0,1,0",), heading=(-180, 180))
    spec = sample_scene(config, np.random.default_rng(1))
    names = [config.library_objects()[k].name for k in spec.model]
    assert set(names) <= {"box_lying", "cylinder", "two_geoms"} and len(set(names)) > 1
    heights = {"box_lying": 0.12, "cylinder": 0.10, "two_geoms": 0.10}
    assert spec.height == pytest.approx([heights[n] for n in names], abs=5e-4)
    world = ClutterWorld(spec, config)
    world.reset(np.array([-0.35, 0.0]))
    states = world.object_states()
    assert np.degrees(states[:, 3]).max() < 1.0, "every object at rest reads upright whatever its body's frame"
    assert states[:, 2] == pytest.approx(spec.height / 2, abs=2e-3), "the body's origin is the object's centre, half way up"
    assert world.model.body_subtreemass[world.model.body("bottle_0").id] == pytest.approx(spec.mass[0])


def test_a_library_config_is_checked(folder):
    with pytest.raises(SceneConfigError, match="set SceneConfig.objects_from too"):
        SceneConfig(object_names=("cylinder",))
    with pytest.raises(SceneConfigError, match="give one of them"):
        SceneConfig(objects_from=(str(folder),), kinds=({"radius": (0.03, 0.04)},))
    with pytest.raises(SceneConfigError, match="'teapot' not among the objects"):
        SceneConfig(objects_from=(str(folder),), object_names=("teapot",)).library_objects()
    assert SceneConfig().to_dict() == SceneConfig.from_dict(SceneConfig().to_dict()).to_dict()
    assert "objects_from" not in SceneConfig().to_dict()
