"""What `MujocoSafetyFilter` reads of a user's objects in their MuJoCo model, once per episode.

Read the model, not our conventions (DESIGN §5d). At an episode's first call each object is
taken as it stands then:

- its up is the body-frame vector that points world-up at that call (or the `up=` the user
  states), snapped to one of the body's own axes within `SNAP_DEG` (resting contact leaves a
  fraction of a degree), so an item modelled lying and stood up by its pose reads upright;
- its geometry comes from its collision geoms with every pose applied, along that up
  (`sim.model_geometry.body_geometry`): height, the footprint's larger half-extent as its
  radius (as the package's scenes state a box's radius; a cylinder's is its radius), and the
  centre of its extent, which is where its state is read from;
- the table is what the objects stand on: a ray straight down from each object's bottom that
  passes through the object's own geoms and visual-only geoms, the median over the objects;
- its mass is the model's (`body_subtreemass`).

An object that starts tipped reads 0 at that first call unless its `up=` is given: nothing in
a model says which way is up for an item modelled in an arbitrary frame. It is warned about
(`ModelReadWarning`) when its up at reset lies more than `AXIS_DEG` from every axis of its body
and of its collision geoms (an item standing as modelled has its up along one of them), or
when it does not rest on anything (its bottom more than `REST_GAP` above what lies under it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from dcbf_zoo.sim.model_geometry import body_geometry, collision_geoms, unit_up

SNAP_DEG = 1.0
"""An up within this of one of the body's own axes (degrees) is that axis."""
AXIS_DEG = 5.0
"""An up at reset farther than this from every axis of the object's body and geoms (degrees) is warned about."""
REST_GAP = 0.005
"""m: an object whose bottom lies more than this above what is under it is not resting."""
RAY_LIFT = 0.01
"""m: the downward ray starts this far above an object's bottom (resting objects sink into the table)."""
TABLE_SNAP = 0.002
"""m: a table top found this near z = 0 is the plane z = 0."""


class ModelReadWarning(UserWarning):
    """What the filter read of the user's model may not be what the user means (a tipped start,
    an object resting on nothing, no table found): give `up=`, `sizes=` or `table_height=`."""


@dataclass(frozen=True)
class Given:
    """What the user states instead of what the model says (None: read it from the model)."""

    sizes: np.ndarray | None = None
    """(N, 2) radius and height, m."""
    table_height: float | None = None
    """The table top's height in world z, m."""
    masses: np.ndarray | None = None
    """(N,) kg."""
    up: np.ndarray | None = None
    """(N, 3) each object's up as a unit vector in its body's frame."""


def _array(name: str, value, shape: tuple[int, ...], positive: bool) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != shape:
        raise ValueError(f"{name}= has shape {array.shape}, expected {shape} (one row per object, in the order of `objects`)")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"{name}= holds values that are not finite: {array.tolist()}")
    if positive and not np.all(array > 0):
        raise ValueError(f"{name}= must be positive (metres or kg); got {array.tolist()}")
    return array


def check_given(n: int, sizes=None, table_height=None, masses=None, up=None) -> Given:
    """The user's statements about `n` objects, checked: shapes, finite, positive; `up` as (3,)
    for every object or (N, 3), each row made a unit vector."""
    if table_height is not None:
        table_height = float(_array("table_height", table_height, (), positive=False))
    if up is not None:
        rows = np.asarray(up, dtype=np.float64)
        rows = np.tile(rows, (n, 1)) if rows.shape == (3,) else _array("up", rows, (n, 3), positive=False)
        up = np.array([unit_up(row) for row in rows]).reshape(n, 3)
    return Given(
        None if sizes is None else _array("sizes", sizes, (n, 2), positive=True),
        table_height,
        None if masses is None else _array("masses", masses, (n,), positive=True),
        up,
    )


@dataclass(frozen=True)
class Standing:
    """The objects as they stood at an episode's first call, and what the filter keeps of them."""

    up: np.ndarray
    """(N, 3) each object's up in its body's frame."""
    sizes: np.ndarray
    """(N, 2) radius and height, m."""
    centres: np.ndarray
    """(N, 3) the centre of each object's extent in its body's frame."""
    masses: np.ndarray
    """(N,) kg."""
    table: float
    """The table top's world z, m."""
    notes: tuple[str, ...] = ()
    """What the user should be told about this reading (`ModelReadWarning`)."""


def body_up_now(data, ids: np.ndarray) -> np.ndarray:
    """(N, 3) world z in each body's frame now: the third row of its rotation."""
    return data.xmat[ids].reshape(-1, 3, 3)[:, 2, :].copy()


def snapped(up: np.ndarray) -> np.ndarray:
    """`up` (3,) unit, replaced by the nearest of the body's axes (+-x, +-y, +-z) within `SNAP_DEG`."""
    k = int(np.argmax(np.abs(up)))
    if abs(up[k]) >= math.cos(math.radians(SNAP_DEG)):
        return np.sign(up[k]) * np.eye(3)[k]
    return up


def modelled_axes(model, body: int) -> np.ndarray:
    """(A, 3) unit axes, in `body`'s frame, of the body itself and of its collision geoms (the
    frames an object's modeller stood it up in); a child body's geoms count in its pose."""
    axes = [np.eye(3)]
    for geom in collision_geoms(model, body):
        turn = _frame_in(model, body, int(model.geom_bodyid[geom]))
        geom_turn = np.zeros(9)
        mujoco.mju_quat2Mat(geom_turn, model.geom_quat[geom])
        axes.append((turn @ geom_turn.reshape(3, 3)).T)
    return np.concatenate(axes)


def _frame_in(model, body: int, child: int) -> np.ndarray:
    """(3, 3) rotation of rigid descendant `child` in `body`'s frame."""
    turn = np.eye(3)
    while child != body:
        step = np.zeros(9)
        mujoco.mju_quat2Mat(step, model.body_quat[child])
        turn = step.reshape(3, 3) @ turn
        child = int(model.body_parentid[child])
    return turn


def off_axis_deg(model, body: int, up: np.ndarray) -> float:
    """Degrees between `up` and the nearest (either sign) of the object's modelled axes."""
    cosine = float(np.max(np.abs(modelled_axes(model, body) @ up)))
    return math.degrees(math.acos(min(1.0, cosine)))


def tilts(data, ids: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(N,) angle between each object's up (N, 3, body frame) and world z now, radians (atan2:
    exact near zero, where arccos is not)."""
    world = np.einsum("nij,nj->ni", data.xmat[ids].reshape(-1, 3, 3), up)
    return np.arctan2(np.hypot(world[:, 0], world[:, 1]), world[:, 2])


def centres(data, ids: np.ndarray, local: np.ndarray) -> np.ndarray:
    """(N, 3) world positions of body-frame points `local` (N, 3), one per object."""
    return data.xpos[ids] + np.einsum("nij,nj->ni", data.xmat[ids].reshape(-1, 3, 3), local)


def _name(model, body: int) -> str:
    return mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or f"body {body}"


def surface_below(model, data, body: int, point: np.ndarray) -> float:
    """World z of the first geom straight below `point` that is not the object's own (its body's
    and its rigid children's geoms, visual ones included, are passed through); nan where none."""
    own = set(model.geom_bodyid[collision_geoms(model, body)].tolist()) | {body}
    start, down, hit = np.array(point, dtype=np.float64), np.array([0.0, 0.0, -1.0]), np.zeros(1, dtype=np.int32)
    for _ in range(64):  # an object of many geoms stacked under the point: each is passed once
        distance = mujoco.mj_ray(model, data, start, down, None, 1, body, hit)
        if distance < 0:
            return math.nan
        if int(model.geom_bodyid[hit[0]]) not in own:
            return float(start[2] - distance)
        start[2] -= distance + 1e-6
    return math.nan


def _table(model, data, ids: np.ndarray, bottoms: np.ndarray, given: float | None) -> tuple[float, list[str]]:
    """The table top's world z from what lies under each object's bottom (N, 3) (the median over
    the objects, taken as 0 within `TABLE_SNAP`), or `given`; and what to warn of."""
    if len(ids) == 0:
        return (0.0 if given is None else given), []
    lifted = bottoms + [0.0, 0.0, RAY_LIFT]
    below = np.array([surface_below(model, data, int(b), p) for b, p in zip(ids, lifted)])
    if given is not None:
        return given, []
    notes, gap = [], bottoms[:, 2] - below
    floating = [int(k) for k in np.flatnonzero(~(gap <= REST_GAP))]
    if floating:
        named = ", ".join(f"{_name(model, int(ids[k]))} ({'nothing' if math.isnan(gap[k]) else f'{gap[k] * 100:.1f} cm'})" for k in floating[:5])
        notes.append(
            f"{len(floating)} object(s) do not rest on anything at the episode's first call (bottom above what is under it: "
            f"{named}); their up is taken as they stand now"
        )
    if not np.any(np.isfinite(below)):
        notes.append("nothing found under the objects: the table is taken at their lowest bottom; give table_height=")
        table = float(np.min(bottoms[:, 2]))
    else:
        table = float(np.median(below[np.isfinite(below)]))
    return (0.0 if abs(table) <= TABLE_SNAP else table), notes


def _tipped(model, ids: np.ndarray, up: np.ndarray) -> list[str]:
    """A note on the objects whose up at reset lies off every modelled axis (`AXIS_DEG`)."""
    off = [(int(b), off_axis_deg(model, int(b), u)) for b, u in zip(ids, up)]
    off = [(b, angle) for b, angle in off if angle > AXIS_DEG]
    if not off:
        return []
    named = ", ".join(f"{_name(model, b)} ({angle:.0f} deg)" for b, angle in off[:5])
    return [
        f"{len(off)} object(s) stood at the episode's first call with their up far from every axis of their model: {named}. "
        "If they started tipped, their tilt reads from that pose as 0; give up= (the body-frame axis that is up when they stand)"
    ]


def stand(model, data, ids: np.ndarray, given: Given) -> Standing:
    """The objects `ids` as they stand now (the episode's first call), with what the user gave."""
    up = given.up if given.up is not None else np.array([snapped(u) for u in body_up_now(data, ids)]).reshape(-1, 3)
    shapes = [body_geometry(model, int(b), u) for b, u in zip(ids, up)]
    read = np.array([[float(np.max(g.footprint)), g.height] for g in shapes]).reshape(-1, 2)
    sizes = read if given.sizes is None else given.sizes
    local = np.array([g.centre for g in shapes]).reshape(-1, 3)
    masses = np.array([g.mass for g in shapes]) if given.masses is None else given.masses
    bottoms = centres(data, ids, local - up * sizes[:, 1:2] / 2)
    table, notes = _table(model, data, ids, bottoms, given.table_height)
    if given.up is None:
        notes = _tipped(model, ids, up) + notes
    return Standing(up, sizes, local, masses, table, tuple(notes))


def object_geometry(model, body_ids, up=None) -> tuple[np.ndarray, np.ndarray]:
    """(N, 2) radius (the footprint's larger half-extent) and height, and (N,) the bottom below each
    body's origin, of bodies standing as modelled (up: the body's z, or `up` (3,) / (N, 3) in
    their frames), from their collision geoms with every pose applied."""
    ids = np.asarray(body_ids, dtype=np.intp)
    axes = check_given(len(ids), up=(0.0, 0.0, 1.0) if up is None else up).up
    shapes = [body_geometry(model, int(b), u) for b, u in zip(ids, axes)]
    sizes = np.array([[float(np.max(g.footprint)), g.height] for g in shapes]).reshape(-1, 2)
    return sizes, np.array([g.bottom for g in shapes])
