"""Scenes of library objects: object models made by others (`SceneConfig.objects_from`).

A scene draws each object's model uniformly from its config's `library_objects()`, a heading
about its up (uniform over the circle), and its place as the layout asks, from the disc that
holds its footprint (`LibraryObject.radius`, about the footprint's centre). Its `SceneSpec`
records the model (`model`, an index into `library_objects()`) and the turn (`yaw`) of each
object, with radius, height, mass and friction filled from the model as read, so every reader
of a spec keeps working.

Its MJCF is the package's own table and end effector with one free body per object, named
`bottle_<i>` as the generated objects are (their free joints lead qpos, in object order), each
holding its model attached (MjSpec attach, prefix `bottle_<i>/`) so that the model's up lies
along the body's z and its footprint's centre, half way up, at the body's origin: the body's
tilt is the object's tilt from upright, and its height is the centre's. The models come as
modelled (collision geoms, masses and inertia, frictions, contact parameters); visual-only
geoms are dropped, so a rendered library scene draws the collision geoms.
"""

from __future__ import annotations

from dataclasses import replace

import mujoco
import numpy as np

from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.heading import yaw_quat
from dcbf_zoo.sim.object_library import mount
from dcbf_zoo.sim.scene import SceneSpec, place_layout, scene_mjcf


def sample_library_scene(config: SceneConfig, rng: np.random.Generator) -> SceneSpec:
    """One episode's objects: models drawn uniformly, headings about their up, places by layout."""
    objects = config.library_objects()
    n = config.n_objects
    which = rng.integers(len(objects), size=n)
    drawn = [objects[k] for k in which]
    radius = np.array([o.radius for o in drawn])
    friction = np.array([o.friction for o in drawn])
    yaw = rng.uniform(-np.pi, np.pi, size=n)
    positions = place_layout(radius, config, rng)
    return SceneSpec(
        positions=positions, radius=radius, height=np.array([o.height for o in drawn]), mass=np.array([o.mass for o in drawn]),
        static_friction=friction, dynamic_friction=friction.copy(), model=which, yaw=yaw,
    )


def library_spec(spec: SceneSpec, config: SceneConfig, robot_xy: tuple[float, float] = (0.0, 0.0), end_effector: bool = True) -> mujoco.MjSpec:
    """The MjSpec of a scene of library objects: the table and end effector of `scene_mjcf`, then
    one free body per object with its model mounted upright in it."""
    objects = config.library_objects()
    if int(spec.model.max(initial=-1)) >= len(objects) or np.any(spec.model < 0):
        raise ValueError(
            f"SceneSpec.model={spec.model.tolist()}: expected indices 0..{len(objects) - 1} into the {len(objects)} objects of "
            f"{', '.join(config.objects_from)}"
        )
    empty = replace(SceneSpec.uniform(np.zeros((0, 2)), config), heading=spec.heading)
    scene = mujoco.MjSpec.from_string(scene_mjcf(empty, config, robot_xy, end_effector))
    for i in range(spec.n_objects):
        x, y = spec.positions[i]
        body = scene.worldbody.add_body(
            name=f"bottle_{i}", pos=[float(x), float(y), float(spec.height[i]) / 2], quat=yaw_quat(spec.heading + float(spec.yaw[i])),
        )
        body.add_freejoint()
        found = objects[int(spec.model[i])]
        mount(body, found.spec(), found, f"bottle_{i}/")
    return scene


def library_mjcf(spec: SceneSpec, config: SceneConfig, robot_xy: tuple[float, float] = (0.0, 0.0), end_effector: bool = True) -> str:
    """`library_spec` as MJCF text (asset files by absolute path), what `scene_mjcf` returns for it."""
    return library_spec(spec, config, robot_xy, end_effector).to_xml()
