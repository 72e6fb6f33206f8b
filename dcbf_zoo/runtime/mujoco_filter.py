"""`MujocoSafetyFilter`: the learned filter attached to any MuJoCo model.

It reads the end effector's planar position (a body or a site) and the objects' states (x,
y, z of each body and its tilt, the angle between its z axis and world z) from `MjData`,
which must be up to date (after `mj_forward` or `mj_step`), then filters the nominal action.
"""

from __future__ import annotations

from typing import Any

import mujoco
import numpy as np

from dcbf_zoo.runtime.filter import FilterConfig, SafetyFilter
from dcbf_zoo.sim.world import tilt_from_quat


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


class MujocoSafetyFilter:
    """filter(u_nom) once per control step, reading the state from `data`."""

    def __init__(self, barrier, model, data, end_effector: str, objects: str | list[str], config: FilterConfig | None = None, **overrides: Any) -> None:
        self.model, self.data = model, data
        site = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, end_effector)
        body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, end_effector)
        if site < 0 and body < 0:
            raise ValueError(f"end_effector={end_effector!r} is neither a site nor a body of this model")
        self._ee = ("site", site) if site >= 0 else ("body", body)
        # integer ids even when the list is empty: np.array([]) is float and cannot index xpos
        self.object_ids = np.array(resolve_objects(model, objects), dtype=np.intp)
        self.safety = SafetyFilter(barrier, config, **overrides)

    def reset(self) -> None:
        self.safety.reset()

    def robot_xy(self) -> np.ndarray:
        kind, index = self._ee
        position = self.data.site_xpos[index] if kind == "site" else self.data.xpos[index]
        return position[:2].copy()

    def object_states(self) -> np.ndarray:
        """(N, 4) x, y, z, tilt of the object bodies."""
        ids = self.object_ids
        out = np.empty((len(ids), 4))
        out[:, :3] = self.data.xpos[ids]
        out[:, 3] = tilt_from_quat(self.data.xquat[ids])
        return out

    def filter(self, u_nom: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """The safe planar action for this control step, and the filter's info."""
        return self.safety.step(self.robot_xy(), self.object_states(), u_nom)
