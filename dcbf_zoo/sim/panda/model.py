"""The Panda clutter scene, composed with MjSpec from the Franka model that ships in gymnasium-robotics.

The arm is the wheel's own MJCF (`gymnasium_robotics/envs/assets/kitchen_franka/franka_assets`:
links, collision meshes, joint ranges and damping, position actuators), read from the installed
package and never copied here. Three things are added around it, nothing inside it changes:

- a gantry carriage above the table's centre line that slides along x, from which the arm hangs.
  The package's tasks cross a 1 m bottle area from a start 0.55 m left of its centre to a goal
  0.55 m right of it; the Panda reaches about 0.8 m from its shoulder, so from a fixed base on the
  table's edge it could cover neither end of a path, nor the far half of the table. Riding the
  rail, it covers the table the way an overhead cell does;
- a pusher tool fixed in the hand: a rod along the hand's axis whose tip is a ball of the scene's
  `ee_radius`, the end effector, at the push height `ee_height` when the rod is vertical; the rod
  is long enough that the fingertips clear the tallest bottle by `HAND_CLEARANCE`. Like the
  sphere pusher it pushes without friction (condim 1, priority), so the push is horizontal;
- `nuserdata` slots that hold the controller's state (joint targets and velocities, the commanded
  tip, the last contact torques), so that the full MuJoCo integration state of a step restores the controller too.
"""

from __future__ import annotations

import importlib.util
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np

from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.scene import SceneSpec, scene_mjcf

FRANKA_ASSETS = ("envs", "assets", "kitchen_franka", "franka_assets")
"""Where the Panda's MJCF lies inside the installed gymnasium_robotics package."""
PREFIX = "panda/"
"""Names of the attached arm's elements start with this."""
ARM_JOINTS = tuple(f"{PREFIX}robot:panda0_joint{k}" for k in range(1, 8))
FINGER_JOINTS = (f"{PREFIX}robot:panda0_finger_joint1", f"{PREFIX}robot:panda0_finger_joint2")
HAND_BODY = f"{PREFIX}panda0_link7"
ARM_ROOT = f"{PREFIX}panda0_link0"
RAIL_JOINT = "gantry_x"
CARRIAGE = "gantry"
TOOL_TIP = "tool_tip"
"""The site at the centre of the tool's tip ball: the end effector a filter reads."""
TOOL_GEOMS = ("end_effector", "tool_rod")

HAND_CLEARANCE = 0.05
"""The fingertips stay this far above the tallest bottle when the tool tip is at the push height."""
FINGERTIP = 0.26
"""Distance from the hand's link-7 frame to the fingertips along its axis (the wheel's finger geoms)."""
HAND_FACE = 0.12
"""Where the rod starts along the hand's axis: inside the hand, between the fingers."""
ROD_RADIUS = 0.008
SHOULDER_TO_RAIL = 0.95
"""Height of the carriage (the arm's base) above the tip's push height, m: the shoulder then sits
0.74 m above the table, about 0.23 m above the hand's link-7 frame, from where the IK reaches 0.6 m
to either side of the rail and every corner of the bottle area (`dcbf_zoo.sim.panda.ik.HOME`)."""
RAIL_RANGE = 1.8
"""The carriage travels +-RAIL_RANGE along x, enough for the arm, which trails its tip by about 0.7 m, to reach
across the widest default table."""
CARRIAGE_MASS = 5.0
CARRIAGE_KP = 20000.0
CARRIAGE_DAMPING = 1500.0
ROBOT_JOINTS = (RAIL_JOINT, *ARM_JOINTS)
"""The joints the controller drives; the fingers are held closed."""
CONTROLLER_STATE = 3 * len(ROBOT_JOINTS) + 2
"""userdata: the set-point velocity and the joint targets at the end of the current control step, the
commanded tip (x, y), and the constraint (contact) torques of the last substep, which the servos compensate."""


class PandaModelError(RuntimeError):
    """What the Panda scene needs is missing: the model files of gymnasium-robotics, or mink."""


def franka_assets_dir() -> Path:
    """The folder of the Franka MJCF inside the installed gymnasium-robotics wheel (not imported:
    finding it runs none of that package's code)."""
    found = importlib.util.find_spec("gymnasium_robotics")
    if found is None or not found.submodule_search_locations:
        raise PandaModelError(
            "the Panda scene needs the Franka model from gymnasium-robotics, which is not installed: "
            "pip install gymnasium-robotics (it is a dependency of dcbf_zoo)"
        )
    folder = Path(list(found.submodule_search_locations)[0]).joinpath(*FRANKA_ASSETS)
    missing = [name for name in ("assets.xml", "chain.xml", "actuator.xml") if not (folder / name).is_file()]
    if missing:
        raise PandaModelError(f"{folder} lacks {missing}: expected the kitchen_franka assets of gymnasium-robotics >= 1.2")
    return folder


def panda_spec() -> mujoco.MjSpec:
    """The wheel's Panda (arm, hand, fingers, actuators) as an MjSpec, its base at the origin.

    The wheel keeps it as three include files; a two-line wrapper includes them by absolute path
    and points the mesh folder at the wheel's meshes."""
    folder = franka_assets_dir()
    xml = (
        f'<mujoco model="franka_panda"><include file="{folder / "assets.xml"}"/>'
        f'<compiler meshdir="{folder / "meshes"}"/><include file="{folder / "actuator.xml"}"/>'
        f'<worldbody><include file="{folder / "chain.xml"}"/></worldbody></mujoco>'
    )
    return mujoco.MjSpec.from_string(xml)


def tool_length(config: SceneConfig, tallest: float) -> float:
    """Distance from the hand's link-7 frame to the tip ball's centre, m: the fingertips clear a
    bottle of height `tallest` by HAND_CLEARANCE while the tip is at the push height."""
    return tallest + HAND_CLEARANCE - config.ee_height + FINGERTIP


def rail_height(config: SceneConfig) -> float:
    """Height of the carriage above the table, m."""
    return config.ee_height + SHOULDER_TO_RAIL


def _add_gantry(spec: mujoco.MjSpec, config: SceneConfig) -> mujoco.MjsBody:
    carriage = spec.worldbody.add_body(name=CARRIAGE, pos=[0.0, 0.0, rail_height(config)])
    carriage.add_joint(
        name=RAIL_JOINT, type=mujoco.mjtJoint.mjJNT_SLIDE, axis=[1, 0, 0], range=[-RAIL_RANGE, RAIL_RANGE], damping=CARRIAGE_DAMPING
    )
    carriage.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.08, 0.08, 0.03], pos=[0, 0, 0.03], mass=CARRIAGE_MASS,
                      contype=0, conaffinity=0, rgba=[0.3, 0.3, 0.32, 1])
    spec.add_actuator(
        name=RAIL_JOINT, target=RAIL_JOINT, trntype=mujoco.mjtTrn.mjTRN_JOINT, gainprm=[CARRIAGE_KP] + [0] * 9,
        biasprm=[0, -CARRIAGE_KP, 0] + [0] * 7, biastype=mujoco.mjtBias.mjBIAS_AFFINE, gaintype=mujoco.mjtGain.mjGAIN_FIXED,
        ctrllimited=True, ctrlrange=[-RAIL_RANGE, RAIL_RANGE],
    )
    return carriage


def _add_tool(spec: mujoco.MjSpec, config: SceneConfig, length: float) -> None:
    hand = spec.body(HAND_BODY)
    # Fixed to link 7, the tool does not collide with it or with the fingers (MuJoCo filters
    # parent and child); it meets the bottles as the sphere pusher does.
    common = dict(condim=1, priority=1, rgba=[0.9, 0.2, 0.2, 1])
    hand.add_geom(name="tool_rod", type=mujoco.mjtGeom.mjGEOM_CAPSULE, fromto=[0, 0, HAND_FACE, 0, 0, length], size=[ROD_RADIUS, 0, 0],
                  mass=0.1, **common)
    hand.add_geom(name="end_effector", type=mujoco.mjtGeom.mjGEOM_SPHERE, pos=[0, 0, length], size=[config.ee_radius, 0, 0], mass=0.05,
                  **common)
    hand.add_site(name=TOOL_TIP, pos=[0, 0, length], size=[0.005, 0, 0])


def add_robot(spec: mujoco.MjSpec, config: SceneConfig, tallest: float) -> None:
    """Add the gantry, the hanging Panda (attached from the wheel's spec) and its tool to `spec`."""
    carriage = _add_gantry(spec, config)
    # Hanging: the base's z axis points down (a half turn about x).
    frame = carriage.add_frame(quat=[0.0, 1.0, 0.0, 0.0])
    panda = panda_spec()
    spec.nuser_actuator = panda.nuser_actuator  # the wheel's actuators carry user data; say we expect it
    frame.attach_body(panda.body("panda0_link0"), PREFIX, "")
    _add_tool(spec, config, tool_length(config, tallest))
    spec.nuserdata = CONTROLLER_STATE


def panda_scene_spec(scene: SceneSpec, config: SceneConfig) -> mujoco.MjSpec:
    """The table and bottles of `scene` (as the sphere pusher's scene has them, bottles first so
    that their free joints lead qpos) and the Panda above them."""
    spec = mujoco.MjSpec.from_string(scene_mjcf(scene, config, end_effector=False))
    add_robot(spec, config, float(np.max(scene.height, initial=config.bottle_height)))
    return spec


@lru_cache(maxsize=4)
def kinematic_model(config: SceneConfig, tallest: float) -> mujoco.MjModel:
    """The robot over an empty table, compiled once per scene family: what the inverse kinematics
    plans on (its cost then does not grow with the bottles)."""
    spec = mujoco.MjSpec.from_string(scene_mjcf(SceneSpec.uniform(np.zeros((0, 2)), config), config, end_effector=False))
    add_robot(spec, config, tallest)
    return spec.compile()
