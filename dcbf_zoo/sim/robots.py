"""The robots a clutter scene can be pushed with, by name: the kinematic sphere and the Panda.

Every world has `ClutterWorld`'s interface; rollouts, hold checks, the oracle and the filters
take the world a name gives. Making a Panda world needs gymnasium-robotics and mink.
"""

from __future__ import annotations

from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.panda.world import PandaWorld
from dcbf_zoo.sim.scene import SceneSpec
from dcbf_zoo.sim.world import ClutterWorld

ROBOTS = {"sphere": ClutterWorld, "panda": PandaWorld}
"""sphere: a kinematic (mocap) ball at the push height; panda: a Franka Panda's tool tip (IK by mink)."""


def check_robot(robot: str) -> str:
    """`robot` if it names a robot; a ValueError naming the choices otherwise."""
    if robot not in ROBOTS:
        raise ValueError(f"robot={robot!r}: expected one of {sorted(ROBOTS)}")
    return robot


def make_world(robot: str, spec: SceneSpec, config: SceneConfig) -> ClutterWorld:
    """The world of scene `spec` with `robot` as its end effector."""
    return ROBOTS[check_robot(robot)](spec, config)
