"""`MujocoSafetyFilter`: the learned filter attached to any MuJoCo model.

It reads the end effector's planar position (a body or a site) and the objects' states from
`MjData`, which must be up to date (after `mj_forward` or `mj_step`), as the package's one
`Observation` (`dcbf_zoo.sim.world`), then filters the nominal action. Each object's state is
the x, y of its centre, the centre's height above the table and its tilt: the angle between
world z and the object's up as it stood at the episode's first call (`runtime.model_reader`:
whatever its body frame, so an item modelled lying and stood up by its pose reads upright).
Its geometry comes from its collision geoms with every pose applied, the table from what the
objects stand on, masses from the model; each can be stated instead (`sizes=`, `table_height=`,
`masses=`, `up=`) for a robot that is not simulated or a model that is wrong.
The time of each call (`data.time`) gives the control period the filter adapts to; the sizes,
the end effector's height above the table and the masses are checked against the barrier's
envelope. Given a `perception` (`runtime.perception.Perception`), the filter sees the objects
through it (noisy, late, missing), as a robot would through its camera; `observation()` stays
the world as it is.
"""

from __future__ import annotations

import warnings
from typing import Any

import mujoco
import numpy as np

from dcbf_zoo.runtime.envelope_watch import EnvelopeWatch
from dcbf_zoo.runtime.filter import FilterConfig, SafetyFilter
from dcbf_zoo.runtime.model_reader import TABLE_SNAP, ModelReadWarning, Standing, centres, check_given, object_geometry, stand, tilts
from dcbf_zoo.runtime.perception import Perception
from dcbf_zoo.runtime.wrappers import filter_step
from dcbf_zoo.sim.world import Observation

__all__ = ["TABLE_SNAP", "ModelReadWarning", "MujocoSafetyFilter", "object_geometry", "resolve_objects"]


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
    """filter(u_nom) once per control step, reading the state from `data`.

    `sizes` (N, 2) radius and height (m), `table_height` (world z of the table top, m), `masses`
    (N,) kg and `up` ((3,) for every object or (N, 3): each object's up in its body's frame)
    replace what would be read from the model; rows follow `objects`."""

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
        sizes: Any = None,
        masses: Any = None,
        up: Any = None,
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
        self.given = check_given(len(self.object_ids), sizes, table_height, masses, up)
        self.safety = SafetyFilter(barrier, config, **overrides)
        # the masses are read once per episode: their own watch, warned once per episode as the rest
        self._mass_watch = EnvelopeWatch(self.safety.envelope, self.safety.config.max_step, self.safety.config.strict)
        self._standing: Standing | None = None
        self._mass_problem: str | None | bool = False  # False: not checked yet this episode

    def reset(self) -> None:
        """Start an episode: the objects are read again as they stand at the next call."""
        self.safety.reset()
        self._mass_watch.reset()
        self._standing, self._mass_problem = None, False
        if self.perception is not None:
            self.perception.reset()

    def standing(self) -> Standing:
        """The objects as they stood at this episode's first call (read then, warned of once)."""
        if self._standing is None:
            self._standing = stand(self.model, self.data, self.object_ids, self.given)
            for note in self._standing.notes:
                warnings.warn(f"dcbf_zoo filter reading the model: {note}", ModelReadWarning, stacklevel=3)
        return self._standing

    @property
    def sizes(self) -> np.ndarray:
        """(N, 2) radius (the footprint's larger half-extent) and height of each object, m."""
        return self.standing().sizes

    @property
    def masses(self) -> np.ndarray:
        """(N,) each object's mass, kg: the model's (`body_subtreemass`) or `masses=`."""
        return self.standing().masses

    def table_height(self) -> float:
        """The table top's world z: `table_height=`, or what the objects stand on at the episode's
        first call (`runtime.model_reader`); 0 without objects."""
        return self.standing().table

    def push_height(self) -> float | None:
        """The end effector's height above the table (`table_height`). None without objects."""
        if len(self.object_ids) == 0:
            return None
        kind, index = self._ee
        z = self.data.site_xpos[index, 2] if kind == "site" else self.data.xpos[index, 2]
        return float(z) - self.table_height()

    def robot_xy(self) -> np.ndarray:
        kind, index = self._ee
        position = self.data.site_xpos[index] if kind == "site" else self.data.xpos[index]
        return position[:2].copy()

    def object_states(self) -> np.ndarray:
        """(N, 4) x, y, z, tilt of the objects as the package's world gives them: the position of
        each object's centre (the middle of its collision geoms' extent, wherever the body's origin
        lies), its height above the table's top (`table_height`), and the angle between world z
        and the object's up as it stood at the episode's first call."""
        standing = self.standing()
        out = np.empty((len(self.object_ids), 4))
        out[:, :3] = centres(self.data, self.object_ids, standing.centres)
        out[:, 2] -= standing.table
        out[:, 3] = tilts(self.data, self.object_ids, standing.up)
        return out

    def observation(self) -> Observation:
        """The `Observation` of the world in `data` (no goal: the user's task is not ours to know)."""
        return {"robot": self.robot_xy(), "objects": self.object_states(), "object_sizes": self.sizes, "push_height": self.push_height()}

    def filter(self, u_nom: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """The safe planar action for this control step, and the filter's info (its `envelope`
        names the masses too, when they lie outside the barrier's)."""
        seen = self.observation() if self.perception is None else self.perception.observe(self.observation())
        if self._mass_problem is False:  # once per episode: the masses do not change
            self._mass_problem = self._mass_watch.check_masses(self.masses)
        u, info = filter_step(self.safety, seen, u_nom, time=float(self.data.time))
        if self._mass_problem:
            info["envelope"] = [*info.get("envelope", []), self._mass_problem]
        return u, info
