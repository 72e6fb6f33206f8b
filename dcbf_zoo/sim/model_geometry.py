"""The shape of a body as a compiled `MjModel` has it: points on its collision geoms, and the
extents a safety filter reads from them (height along an up axis, footprint, radius, bottom).

Object models made by others do not follow our conventions (DESIGN §5d): collision boxes are
turned inside their bodies, an object is a body of several geoms or a body with rigidly
attached child bodies, a visual mesh sits beside the collision geoms, and an item may be
modelled lying and stood up by its body's pose. So the geometry here is read from the compiled
model with every pose applied (each geom's `geom_pos`/`geom_quat` in its body, each child
body's `body_pos`/`body_quat` in its parent), in the frame of the body asked about, and the
extents are taken along an `up` the caller states in that frame.

Round geoms are sampled densely enough that every extent is within `TOLERANCE` of the exact
one; boxes give their corners and meshes their compiled vertices (exact).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

TOLERANCE = 2e-4
"""m: the largest amount a sampled round geom's extent may fall short of its true one, in any direction."""
MAX_RING = 1024
"""The most points on one sampled circle (a 0.5 m radius at `TOLERANCE` needs about 160)."""


def _rigid_bodies(model, body: int) -> list[int]:
    """`body` and its descendants with no joint between them and `body`, parents before children."""
    if not 0 <= body < model.nbody:
        raise ValueError(f"body {body} is not a body of this model (it has {model.nbody}, ids 0..{model.nbody - 1})")
    rigid = [body]
    for child in range(body + 1, model.nbody):  # MuJoCo numbers every body after its parent
        if model.body_parentid[child] in rigid and model.body_jntnum[child] == 0:
            rigid.append(child)
    return rigid


def collision_geoms(model, body: int) -> np.ndarray:
    """Ids (int) of the geoms that collide (contype or conaffinity nonzero) of `body` and of its
    descendants attached rigidly; visual-only geoms are left out."""
    bodies = _rigid_bodies(model, int(body))
    colliding = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    return np.flatnonzero(np.isin(model.geom_bodyid, bodies) & colliding).astype(np.intp)


def _rotation(quat: np.ndarray) -> np.ndarray:
    """(3, 3) rotation of a (w, x, y, z) quaternion."""
    matrix = np.zeros(9)
    mujoco.mju_quat2Mat(matrix, np.asarray(quat, dtype=np.float64) / np.linalg.norm(quat))
    return matrix.reshape(3, 3)


def _body_poses(model, body: int) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """(rotation, position) of `body` and each rigid descendant in `body`'s frame."""
    poses = {body: (np.eye(3), np.zeros(3))}
    for child in _rigid_bodies(model, body)[1:]:
        turn, where = poses[int(model.body_parentid[child])]
        poses[child] = (turn @ _rotation(model.body_quat[child]), where + turn @ model.body_pos[child])
    return poses


def _ring_size(radius: float) -> int:
    """Points on a circle of `radius` so that a polygon of them falls short of it by at most
    `TOLERANCE` in any direction (r (1 - cos(pi / n)) <= TOLERANCE), a multiple of 4 so that
    the geom's own axes are among them."""
    if radius <= TOLERANCE:
        return 4
    n = math.ceil(math.pi / math.acos(1.0 - TOLERANCE / radius))
    return int(min(MAX_RING, 4 * math.ceil(n / 4)))


def _circle(radius: float, z: float) -> np.ndarray:
    """(n, 3) points on a circle of `radius` about the z axis at height z, starting on +x."""
    angles = np.linspace(0.0, 2 * math.pi, _ring_size(radius), endpoint=False)
    return np.stack([radius * np.cos(angles), radius * np.sin(angles), np.full_like(angles, z)], axis=1)


def _sphere(radius: float) -> np.ndarray:
    """(n, 3) points on a sphere of `radius`: rings of latitude, each as dense as `_circle`, the
    poles and the equator among them."""
    n = _ring_size(radius)
    latitudes = np.linspace(-math.pi / 2, math.pi / 2, n // 2 + 1)
    rings = [_circle(radius * math.cos(a), radius * math.sin(a)) for a in latitudes]
    return np.concatenate(rings)


def _geom_points(model, geom: int) -> np.ndarray:
    """(P, 3) points on one geom's surface in the geom's own frame."""
    kind, size = int(model.geom_type[geom]), model.geom_size[geom]
    types = mujoco.mjtGeom
    if kind == types.mjGEOM_BOX:
        return np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * size
    if kind == types.mjGEOM_SPHERE:
        return _sphere(float(size[0]))
    if kind == types.mjGEOM_ELLIPSOID:
        largest = float(np.max(size))
        return _sphere(largest) / largest * size  # a sphere stretched: its points stay on the surface
    if kind == types.mjGEOM_CYLINDER:
        return np.concatenate([_circle(float(size[0]), -float(size[1])), _circle(float(size[0]), float(size[1]))])
    if kind == types.mjGEOM_CAPSULE:
        ball = _sphere(float(size[0]))
        return np.concatenate([ball[ball[:, 2] <= 0] - [0, 0, size[1]], ball[ball[:, 2] >= 0] + [0, 0, size[1]]])
    if kind == types.mjGEOM_MESH:
        mesh = int(model.geom_dataid[geom])
        start, count = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
        return np.array(model.mesh_vert[start : start + count], dtype=np.float64)
    if kind == types.mjGEOM_PLANE:
        raise ValueError(f"geom {geom} is a plane: an infinite plane cannot be part of an object's shape")
    centre, half = model.geom_aabb[geom, :3], model.geom_aabb[geom, 3:]  # height fields, SDFs: their box
    return centre + np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half


def collision_points(model, body: int) -> np.ndarray:
    """(P, 3) points on the surfaces of `collision_geoms(model, body)`, in `body`'s frame: each
    geom's pos and quat in its body applied and the rigid child bodies' poses composed. Box
    corners; round geoms sampled (extents within `TOLERANCE`); meshes by their compiled vertices
    (MuJoCo stores them in the geom's frame). (0, 3) for a body with no collision geom."""
    poses = _body_poses(model, int(body))
    found = [np.zeros((0, 3))]
    for geom in collision_geoms(model, body):
        turn, where = poses[int(model.geom_bodyid[geom])]
        local = _geom_points(model, int(geom)) @ _rotation(model.geom_quat[geom]).T + model.geom_pos[geom]
        found.append(local @ turn.T + where)
    return np.concatenate(found)


@dataclass(frozen=True)
class BodyGeometry:
    """A body's extents along an up axis, in its own frame (metres, kg)."""

    radius: float
    """Largest horizontal distance of its collision points from the vertical through the footprint's centre."""
    height: float
    """Extent along `up`."""
    bottom: float
    """The lowest point along `up`, measured from the body's origin (negative below it)."""
    centre: np.ndarray
    """(3,) the middle of the extent in the body's frame: the footprint's centre, half way up."""
    up: np.ndarray
    """(3,) the unit up axis in the body's frame the extents are taken along."""
    mass: float
    """The mass of the body and everything attached below it (`body_subtreemass`)."""
    footprint: np.ndarray
    """(2,) half-extents of the footprint along its two principal horizontal directions, larger first."""
    footprint_axes: np.ndarray
    """(2, 3) those two directions in the body's frame (unit, perpendicular to `up`)."""


def unit_up(up) -> np.ndarray:
    """`up` as a finite unit (3,) vector; a clear error for anything else."""
    vector = np.asarray(up, dtype=np.float64)
    if vector.shape != (3,) or not np.all(np.isfinite(vector)) or np.linalg.norm(vector) < 1e-9:
        raise ValueError(f"up={up!r}: expected a finite, nonzero (3,) vector in the body's frame")
    return vector / np.linalg.norm(vector)


def horizontal_basis(up: np.ndarray) -> np.ndarray:
    """(2, 3) two unit vectors perpendicular to `up` and to each other, chosen from the body's own
    axes where they can be (for up = z: x and y)."""
    helper = np.eye(3)[int(np.argmin(np.abs(up)))]  # the body axis most nearly horizontal
    first = helper - up * (helper @ up)
    first /= np.linalg.norm(first)
    return np.stack([first, np.cross(up, first)])


def _turn(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> float:
    """The z of (b - a) x (c - a): > 0 where a, b, c turn counter-clockwise."""
    return float((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0]))


def _hull(points: np.ndarray) -> np.ndarray:
    """(H, 2) convex hull of (P, 2) points, counter-clockwise (Andrew's monotone chain)."""
    unique = np.unique(np.round(points, 12), axis=0)
    if len(unique) <= 2:
        return unique
    def chain(ordered):
        kept: list[np.ndarray] = []
        for p in ordered:
            while len(kept) >= 2 and _turn(kept[-2], kept[-1], p) <= 0:
                kept.pop()
            kept.append(p)
        return kept[:-1]
    return np.array(chain(unique) + chain(unique[::-1]))


def _rectangle(hull: np.ndarray, direction: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """Area, centre (2,), half-extents (2,) and axes (2, 2) of the hull's bounding rectangle with
    one side along the unit `direction` (2,)."""
    axes = np.stack([direction, [-direction[1], direction[0]]])
    along = hull @ axes.T
    low, high = along.min(axis=0), along.max(axis=0)
    return float(np.prod(high - low)), ((low + high) / 2) @ axes, (high - low) / 2, axes


def footprint_rectangle(flat: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The smallest-area rectangle around (P, 2) horizontal points (one side lies along an edge
    of their hull, so the edges are the candidates): centre (2,), half-extents (2,) larger
    first, and its directions (2, 2) in the same order. The rectangle along the basis axes wins
    unless one smaller by more than sampling can explain is found (grown by `TOLERANCE` on each
    side, it is still smaller): a sampled circle's smallest rectangle turns with its sampling,
    and a cylinder then reads its radius along its own axes."""
    hull = _hull(flat)
    plain = best = _rectangle(hull, np.array([1.0, 0.0]))
    for a, b in zip(hull, np.roll(hull, -1, axis=0)):
        length = float(np.linalg.norm(b - a))
        if length > 1e-12:
            candidate = _rectangle(hull, (b - a) / length)
            grown = float(np.prod(2 * (candidate[2] + TOLERANCE)))
            if candidate[0] < best[0] and grown < plain[0]:
                best = candidate
    _, centre, half, axes = best
    order = np.argsort(-half, kind="stable")
    return centre, half[order], axes[order]


def body_geometry(model, body: int, up=(0.0, 0.0, 1.0)) -> BodyGeometry:
    """The extents of `body` (and its rigid descendants) along `up`, a unit vector in the body's
    frame: where its collision points reach along up, the smallest rectangle around them seen
    from above (its centre is the footprint's centre), and the farthest they reach from the
    vertical through that centre. A body with no collision geom gives zero extents at its origin."""
    axis = unit_up(up)
    basis = horizontal_basis(axis)
    points = collision_points(model, body)
    mass = float(model.body_subtreemass[body])
    if len(points) == 0:
        return BodyGeometry(0.0, 0.0, 0.0, np.zeros(3), axis, mass, np.zeros(2), basis)
    along, flat = points @ axis, points @ basis.T
    low, high = float(along.min()), float(along.max())
    middle, half, directions = footprint_rectangle(flat)
    radius = float(np.max(np.linalg.norm(flat - middle, axis=1)))
    centre = middle @ basis + axis * (low + high) / 2
    return BodyGeometry(radius, high - low, low, centre, axis, mass, half, directions @ basis)
