"""What moves objects besides the robot: a person's hand sweeping a lane of the table.

With `SceneConfig.others = "hand"` the scene holds a second kinematic (mocap) body, a low box
the size of a hand's edge, that sweeps the lane y = `hand_lane` (in the scene's frame, turned
with the scene by its heading) along the whole length of the area and back, at `hand_speed`.
It meets objects at 0.5-3.5 cm above the table, below the centre of mass of every object of the
package's families, so it slides what it meets rather than tipping it (DESIGN §2's criterion);
what it pushes into others is the physics' to decide, and the data label it as ever.

Its place is a pure function of the simulated time (`HandPath.at`), which MuJoCo's integration
state carries, so a state restored with `set_state` replays the hand exactly as it first ran.
Nothing here is seen by a controller or a filter: the hand is not one of the scene's objects.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.heading import yaw_quat

HAND_HALF_SIZE = (0.02, 0.06, 0.015)
"""Half sizes of the hand's box, m: 4 cm along its lane (its pushing face leads), 12 cm across, 3 cm tall."""
HAND_LIFT = 0.005
"""The box's underside above the table, m (it never drags on the table)."""
HAND_CLEARANCE = 0.01
"""The hand starts and turns back this far beyond the area's ends, m, clear of every object's disc."""


class HandPath(NamedTuple):
    """The hand's scripted path: back and forth between two points at a constant speed."""

    start: tuple[float, float]
    """(x, y) where it stands at time 0, m (world frame)."""
    end: tuple[float, float]
    """(x, y) where it turns back, m."""
    speed: float
    """m/s along the path (0: it stands at `start`)."""
    height: float
    """Its centre's height above the table, m."""
    yaw: float
    """Its box's turn about the vertical, radians (the scene's heading)."""

    @property
    def length(self) -> float:
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])

    def at(self, time: float) -> tuple[float, float]:
        """(x, y) of the hand at simulated `time` s: a triangle wave from start to end and back."""
        length = self.length
        if self.speed == 0.0 or length == 0.0:
            return self.start
        s = (self.speed * time) % (2 * length)
        f = (s if s <= length else 2 * length - s) / length
        return self.start[0] + f * (self.end[0] - self.start[0]), self.start[1] + f * (self.end[1] - self.start[1])


def hand_path(config: SceneConfig, heading: float) -> HandPath | None:
    """The hand's path in a scene of `config` turned by `heading` radians; None without a hand."""
    if config.others != "hand":
        return None
    reach = config.area[0] / 2 + HAND_HALF_SIZE[0] + HAND_CLEARANCE
    c, s = math.cos(heading), math.sin(heading)

    def turned(x: float, y: float) -> tuple[float, float]:
        return c * x - s * y, s * x + c * y

    height = HAND_LIFT + HAND_HALF_SIZE[2]
    return HandPath(turned(-reach, config.hand_lane), turned(reach, config.hand_lane), config.hand_speed, height, heading)


def hand_mjcf(path: HandPath) -> str:
    """The hand's mocap body, at its place at time 0 (after the end effector's, so mocap index 1)."""
    x, y = path.at(0.0)
    quat = " ".join(f"{q:.17g}" for q in yaw_quat(path.yaw))
    size = " ".join(f"{v:.17g}" for v in HAND_HALF_SIZE)
    return (
        f'<body name="hand" mocap="true" pos="{x:.17g} {y:.17g} {path.height:.17g}" quat="{quat}">'
        f'<geom name="hand" type="box" size="{size}" condim="1" priority="1" rgba="0.95 0.75 0.6 1"/>'
        f"</body>"
    )
