"""The table both outsider's worlds stand their objects on (`user_world`, `household_world`): raw
MJCF text, nothing from `dcbf_zoo`."""

from __future__ import annotations

import math

TIMESTEP = 0.002  # MuJoCo timestep, s (implicitfast, multi-point CCD: cylinders on a table stay still at rest).
PUSHER_RADIUS = 0.025  # The pusher sphere's radius, m.
TABLE_FRICTION = 0.3  # Below every object's: MuJoCo takes the larger of two geoms' coefficients, so the object's own counts.
START_MARGIN = 0.1  # The start and the goal lie this far outside the object area's ends, m.


def exact(v) -> str:
    """A number written so that it reads back exactly."""
    return f"{float(v):.17g}"


def table_mjcf(name: str, area, centre, start, push_height: float, bodies: str, assets: str = "") -> str:
    """A scene around `bodies` (MJCF text): a table top at z = 0 wide enough for `area` (m) at any
    heading about `centre`, a mocap sphere `pusher` at `start` at `push_height`; `assets` its <asset>
    entries, if any."""
    g = exact
    reach = 0.5 * math.hypot(area[0] + 2 * START_MARGIN, area[1]) + 0.2  # any heading fits on the table
    cx, cy = centre
    asset = f"\n  <asset>\n    {assets}\n  </asset>" if assets else ""
    return f"""<mujoco model="{name}">
  <option timestep="{TIMESTEP}" integrator="implicitfast">
    <flag multiccd="enable"/>
  </option>{asset}
  <worldbody>
    <light pos="{g(cx)} {g(cy)} 2.5" dir="0 0 -1"/>
    <geom name="tabletop" type="box" pos="{g(cx)} {g(cy)} -0.02" size="{g(reach)} {g(reach)} 0.02" friction="{TABLE_FRICTION} 0.005 0.0001" rgba="0.55 0.4 0.3 1"/>
    <body name="pusher" mocap="true" pos="{g(start[0])} {g(start[1])} {g(push_height)}">
      <geom type="sphere" size="{PUSHER_RADIUS}" condim="1" rgba="0.2 0.7 0.3 1"/>
    </body>
    {bodies}
  </worldbody>
</mujoco>"""
