"""The geometry of a body read from a compiled MjModel (dcbf_zoo.sim.model_geometry): every
geom's pose in its body, rigid child bodies, visual geoms left out, round geoms within 1 mm."""

import math

import mujoco
import numpy as np
import pytest

from dcbf_zoo.sim.model_geometry import body_geometry, collision_geoms, collision_points

MM = 1e-3


def compiled(body_xml: str, assets: str = "") -> mujoco.MjModel:
    """A model whose worldbody holds a free body named "thing" made of `body_xml`."""
    return mujoco.MjModel.from_xml_string(
        f"<mujoco><asset>{assets}</asset><worldbody><body name='thing'><freejoint/>{body_xml}</body></worldbody></mujoco>"
    )


def thing(model) -> int:
    return mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "thing")


def test_a_box_turned_about_y_reads_its_true_height():
    # half-sizes 1 x 2 x 5 cm, turned 90 deg about y: its 5 cm half-extent lies along the body's x
    model = compiled("<geom type='box' size='0.01 0.02 0.05' quat='0.7071068 0 0.7071068 0' pos='0 0 0.01'/>")
    g = body_geometry(model, thing(model))
    assert abs(g.height - 0.02) < MM
    assert abs(g.bottom - 0.0) < MM
    np.testing.assert_allclose(g.footprint, [0.05, 0.02], atol=MM)
    np.testing.assert_allclose(g.centre, [0, 0, 0.01], atol=MM)
    assert abs(g.radius - math.hypot(0.05, 0.02)) < MM


def test_the_old_reading_of_that_box_is_wrong_so_the_test_can_fail():
    """geom_aabb is in the geom's frame: offsetting it by geom_pos alone (the old reader) reads 10 cm."""
    model = compiled("<geom type='box' size='0.01 0.02 0.05' quat='0.7071068 0 0.7071068 0'/>")
    assert abs(2 * model.geom_aabb[0, 5] - 0.02) > 0.05


@pytest.mark.parametrize("tilt_deg", [0.0, 30.0, 90.0])
def test_a_cylinder_turned_about_x_reads_its_extents(tilt_deg):
    a, r, h = math.radians(tilt_deg), 0.03, 0.06
    quat = f"{math.cos(a / 2)} {math.sin(a / 2)} 0 0"
    model = compiled(f"<geom type='cylinder' size='{r} {h}' quat='{quat}'/>")
    g = body_geometry(model, thing(model))
    assert abs(g.height - 2 * (h * math.cos(a) + r * math.sin(a))) < MM
    # seen from above: along x the circle's diameter, along y the tilted projection
    along_y = h * math.sin(a) + r * math.cos(a)
    np.testing.assert_allclose(sorted(g.footprint), sorted([r, along_y]), atol=MM)


def test_an_upright_cylinder_reads_its_radius_along_its_own_axes():
    model = compiled("<geom type='cylinder' size='0.05 0.1'/>")
    g = body_geometry(model, thing(model))
    np.testing.assert_allclose(g.footprint, [0.05, 0.05], atol=1e-9)
    assert abs(g.radius - 0.05) < 1e-9 and abs(g.height - 0.2) < 1e-9


def test_a_capsule_and_a_sphere_read_within_a_millimetre_whatever_the_up():
    model = compiled("<geom type='capsule' size='0.02 0.05' pos='0 0 0.07'/><geom type='sphere' size='0.3' pos='0 0 -1'/>")
    capsule = compiled("<geom type='capsule' size='0.02 0.05' pos='0 0 0.07'/>")
    g = body_geometry(capsule, thing(capsule))
    assert abs(g.height - 0.14) < MM and abs(g.bottom) < MM and abs(g.radius - 0.02) < MM
    rng = np.random.default_rng(0)
    ball = compiled("<geom type='sphere' size='0.3'/>")
    for up in rng.normal(size=(5, 3)):
        g = body_geometry(ball, thing(ball), up=up)
        assert abs(g.height - 0.6) < MM and abs(g.radius - 0.3) < MM
    assert len(collision_geoms(model, thing(model))) == 2


def test_an_ellipsoid_turned_reads_its_support_extent():
    a = math.radians(40)
    sizes = np.array([0.02, 0.03, 0.05])
    model = compiled(f"<geom type='ellipsoid' size='{sizes[0]} {sizes[1]} {sizes[2]}' quat='{math.cos(a / 2)} 0 {math.sin(a / 2)} 0'/>")
    g = body_geometry(model, thing(model))
    z_in_geom = np.array([-math.sin(a), 0.0, math.cos(a)])  # world z in the geom's frame
    exact = 2 * math.sqrt(np.sum((z_in_geom * sizes) ** 2))  # an ellipsoid's width along a unit direction
    assert g.height <= exact + 1e-9 and exact - g.height < MM


def test_a_mesh_reads_by_its_vertices_wherever_the_compiler_put_its_frame():
    # a 4 x 2 x 6 cm block as a mesh whose vertices are off its centre: MuJoCo recentres the mesh
    # and moves the geom's frame; the points must land back where the vertices were
    corners = [(x, y, z) for x in (0.1, 0.14) for y in (0, 0.02) for z in (0.03, 0.09)]
    vertices = " ".join(f"{x} {y} {z}" for x, y, z in corners)
    model = compiled("<geom type='mesh' mesh='block'/>", f"<mesh name='block' vertex='{vertices}'/>")
    points = collision_points(model, thing(model))
    np.testing.assert_allclose(points.min(axis=0), [0.1, 0, 0.03], atol=1e-6)
    np.testing.assert_allclose(points.max(axis=0), [0.14, 0.02, 0.09], atol=1e-6)
    g = body_geometry(model, thing(model))
    assert abs(g.height - 0.06) < 1e-6 and abs(g.bottom - 0.03) < 1e-6
    np.testing.assert_allclose(g.centre, [0.12, 0.01, 0.06], atol=1e-6)
    np.testing.assert_allclose(g.footprint, [0.02, 0.01], atol=1e-6)


def test_several_geoms_and_a_rigid_child_body_count_a_jointed_one_does_not():
    model = compiled(
        "<geom type='box' size='0.02 0.02 0.05'/>"
        "<body name='cap' pos='0 0 0.05' quat='0.7071068 0.7071068 0 0'><geom type='cylinder' size='0.01 0.03'/></body>"
        "<body name='flap' pos='0 0 0.5'><joint type='hinge'/><geom type='box' size='0.3 0.3 0.3'/></body>"
    )
    body = thing(model)
    cap = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "cap")
    assert set(model.geom_bodyid[collision_geoms(model, body)]) == {body, cap}
    g = body_geometry(model, body)
    # the cap is a cylinder of radius 1 cm lying along y on top of the box: it reaches 6 cm
    assert abs(g.height - 0.11) < MM and abs(g.bottom + 0.05) < MM
    np.testing.assert_allclose(g.footprint, [0.03, 0.02], atol=MM)
    assert g.mass == pytest.approx(float(model.body_subtreemass[body]))


def test_a_visual_only_geom_is_left_out():
    model = compiled(
        "<geom type='box' size='0.02 0.03 0.04'/>"
        "<geom type='sphere' size='0.5' contype='0' conaffinity='0' group='1'/>"
    )
    body = thing(model)
    assert list(collision_geoms(model, body)) == [0]
    g = body_geometry(model, body)
    assert abs(g.height - 0.08) < 1e-9 and abs(g.radius - math.hypot(0.02, 0.03)) < 1e-9


def test_up_is_taken_along_the_axis_given():
    model = compiled("<geom type='box' size='0.01 0.02 0.05'/>")
    g = body_geometry(model, thing(model), up=(0, 0, -3))
    assert abs(g.height - 0.1) < 1e-9 and abs(g.bottom + 0.05) < 1e-9
    np.testing.assert_allclose(g.up, [0, 0, -1])
    sideways = body_geometry(model, thing(model), up=(1, 0, 0))
    assert abs(sideways.height - 0.02) < 1e-9
    np.testing.assert_allclose(sideways.footprint, [0.05, 0.02], atol=1e-9)


def test_a_footprint_turned_inside_the_body_is_found_by_its_own_directions():
    a = math.radians(30)
    model = compiled(f"<geom type='box' size='0.05 0.01 0.02' quat='{math.cos(a / 2)} 0 0 {math.sin(a / 2)}'/>")
    g = body_geometry(model, thing(model))
    np.testing.assert_allclose(g.footprint, [0.05, 0.01], atol=1e-9)
    assert abs(abs(g.footprint_axes[0] @ [math.cos(a), math.sin(a), 0]) - 1) < 1e-9


def test_bad_input_is_named():
    model = compiled("<geom type='box' size='0.01 0.02 0.05'/>")
    with pytest.raises(ValueError, match="up="):
        body_geometry(model, thing(model), up=(0, 0, 0))
    with pytest.raises(ValueError, match="up="):
        body_geometry(model, thing(model), up=(0, 1))
    with pytest.raises(ValueError, match="not a body"):
        body_geometry(model, 7)
    bare = compiled("<geom type='box' size='0.01 0.02 0.05' contype='0' conaffinity='0'/>")
    assert body_geometry(bare, thing(bare)).height == 0.0
