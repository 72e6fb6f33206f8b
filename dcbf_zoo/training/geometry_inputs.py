"""The extra geometry inputs a barrier may read (`barriers.features.EXTRA`), computed from a dataset.

A dataset records each object's radius and height and the push height; the mass is recorded per
object too, but how far the footprint reaches along the push and where the centre of mass sits
are not. Both follow from the scene, which every part we collected can rebuild
(`DatasetPart.scene_spec`): this module rebuilds each episode's MuJoCo model, stands its objects
as the episode began and reads, per object and step (the robot and object positions as stored),

- `mass`: the object's mass as compiled (`body_subtreemass`), kg;
- `extent`: the largest reach of its collision geoms from its centre along the direction from the
  robot now to the object (the lever arm a push in that direction tips it about), m: a box pushed
  on its thin side reads its half thickness, a cylinder its radius;
- `com_height`: its centre of mass's height above the table as it stood before the episode, m.

`ExtendedTransitionSet` is a `TransitionSet` whose windows carry geometry (B, 6): radius, height,
push height, then these three (`features.GEOMETRY_COLUMNS`). Rebuilding every episode's scene
takes a while (minutes for a thousand household episodes): the datamodule does it once per fit.
"""

from __future__ import annotations

import mujoco
import numpy as np

from dcbf_zoo.data.transitions import TransitionSet
from dcbf_zoo.sim.model_geometry import collision_points
from dcbf_zoo.sim.world import ClutterWorld

EXTRA_COLUMNS = ("mass", "extent", "com_height")


def _object_bodies(model, n: int) -> list[int]:
    """Body ids of the scene's objects, `bottle_0` .. `bottle_{n-1}`."""
    return [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, f"bottle_{i}") for i in range(n)]


def reach_along(points: np.ndarray, rotation: np.ndarray, direction: np.ndarray) -> float:
    """How far points (P, 3) of a body (its frame), turned by `rotation` (3, 3) into the world,
    reach from the body's origin along the horizontal unit `direction` (2,), m."""
    return float(np.max((points @ rotation.T)[:, :2] @ direction))


def _push_direction(centre: np.ndarray, robot: np.ndarray) -> np.ndarray | None:
    """Unit (2,) direction from the robot to the object's centre; None when they coincide."""
    d = centre[:2] - robot
    n = float(np.hypot(*d))
    return d / n if n > 1e-9 else None


def rest_pose(world: ClutterWorld) -> tuple[list[int], list[np.ndarray], np.ndarray, np.ndarray]:
    """The objects as the scene stands them before the episode: body ids, collision points (each
    in its body's frame), world rotations (N, 3, 3) and centre-of-mass heights above the table (N,)."""
    model, data = world.model, world.data
    mujoco.mj_resetData(model, data)
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    bodies = _object_bodies(model, world.n_objects)
    points = [collision_points(model, b) for b in bodies]
    turns = np.stack([data.xmat[b].reshape(3, 3) for b in bodies])
    bottoms = np.array([data.xpos[b, 2] + np.min(p @ r.T, axis=0)[2] for b, p, r in zip(bodies, points, turns)])
    return bodies, points, turns, data.subtree_com[bodies, 2] - bottoms


def episode_extras(world: ClutterWorld, objects: np.ndarray, robot: np.ndarray, radius: np.ndarray) -> np.ndarray:
    """(S, N, 3) mass, extent along the push and centre-of-mass height of every object at every
    step of one episode: objects (S, N, 4) and robot (S, 2) as stored; radius (N,) stands in for
    the extent where the robot stands over an object's centre. Each object keeps the turn it
    stood at before the episode (a push that turns an object is not followed: the stored states
    of library scenes cannot all be restored here yet, and a barrier at run time reads the
    footprint as it stood at reset too)."""
    bodies, points, turns, com = rest_pose(world)
    out = np.empty((len(objects), len(bodies), 3))
    out[:, :, 0] = world.model.body_subtreemass[bodies]
    out[:, :, 2] = com
    for s in range(len(objects)):
        for i in range(len(bodies)):
            direction = _push_direction(objects[s, i], robot[s])
            out[s, i, 1] = radius[i] if direction is None else reach_along(points[i], turns[i], direction)
    return out


def part_extras(part) -> np.ndarray:
    """(R, 3) the extras of every track row of a part (object-major, as `build_transitions` lays
    its tracks out: row = object * steps + step)."""
    objects, robot = part.read("steps/objects"), part.read("steps/robot")
    radius = part.read("episodes/radius")
    out = np.empty((part.n_steps, radius.shape[1], 3))
    for e in range(part.n_episodes):
        rows = part.episode_rows(e)
        world = ClutterWorld(part.scene_spec(e), part.scene_config)
        out[rows] = episode_extras(world, objects[rows], robot[rows], radius[e])
    return out.transpose(1, 0, 2).reshape(-1, 3).astype(np.float32)


def version_extras(version) -> np.ndarray:
    """(R, 3) extras of every track row of a dataset version's transitions (parts with steps, in order)."""
    return np.concatenate([part_extras(p) for p in version.parts if p.n_steps > 0])


class ExtendedTransitionSet(TransitionSet):
    """A TransitionSet whose geometry carries mass, extent along the push and centre-of-mass
    height after radius, height and push height: (B, 6)."""

    def __init__(self, base: TransitionSet, extras: np.ndarray) -> None:
        """base: the transitions; extras (R, 3) per track row of `base` (`version_extras`, stacked
        in the order the sets were concatenated)."""
        if extras.shape != (len(base.tracks), 3):
            raise ValueError(f"extras of shape {extras.shape}: expected one row of {EXTRA_COLUMNS} per track row, ({len(base.tracks)}, 3)")
        super().__init__(base.tracks, base.robot, base.index, base.config, base.stats, sizes=base.sizes, push=base.push)
        self.extras = extras

    def _geometry(self, track_row: np.ndarray, robot_row: np.ndarray) -> np.ndarray:
        """(B, 6) radius, height, push height, mass, extent along the push, centre-of-mass height."""
        return np.concatenate([super()._geometry(track_row, robot_row), self.extras[track_row]], axis=1)
