"""A barrier that reads each object's geometry (the shipped `mixed-refined`), asked without it:
the zero action and a reason, never a raise; with no objects there is nothing to ask."""

import mujoco
import numpy as np
import pytest

from dcbf_zoo.runtime import SafetyFilter
from dcbf_zoo.runtime.mujoco_filter import MujocoSafetyFilter
from dcbf_zoo.zoo import load_barrier

OBJECTS = [[0.105, 0.0, 0.1, 0.0], [0.3, 0.3, 0.1, 0.0]]
SIZES = [[0.03, 0.2], [0.03, 0.2]]


@pytest.fixture(scope="module")
def geometry_barrier():
    barrier = load_barrier("mixed-refined")
    assert barrier.config.uses_geometry
    return barrier


@pytest.mark.parametrize(
    "extras, missing",
    [({}, "sizes and push_height"), ({"sizes": SIZES}, "push_height"), ({"push_height": 0.1}, "sizes")],
    ids=["neither", "no-push-height", "no-sizes"],
)
def test_geometry_not_given_gives_the_zero_action_and_says_what_is_missing(geometry_barrier, extras, missing):
    safety = SafetyFilter(geometry_barrier)
    u, info = safety.step([0.0, 0.0], OBJECTS, [0.01, 0.0], **extras)
    np.testing.assert_array_equal(u, [0.0, 0.0])
    assert info["untrusted"].startswith(f"{missing} not given; this barrier reads each object's geometry"), info["untrusted"]
    assert "expected sizes=(N, 2)" in info["untrusted"]
    # the objects' states were readable: the next, complete step goes on from them
    u, info = safety.step([0.0, 0.0], OBJECTS, [0.01, 0.0], sizes=SIZES, push_height=0.1)
    assert info["untrusted"] is None and not info["history_reset"]


def test_no_objects_needs_no_geometry(geometry_barrier):
    u, info = SafetyFilter(geometry_barrier).step([0.0, 0.0], np.zeros((0, 4)), [0.02, 0.0])
    np.testing.assert_allclose(u, [0.01, 0.0])
    assert info["nominal_kept"] and info["untrusted"] is None


def test_a_mujoco_filter_over_no_objects_passes_the_nominal_for_a_geometry_barrier(geometry_barrier):
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body name="hand" pos="0.1 0.2 0.3"><geom size="0.02"/></body></worldbody></mujoco>'
    )
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    mf = MujocoSafetyFilter(geometry_barrier, model, data, end_effector="hand", objects=[])
    u, info = mf.filter(np.array([0.02, 0.0]))
    np.testing.assert_allclose(u, [0.01, 0.0])
    assert info["nominal_kept"] and info["untrusted"] is None
