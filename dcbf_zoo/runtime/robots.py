"""What the filter needs to know about each robot of `dcbf_zoo.sim.robots`: settings a filter in front
of it starts from (explicit settings win).

The zoo's barriers learned from a kinematic (mocap) sphere. MuJoCo gives a mocap body no velocity,
so the damping of its contact with a bottle works against the bottle's motion and the sphere sinks
9.6 mm into a bottle it slides at full speed (`benchmarks/panda_vs_sphere.py` measures it); the
Panda's tool tip is a moving body, its contact damps the relative velocity and it sinks 0.2 mm.
For the same move the arm is then further into a bottle than the barrier's data would have had the
sphere, and bottles it pushes lean further (a 2 cm push at 12 cm, friction 0.45-0.55, tilts one by
10 deg under the sphere, by 21-39 deg under the arm). `lead` judges each move longer, nearer where
the data would have put the sphere. 0.5 was chosen on the validation tasks 20000-20019 at 4, 10, 20 and 40 bottles (Do
Nothing behind bottles4-hold10-refined-s0.01; `benchmarks/panda_lead.py`), not on the benchmark's.
"""

from __future__ import annotations

from typing import Any

FILTER_SETTINGS: dict[str, dict[str, Any]] = {
    "sphere": {},
    "panda": {"lead": 0.5},
}


def robot_filter_settings(robot: str, **explicit: Any) -> dict[str, Any]:
    """FilterConfig overrides for a filter in front of `robot`, with `explicit` ones on top (a robot
    not named here starts from the paper's settings)."""
    return {**FILTER_SETTINGS.get(robot, {}), **explicit}
