"""Physics probes: small experiments that check the simulator behaves like the real thing.

`push_single_bottle` pushes one upright bottle slowly at a chosen height. Quasi-statically a
bottle of radius r pushed horizontally at height h tips about its base edge when the push
force m g r / h needed to tip it is smaller than the force mu m g needed to slide it, i.e. it
tips iff mu > r / h, and slides otherwise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.heading import turn_points
from dcbf_zoo.sim.scene import SceneSpec
from dcbf_zoo.sim.tasks import SAFETY_THRESHOLD_DEG
from dcbf_zoo.sim.world import ClutterWorld

UPRIGHT_DEG = 5.0


@dataclass(frozen=True)
class PushOutcome:
    friction: float
    push_height: float
    critical_friction: float
    """r / h: the quasi-static criterion predicts tipping iff friction exceeds this."""
    max_tilt_deg: float
    slide: float
    """How far the bottle's base travelled, m."""

    @property
    def predicted(self) -> str:
        return "tip" if self.friction > self.critical_friction else "slide"

    @property
    def observed(self) -> str:
        if self.max_tilt_deg >= SAFETY_THRESHOLD_DEG:
            return "tip"
        return "slide" if self.max_tilt_deg < UPRIGHT_DEG and self.slide > 0.01 else "neither"


def push_single_bottle(
    friction: float,
    push_height: float,
    mass: float = 1.6,
    speed: float = 0.05,
    distance: float = 0.15,
    config: SceneConfig | None = None,
    heading: float = 0.0,
) -> PushOutcome:
    """Push one bottle along +x at `speed` m/s for `distance` m of contact, centre at `push_height` m;
    with `heading` (radians), the same push with the world turned by it (`dcbf_zoo.sim.heading`)."""
    base = config or SceneConfig()
    cfg = replace(base, n_objects=1, ee_height=push_height, max_step=min(base.max_step, speed * base.control_period))
    spec = replace(SceneSpec.uniform(np.zeros((1, 2)), cfg, mass=mass, friction=friction), heading=heading)
    world = ClutterWorld(spec, cfg)
    gap = 0.002
    world.reset(turn_points(np.array([-(cfg.bottle_radius + cfg.ee_radius + gap), 0.0]), heading))
    start_base = world.object_states()[0, :2].copy()
    max_tilt = 0.0
    push = turn_points(np.array([cfg.max_step, 0.0]), heading)
    for _ in range(int(math.ceil((distance + gap) / cfg.max_step))):
        world.step(push)
        max_tilt = max(max_tilt, float(world.tilts()[0]))
    # The base (lowest point of the axis) is what slides; the centre also moves when tipping.
    obj = world.object_states()[0]
    return PushOutcome(
        friction=friction,
        push_height=push_height,
        critical_friction=cfg.bottle_radius / push_height,
        max_tilt_deg=math.degrees(max_tilt),
        slide=float(np.linalg.norm(obj[:2] - start_base)),
    )
