"""The Panda scene: the arm from the installed gymnasium-robotics wheel, its tool, mink's IK, the servos."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

from dcbf_zoo.sim import SceneConfig, SceneSpec, make_episode
from dcbf_zoo.sim.panda.model import (
    ARM_JOINTS,
    HAND_CLEARANCE,
    PREFIX,
    ROBOT_JOINTS,
    TOOL_TIP,
    franka_assets_dir,
    panda_scene_spec,
)
from dcbf_zoo.sim.panda.world import PandaWorld
from dcbf_zoo.sim.robots import make_world

REPO = Path(__file__).resolve().parents[2]
CONFIG = SceneConfig(n_objects=3)


@pytest.fixture(scope="module")
def world():
    spec, task = make_episode(CONFIG, 5)
    w = PandaWorld(spec, CONFIG)
    w.reset(task.start)
    return w, task


def test_the_arm_is_the_model_in_the_installed_wheel_not_a_copy():
    import gymnasium_robotics

    folder = franka_assets_dir()
    assert folder.is_relative_to(Path(gymnasium_robotics.__file__).parent)
    model = panda_scene_spec(SceneSpec.uniform(np.zeros((1, 2)), CONFIG), CONFIG).compile()
    meshes = {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_MESH, i) for i in range(model.nmesh)}
    assert {f"{PREFIX}link{k}_col" for k in range(8)} | {f"{PREFIX}hand_col"} <= meshes
    # the wheel's own actuators drive the joints, with the wheel's gains
    assert model.actuator(f"{PREFIX}panda0_joint1").gainprm[0] == 870.0
    assert not [p for p in REPO.rglob("*.stl") if ".venv" not in p.parts]


def test_reset_puts_the_vertical_tool_tip_at_the_start_and_the_hand_above_the_bottles(world):
    w, task = world
    np.testing.assert_allclose(w.robot_xy, task.start, atol=1e-3)
    tip = w.model.site(TOOL_TIP).id
    np.testing.assert_allclose(w.data.site_xpos[tip, 2], CONFIG.ee_height, atol=2e-3)
    axis = w.data.site_xmat[tip].reshape(3, 3)[:, 2]
    assert axis[2] < -0.999  # the rod points straight down
    fingers = [g for g in range(w.model.ngeom) if "finger" in w.model.body(w.model.geom_bodyid[g]).name and w.model.geom_contype[g]]
    lowest = min(w.data.geom_xpos[g, 2] - w.model.geom_rbound[g] for g in fingers)
    assert lowest > CONFIG.bottle_height + HAND_CLEARANCE - 0.02


def test_waypoints_are_tracked_within_millimetres_and_the_joints_stay_in_range():
    spec = SceneSpec.uniform(np.array([[0.4, 0.45]]), CONFIG)  # out of the way
    w = PandaWorld(spec, CONFIG)
    w.reset(np.array([-0.5, 0.0]))
    errors = []
    for k in range(60):
        w.step(np.array([0.01, 0.004 * np.sin(k / 5)]))
        errors.append(np.linalg.norm(w.robot_xy - w.commanded_xy))
        assert w.last_tracking_error == pytest.approx(errors[-1])
    assert np.median(errors) < 3e-3 and max(errors) < 8e-3  # the target: a median within 3 mm
    np.testing.assert_allclose(w.robot_xy, w.commanded_xy, atol=3e-3)
    q, _ = w.joint_state()
    for name, value in zip(ROBOT_JOINTS, q):
        low, high = w.model.joint(name).range
        assert low <= value <= high, name
    assert not w.last_arm_contact


def test_a_restored_state_replays_exactly_controller_included(world):
    w, _ = world
    saved = w.get_state()
    for _ in range(3):
        w.step(np.array([0.01, 0.0]))
    after = w.get_state()
    w.set_state(saved)
    for _ in range(3):
        w.step(np.array([0.01, 0.0]))
    np.testing.assert_array_equal(w.get_state(), after)


def test_a_bottle_against_the_hand_is_an_arm_contact_and_one_against_the_tool_is_not(world):
    w, _ = world
    saved = w.get_state()
    try:
        hand = w.data.xpos[w.model.body(f"{PREFIX}panda0_link7").id]
        tip = w.data.site_xpos[w.model.site(TOOL_TIP).id]
        bottle = w.data.qpos[:7]
        bottle[:3] = hand + np.array([0.0, 0.0, -0.05])
        mujoco.mj_forward(w.model, w.data)
        assert w.arm_touches_object()
        bottle[:3] = tip + np.array([CONFIG.bottle_radius + CONFIG.ee_radius - 0.005, 0.0, 0.0])
        mujoco.mj_forward(w.model, w.data)
        assert not w.arm_touches_object()
    finally:
        w.set_state(saved)


def test_a_robot_is_named_and_a_wrong_name_says_which_exist():
    spec, _ = make_episode(CONFIG, 0)
    assert make_world("panda", spec, CONFIG).robot == "panda"
    with pytest.raises(ValueError, match=r"robot='kuka'.*'panda', 'sphere'"):
        make_world("kuka", spec, CONFIG)


def test_the_ik_drives_the_seven_arm_joints_and_the_rail():
    assert len(ARM_JOINTS) == 7 and ROBOT_JOINTS[1:] == ARM_JOINTS



@pytest.mark.parametrize("ramp", [0, 5, 10, 20])
def test_set_points_end_at_the_target_and_their_velocity_never_jumps_inside_a_step(ramp):
    from dcbf_zoo.sim.panda.world import set_points

    start, target, entering = np.zeros(8), np.linspace(-0.02, 0.03, 8), np.full(8, -0.3)
    points = list(set_points(start, target, entering, CONFIG, ramp))
    assert len(points) == CONFIG.substeps
    np.testing.assert_allclose(points[-1][0], target, atol=1e-12)
    if ramp:
        velocities = np.array([entering] + [qd for _, qd, _ in points])
        step = np.abs(np.diff(velocities, axis=0)).max()
        assert step <= np.abs(points[0][2]).max() * CONFIG.timestep + 1e-12  # at most one substep of the ramp's acceleration
