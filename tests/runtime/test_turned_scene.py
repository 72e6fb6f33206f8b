"""Closed loop on a scene written here, not by dcbf_zoo.sim (other names, sizes and pusher), turned
to four headings: the recommended barrier behind `MujocoSafetyFilter` does the same at each.

The scene uses MuJoCo's elliptic friction cone: the default pyramidal cone has its edges along
world axes, so a scene turned by other than a multiple of 90 degrees is another world
(`benchmarks/physics.py headings`); with the elliptic cone the turned world is the same world, and
what is left to differ is the filter."""

import math

import mujoco
import numpy as np
import pytest

from dcbf_zoo import load_barrier
from dcbf_zoo import MujocoSafetyFilter

CANS = {"can_a": (0.0, 0.03), "can_b": (0.13, -0.07), "can_c": (-0.12, 0.1), "can_d": (0.22, 0.05)}
START, GOAL = np.array([-0.35, 0.0]), np.array([0.38, 0.0])
PERIOD, SUBSTEPS = 0.04, 20


def scene_xml(heading_deg: float) -> str:
    turn = rotation(heading_deg)
    bodies = "".join(
        f'<body name="{name}" pos="{x:.6f} {y:.6f} 0.11"><freejoint/>'
        f'<geom type="cylinder" size="0.038 0.11" mass="1.4" friction="0.6 0.005 0.0001"/></body>'
        for name, (x, y) in ((n, turn @ np.array(p)) for n, p in CANS.items())
    )
    sx, sy = turn @ START
    return f"""<mujoco model="turned-cans">
  <option timestep="{PERIOD / SUBSTEPS}" integrator="implicitfast" cone="elliptic"><flag multiccd="enable"/></option>
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1" friction="0.6 0.005 0.0001"/>
    {bodies}
    <body name="tool" mocap="true" pos="{sx:.6f} {sy:.6f} 0.1"><geom type="sphere" size="0.025" friction="0.3 0.005 0.0001"/></body>
  </worldbody>
</mujoco>"""


def rotation(heading_deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(heading_deg)), math.sin(math.radians(heading_deg))
    return np.array([[c, -s], [s, c]])


def run(barrier, heading_deg: float, steps: int = 130, perception=None):
    model = mujoco.MjModel.from_xml_string(scene_xml(heading_deg))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    safety = MujocoSafetyFilter(barrier, model, data, end_effector="tool", objects="can_", perception=perception)
    goal = rotation(heading_deg) @ GOAL
    ids = safety.object_ids
    path, worst = [], 0.0
    for _ in range(steps):
        robot = data.mocap_pos[0, :2].copy()
        path.append(rotation(-heading_deg) @ robot)
        if np.linalg.norm(goal - robot) < 0.02:
            break
        to_goal = goal - robot
        u_nom = to_goal * min(1.0, 0.01 / np.linalg.norm(to_goal))
        u, _ = safety.filter(u_nom)
        for k in range(1, SUBSTEPS + 1):
            data.mocap_pos[0, :2] = robot + u * k / SUBSTEPS
            mujoco.mj_step(model, data)
        worst = max(worst, float(np.max(safety.object_states()[:, 3])))
    reached = bool(np.linalg.norm(goal - data.mocap_pos[0, :2]) < 0.02)
    return np.array(path), reached, math.degrees(worst)


@pytest.mark.parametrize("name", ["recommended"])
def test_the_filtered_task_is_the_same_at_four_headings(name):
    barrier = load_barrier(name)
    runs = {h: run(barrier, h) for h in (0.0, 90.0, 200.0, 315.0)}
    path0, reached0, tilt0 = runs[0.0]
    assert reached0 and tilt0 < 15.0, (reached0, tilt0)  # it gets there, safely, along +x ...
    for heading, (path, reached, tilt) in runs.items():
        assert reached and tilt < 15.0, (heading, reached, tilt)  # ... and at every other heading
        n = min(len(path), len(path0))
        assert abs(len(path) - len(path0)) <= 3, heading
        # the same path, turned (contact float order still differs with the heading: to 2 mm, not to the bit)
        assert np.max(np.linalg.norm(path[:n] - path0[:n], axis=1)) < 0.002, heading


def through(camera: str, heading: float, seed: int):
    from dcbf_zoo.runtime import Perception, PerceptionConfig

    path, reached, tilt = run(load_barrier("recommended"), heading, perception=Perception(PerceptionConfig.parse(camera), seed=seed))
    to_goal = np.linalg.norm(path - GOAL, axis=1)  # the path is recorded turned back to heading 0
    return reached, tilt, to_goal


def test_through_a_noisy_late_camera_it_still_gets_there_safely_and_never_backs_off():
    for heading in (0.0, 135.0):
        reached, tilt, to_goal = through("noise=0.005,tilt=1.5,delay=1", heading, seed=int(heading))
        assert reached and tilt < 15.0, (heading, reached, tilt)
        assert np.all(to_goal <= to_goal[0] + 1e-9)  # never farther from the goal than at the start


def test_through_an_occluding_camera_it_never_backs_off_and_the_heading_changes_nothing():
    for seed in (0, 1):
        outcomes = []
        for heading in (0.0, 135.0):
            reached, tilt, to_goal = through("dropout=0.02,dropout_steps=5", heading, seed)
            assert np.all(to_goal <= to_goal[0] + 1e-9)
            outcomes.append((reached, tilt >= 15.0))
        assert outcomes[0] == outcomes[1]


@pytest.mark.xfail(strict=True, reason="known: a bottle occluded while the robot pushes it is held at rest and can tip (README, issue 24)")
def test_an_occluded_bottle_in_the_push_is_not_tipped():
    reached, tilt, _ = through("dropout=0.02,dropout_steps=5", 0.0, seed=0)
    assert reached and tilt < 15.0
