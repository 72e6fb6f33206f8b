"""The reach rule (issue 34): the objects the robot could touch before the barrier's answer runs out.

A barrier's B at a step answers for the steps its labels look ahead: the move, then `hold` steps
of standing still (a hold label, `rollout.hold`: unsafe iff the object's tilt reaches 15 deg at
any of them). Over those 1 + hold steps the filter is asked again every step and can carry the
robot at most `max_step` a step, so nothing the robot does can bring its surface nearer to an
object than

    reach = (1 + hold) * max_step                                  (m, surface to surface)

before the barrier's answer runs out. An object whose surface lies beyond it cannot be touched by
any sequence of candidate moves within the barrier's horizon: no move can change whether it tips,
and the filter does not ask the barrier about it, however it moves (a bottle sliding on its own at
3 m, whose B the barrier extrapolates below zero far outside its data). It is judged as any object
is once it comes within reach, on its whole history: every object's history is kept, asked about or
not. The test, per object i of radius r_i, the end effector of radius r_ee at r:

    within reach  iff  |o_i - r| - r_i - r_ee <= reach

For the recommended barrier (mixed-canonical-refined): its data, mixed-6, was relabelled by a
25-step hold (r006) and its refinement rounds labelled their new steps by 25 steps of standing
still; its card's max_step is 0.01 m: reach = 26 * 0.01 = 0.26 m. With the zoo's 2 cm end effector
a 5 cm bottle is within reach while its centre is within 0.33 m of the robot (a 3 cm jar 0.31 m, a
6 cm one 0.34 m), all inside the filter's 0.3 m radius for the near rule, and all inside the
distances its data covers (robot to object centre 0.03-0.90 m in datasets/mixed-6-sample). The
barrier's history (T = 10 states) looks back, not ahead: it says how the object got where it is,
and does not lengthen what the robot can reach.

The filter's near rule stays as it was: an object whose centre lies within `FilterConfig.radius`
of the robot is asked about, moving or not. Every zoo card's radius (0.3 m) lies inside the reach
of every object size of its envelope, so the reach bounds the motion rule alone, the one that
reached across the table. A caller's radius beyond the reach (the tests and benchmarks that time
every object evaluated set 10 m) has every object within it asked about, as asked.

A record does not carry its labels' hold: `LABEL_HOLD` is the longest any zoo card's data was
labelled with, taken for every card. The reach is an upper bound, so a card labelled over a shorter
look-ahead (bottles4-hold10: 10 steps; the one-step labels of bottles4-initial) only has more
objects asked about, as before this rule.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from dcbf_zoo.sim.config import SceneConfig

LABEL_HOLD = 25
"""Control steps of standing still the zoo's labels look ahead (mixed-6's `dcbf relabel --hold 25`,
the refinement recipes' `hold: 25`): the barrier's horizon is the move and these."""


def _scene_default(name: str) -> float:
    """The default of a `SceneConfig` field: the geometry of the zoo's data, read where it is set."""
    return next(f.default for f in fields(SceneConfig) if f.name == name)


@dataclass(frozen=True)
class Reach:
    """How far the robot can reach within the barrier's horizon, and the sizes the test adds."""

    distance: float
    """Surface to surface, m: (1 + hold) * max_step."""
    ee_radius: float
    """The end effector's radius, m (the zoo's data's: a 2 cm sphere)."""
    object_radius: float
    """Radius taken for objects whose sizes the filter does not keep (a barrier that reads no
    geometry), m: the largest of its envelope, else the zoo's bottle."""

    @classmethod
    def of(cls, max_step: float, largest_radius: float | None = None, hold: int = LABEL_HOLD) -> Reach:
        """The reach of a filter whose longest move is `max_step` (m), for a barrier whose labels
        look `hold` steps ahead; objects of unknown size taken at `largest_radius` (m; None: the
        zoo's bottle)."""
        if not (isinstance(hold, int) and hold >= 0):
            raise ValueError(f"hold={hold!r}: expected a whole number of control steps >= 0")
        radius = _scene_default("bottle_radius") if largest_radius is None else float(largest_radius)
        return cls(distance=(1 + hold) * float(max_step), ee_radius=_scene_default("ee_radius"), object_radius=radius)

    def within(self, distance: np.ndarray, radii: np.ndarray | None) -> np.ndarray:
        """(N,) bool: whether each object, its centre `distance` (N,) m from the robot's and of
        radius `radii` (N,) (None: `object_radius` each), has its surface within reach. NaN
        distances (objects never seen) are not."""
        if radii is None:
            return distance <= self.distance + self.ee_radius + self.object_radius
        return distance - radii <= self.distance + self.ee_radius
