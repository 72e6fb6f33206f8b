"""`MujocoSafetyFilter`: the learned filter attached to any MuJoCo model.

It reads the end effector's planar position (a body or a site) and the objects' states (x,
y of each object's centre, the centre's height above the table, wherever the table stands and
wherever the body's origin lies, and its tilt, the angle between its z axis and world z) from `MjData`,
which must be up to date (after `mj_forward` or `mj_step`), as the package's one `Observation`
(`dcbf_zoo.sim.world`), then filters the nominal action.
The time of each call (`data.time`) gives the control period the filter adapts to; each
object's geometry (`object_sizes`: from its collision geoms) and the end effector's height
above the table (the lowest object bottom at the episode's first call) are checked against
the barrier's envelope. Given a `perception` (`runtime.perception.Perception`), the filter sees
the objects through it (noisy, late, missing), as a robot would through its camera; `observation()`
stays the world as it is.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from dcbf_zoo.runtime.filter import FilterConfig, SafetyFilter
from dcbf_zoo.runtime.perception import Perception
from dcbf_zoo.runtime.wrappers import filter_step
from dcbf_zoo.sim.world import Observation, tilt_from_quat


def resolve_objects(model, objects: str | list[str]) -> list[int]:
    """Body ids from a list of names (an empty list is a scene with no objects), or every body
    whose name starts with a prefix."""
    names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) or "" for i in range(model.nbody)]
    if isinstance(objects, str):
        ids = [i for i, n in enumerate(names) if n.startswith(objects)]
        if not ids:
            raise ValueError(f"no body name starts with {objects!r}; bodies are {[n for n in names if n]}")
        return ids
    missing = [n for n in objects if n not in names]
    if missing:
        raise ValueError(f"no body named {missing}; bodies are {[n for n in names if n]}")
    return [names.index(n) for n in objects]


TABLE_SNAP = 0.002
"""m: a table top found this near z = 0 is the plane z = 0."""


class MujocoSafetyFilter:
    """filter(u_nom) once per control step, reading the state from `data`."""

    def __init__(
        self,
        barrier,
        model,
        data,
        end_effector: str,
        objects: str | list[str],
        config: FilterConfig | None = None,
        perception: Perception | None = None,
        table_height: float | None = None,
        **overrides: Any,
    ) -> None:
        self.model, self.data = model, data
        self.perception = perception
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, end_effector)
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, end_effector)
        if site < 0 and body < 0:
            raise ValueError(f"end_effector={end_effector!r} is neither a site nor a body of this model")
        self._ee = ("site", site) if site >= 0 else ("body", body)
        # integer ids even when the list is empty: np.array([]) is float and cannot index xpos
        self.object_ids = np.array(resolve_objects(model, objects), dtype=np.intp)
        self.sizes, self._bottoms = object_geometry(model, self.object_ids)
        self.safety = SafetyFilter(barrier, config, **overrides)
        self._given_table = None if table_height is None else float(table_height)
        self._table = self._given_table

    def reset(self) -> None:
        self.safety.reset()
        self._table = self._given_table
        if self.perception is not None:
            self.perception.reset()

    def table_height(self) -> float:
        """The table's top: given (`table_height=`), or the lowest object bottom at the first call
        of an episode (the objects stand on it then), taken as z = 0 within `TABLE_SNAP` of it
        (resting objects sink a fraction of a millimetre into what they stand on); 0 without objects."""
        if self._table is None:
            if len(self.object_ids) == 0:
                return 0.0
            lowest = float(np.min(self.data.xpos[self.object_ids, 2] + self._bottoms))
            self._table = 0.0 if abs(lowest) <= TABLE_SNAP else lowest
        return self._table

    def push_height(self) -> float | None:
        """The end effector's height above the table (`table_height`). None without objects."""
        if len(self.object_ids) == 0:
            return None
        self.table_height()
        kind, index = self._ee
        z = self.data.site_xpos[index, 2] if kind == "site" else self.data.xpos[index, 2]
        return float(z) - self._table

    def robot_xy(self) -> np.ndarray:
        kind, index = self._ee
        position = self.data.site_xpos[index] if kind == "site" else self.data.xpos[index]
        return position[:2].copy()

    def object_states(self) -> np.ndarray:
        """(N, 4) x, y, z, tilt of the objects as the package's world gives them: the position of
        each object's centre (the middle of its geoms' extent along its own axis, wherever the
        body's origin lies), its height above the table's top (`table_height`, wherever the
        table stands), and the angle between its axis and world z."""
        ids = self.object_ids
        out = np.empty((len(ids), 4))
        axis = self.data.xmat[ids].reshape(-1, 3, 3)[:, :, 2]  # each body's own z axis, in the world
        offset = self._bottoms + self.sizes[:, 1] / 2  # the centre, along that axis from the origin
        out[:, :3] = self.data.xpos[ids] + axis * offset[:, None]
        out[:, 2] -= self.table_height()
        out[:, 3] = tilt_from_quat(self.data.xquat[ids])
        return out

    def observation(self) -> Observation:
        """The `Observation` of the world in `data` (no goal: the user's task is not ours to know)."""
        return {"robot": self.robot_xy(), "objects": self.object_states(), "object_sizes": self.sizes, "push_height": self.push_height()}

    def filter(self, u_nom: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """The safe planar action for this control step, and the filter's info."""
        seen = self.observation() if self.perception is None else self.perception.observe(self.observation())
        return filter_step(self.safety, seen, u_nom, time=float(self.data.time))


def object_geometry(model, body_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each body's size from its collision geoms, upright as at rest: (N, 2) horizontal half-extent
    (the radius of a cylinder) and vertical extent (its height) in metres, and (N,) the height of
    its bottom relative to the body's origin. Any geom type: MuJoCo's bounding box of each geom
    (`geom_aabb`), offset by its position in the body (its rotation in the body is not applied)."""
    sizes = np.zeros((len(body_ids), 2))
    bottoms = np.zeros(len(body_ids))
    colliding = (model.geom_contype != 0) | (model.geom_conaffinity != 0)
    for k, body in enumerate(body_ids):
        geoms = np.flatnonzero((model.geom_bodyid == body) & colliding)
        if len(geoms) == 0:
            continue
        centre = model.geom_pos[geoms] + model.geom_aabb[geoms, :3]
        half = model.geom_aabb[geoms, 3:]
        sizes[k, 0] = float(np.max(np.hypot(centre[:, 0], centre[:, 1]) + np.max(half[:, :2], axis=1)))
        top, bottom = np.max(centre[:, 2] + half[:, 2]), np.min(centre[:, 2] - half[:, 2])
        sizes[k, 1] = float(top - bottom)
        bottoms[k] = float(bottom)
    return sizes, bottoms
