"""Pictures of the clutter world: MuJoCo's offscreen renderer over the table, bottles coloured by tilt.

`WorldRenderer(world)` draws the world's current state as an (H, W, 3) uint8 array: a camera in
front of the table looking down at it (the robot crosses the picture from left to right), bottles
blue when upright, amber once they lean by 3 deg and red from the 15 deg threshold on, and any
`Arrow` markers (the filter's rejected and chosen moves, its candidate fan) and `Ring`s (an
object outlined: the one that bound the filter's choice); the end effector, hidden among the
bottles from most views, carries a pin up to a ball above them, where the arrows start.

On a machine without a display MuJoCo needs EGL (or OSMesa), chosen by `$MUJOCO_GL` when mujoco
is first imported; `import dcbf_zoo` sets `MUJOCO_GL=egl` there unless it is set already.
Shadows and multisampling are off by default: with the software rasteriser of a GPU-less machine
they cost most of the frame (40 bottles at 320x240 on one core: ~9 frames/s with both, ~150
without; `benchmarks/throughput.py render`).
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass

import mujoco
import numpy as np

from dcbf_zoo.display import headless
from dcbf_zoo.sim.heading import rotation
from dcbf_zoo.sim.tasks import REACH_TOLERANCE, SAFETY_THRESHOLD_DEG
from dcbf_zoo.sim.world import ClutterWorld

UPRIGHT = np.array([0.2, 0.45, 0.85, 1.0])
LEANING = np.array([0.95, 0.6, 0.05, 1.0])
TIPPED = np.array([0.85, 0.1, 0.1, 1.0])
LEAN_FROM_DEG = 3.0
"""From this tilt on a bottle is drawn leaning (amber), from the 15 deg threshold on tipped (red)."""


class RenderError(RuntimeError):
    """The renderer could not be made (no display and no EGL/OSMesa, or a size it cannot give)."""


@dataclass(frozen=True)
class Arrow:
    """A planar move drawn from `start` (x, y) along `move` (x, y), `scale` times longer than the move."""

    start: np.ndarray
    move: np.ndarray
    rgba: tuple[float, float, float, float]
    scale: float = 20.0
    width: float = 0.02


@dataclass(frozen=True)
class Ring:
    """A horizontal circle of `radius` about (x, y) `centre` at height `z`: an object outlined."""

    centre: np.ndarray
    radius: float
    z: float
    rgba: tuple[float, float, float, float]
    width: float = 0.004
    segments: int = 24


def tilt_colours(tilt_deg: np.ndarray) -> np.ndarray:
    """(N,) tilts in degrees -> (N, 4) RGBA: blue upright, amber leaning (from 3 deg), red tipped
    (from 15 deg). Three plain colours: a blend of blue and amber would pass through grey."""
    tilt = np.asarray(tilt_deg, dtype=np.float64)
    colours = np.tile(UPRIGHT, (len(tilt), 1))
    colours[tilt >= LEAN_FROM_DEG] = LEANING
    colours[tilt >= SAFETY_THRESHOLD_DEG] = TIPPED
    return colours


TABLE_TOP = (0.55, 0.42, 0.3, 1.0)
GOAL = (0.1, 0.75, 0.25, 1.0)
START = (0.45, 0.45, 0.45, 1.0)
ROBOT = np.array([0.1, 0.1, 0.1, 1.0])
ELEVATION = -68.0
"""Degrees below the horizon: steep enough to see the robot between bottles, shallow enough to see a bottle lean."""


def table_camera(world: ClutterWorld, elevation: float = ELEVATION) -> mujoco.MjvCamera:
    """A free camera in front of the table (at the table's -y) looking down at its centre, far enough
    back for the whole table to fit a 4:3 picture; it turns with a turned table, so that a task at
    any heading is drawn as the paper's are, crossing the picture from left to right."""
    sx, sy = world.config.table_size
    fovy = math.radians(float(world.model.vis.global_.fovy))
    half_height = math.tan(fovy / 2)  # of the view at unit distance; the width is 4/3 of it
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = (0.0, 0.0, 0.0)
    camera.distance = 1.15 * max(sx / 2 / (half_height * 4 / 3), sy / 2 * math.sin(math.radians(-elevation)) / half_height)
    camera.azimuth = 90.0 + math.degrees(world.spec.heading)  # along the table's +y: its x, start to goal, runs left to right
    camera.elevation = elevation
    return camera


def offscreen_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """`mujoco.Renderer`, through EGL on a headless machine even when mujoco was imported before
    dcbf_zoo could choose (MuJoCo then picked GLFW, which needs a display)."""
    module = sys.modules[mujoco.Renderer.__module__]  # where Renderer looks up its GLContext class
    contexts = getattr(module, "gl_context", None)
    chosen = getattr(contexts, "GLContext", None)
    if not (headless() and chosen is not None and chosen.__module__.startswith("mujoco.glfw")):
        return mujoco.Renderer(model, height, width)
    from mujoco.egl import GLContext as EGLContext

    contexts.GLContext = EGLContext  # for this construction only; restored below
    try:
        return mujoco.Renderer(model, height, width)
    finally:
        contexts.GLContext = chosen


class WorldRenderer:
    """Offscreen pictures of one ClutterWorld. `render()` draws its current state."""

    def __init__(
        self, world: ClutterWorld, width: int = 320, height: int = 240, task=None, shadows: bool = False, samples: int = 0
    ) -> None:
        """`task` (start and goal), when given, is marked on the table: grey start, green goal (2 cm, the reach tolerance)."""
        if not (16 <= width <= 4096 and 16 <= height <= 4096):
            raise RenderError(f"picture size {width}x{height}: expected 16 to 4096 pixels each way")
        self.world = world
        model = world.model
        # the offscreen buffer must hold the picture; this changes nothing the physics reads
        model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
        model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
        model.vis.quality.offsamples = samples
        # little specular light: a leaning bottle's top would shine white, hiding its colour
        model.vis.headlight.specular[:] = 0.05
        model.light_specular[:] = 0.05
        try:
            self._renderer = offscreen_renderer(model, width, height)
        except Exception as error:  # a missing libEGL, no display for GLFW, ...: one error type
            hint = " (no display: install libEGL, or set MUJOCO_GL=osmesa)" if headless() else ""
            raise RenderError(f"MuJoCo's offscreen renderer could not start{hint}: {type(error).__name__}: {error}") from error
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = shadows
        self._renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        self.camera = table_camera(world)
        self._bottles = np.array([mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, f"bottle_{i}") for i in range(world.n_objects)], dtype=int)
        model.geom_rgba[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, "end_effector")] = ROBOT  # red means tipped here
        self.task = task
        self.width, self.height = width, height

    def render(self, arrows: tuple[Arrow, ...] | list[Arrow] = (), rings: tuple[Ring, ...] | list[Ring] = ()) -> np.ndarray:
        """(height, width, 3) uint8 picture of the world as it is now, with the markers given."""
        world = self.world
        if len(self._bottles):
            world.model.geom_rgba[self._bottles] = tilt_colours(np.degrees(world.tilts()))
        self._renderer.update_scene(world.data, self.camera)
        self._add_table()
        self._add_pin()
        for arrow in arrows:
            self._add_arrow(arrow)
        for ring in rings:
            self._add_ring(ring)
        return self._renderer.render()

    @property
    def marker_height(self) -> float:
        """Above every bottle standing: where the robot's pin ends and arrows are drawn, never hidden."""
        return float(np.max(self.world.spec.height, initial=0.0)) + 0.04

    def _add_pin(self) -> None:
        """A thin stem from the end effector up to a ball above the bottles: the robot, seen through the clutter."""
        x, y = self.world.robot_xy
        top = self.marker_height
        scene = self._renderer.scene
        if scene.ngeom + 2 <= scene.maxgeom:
            stem = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(stem, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.zeros(9), ROBOT.astype(np.float32))
            mujoco.mjv_connector(stem, mujoco.mjtGeom.mjGEOM_CAPSULE, 0.004, np.array([x, y, self.world.config.ee_height]), np.array([x, y, top]))
            scene.ngeom += 1
            self._add_geom(mujoco.mjtGeom.mjGEOM_SPHERE, (0.018, 0.018, 0.018), (x, y, top), ROBOT)

    def _add_geom(self, kind: int, size, pos, rgba, yaw: float = 0.0) -> None:
        scene = self._renderer.scene
        if scene.ngeom < scene.maxgeom:
            mat = np.eye(3)
            if yaw:
                mat[:2, :2] = rotation(yaw)
            mat = mat.ravel()
            mujoco.mjv_initGeom(scene.geoms[scene.ngeom], kind, np.asarray(size, np.float64), np.asarray(pos, np.float64), mat, np.asarray(rgba, np.float32))
            scene.ngeom += 1

    def _add_table(self) -> None:
        """The table top (the plane around it is the floor), and the task's start and goal."""
        sx, sy = self.world.config.table_size
        # 0.5 mm thick about z = 0: it hides under the bottles' bases without fighting the plane
        self._add_geom(mujoco.mjtGeom.mjGEOM_BOX, (sx / 2, sy / 2, 0.0005), (0.0, 0.0, 0.0), TABLE_TOP, yaw=self.world.spec.heading)
        if self.task is not None:
            for (x, y), rgba in ((self.task.start, START), (self.task.goal, GOAL)):
                self._add_geom(mujoco.mjtGeom.mjGEOM_CYLINDER, (REACH_TOLERANCE, REACH_TOLERANCE, 0.001), (x, y, 0.001), rgba)

    def _add_arrow(self, arrow: Arrow) -> None:
        scene = self._renderer.scene
        length = float(np.hypot(*arrow.move))
        if scene.ngeom >= scene.maxgeom or length < 1e-6:
            return
        z = self.marker_height
        start = np.array([arrow.start[0], arrow.start[1], z], dtype=np.float64)
        end = start + np.array([arrow.move[0], arrow.move[1], 0.0]) * arrow.scale
        geom = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.zeros(9), np.asarray(arrow.rgba, np.float32))
        mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_ARROW, arrow.width, start, end)
        scene.ngeom += 1

    def _add_ring(self, ring: Ring) -> None:
        """A circle of capsules: MuJoCo has no torus among the geoms a scene can draw."""
        scene = self._renderer.scene
        angles = np.linspace(0.0, 2 * math.pi, ring.segments + 1)
        points = np.column_stack([ring.centre[0] + ring.radius * np.cos(angles), ring.centre[1] + ring.radius * np.sin(angles), np.full(len(angles), ring.z)])
        rgba = np.asarray(ring.rgba, np.float32)
        for a, b in zip(points[:-1], points[1:]):
            if scene.ngeom >= scene.maxgeom:
                return
            geom = scene.geoms[scene.ngeom]
            mujoco.mjv_initGeom(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, np.zeros(3), np.zeros(3), np.zeros(9), rgba)
            mujoco.mjv_connector(geom, mujoco.mjtGeom.mjGEOM_CAPSULE, ring.width, a, b)
            scene.ngeom += 1

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> WorldRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
