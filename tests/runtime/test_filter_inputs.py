"""The filter refuses what it cannot read: a reasoned zero action, never a guess and never a raise."""

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import array_shapes, arrays, scalar_dtypes
from toy_barriers import DiscBarrier

from dcbf_zoo.runtime import SafetyFilter
from dcbf_zoo.runtime.mujoco_filter import MujocoSafetyFilter

OBJECTS = "expected (N, 4): x, y, z, tilt per object"
GOOD_OBJECTS = [[0.105, 0.0, 0.1, 0.0]]


@pytest.mark.parametrize(
    "objects, reason",
    [
        (np.zeros((4, 3)), f"objects has shape (4, 3); {OBJECTS}"),  # was read as 3 objects
        (np.zeros((2, 6)), f"objects has shape (2, 6); {OBJECTS}"),  # was read as 3 objects
        (np.zeros(12), f"objects has shape (12,); {OBJECTS}"),  # was read as 3 objects
        (np.zeros((3, 3)), f"objects has shape (3, 3); {OBJECTS}"),  # raised ValueError
        (np.zeros((1, 2, 4)), f"objects has shape (1, 2, 4); {OBJECTS}"),
        (np.zeros((0, 3)), f"objects has shape (0, 3); {OBJECTS}"),
        ([[0.1, 0, 0.1, 0], [0.2, 0, 0.1]], "objects cannot be read as one array"),  # ragged: raised ValueError
        (np.array([["a", "b", "c", "d"]]), "objects has dtype <U1; expected real numbers"),
        (np.zeros((1, 4), dtype=complex), "objects has dtype complex128; expected real numbers"),
        (np.array([[0.1, 0, 0.1, None]], dtype=object), "objects has dtype object; expected real numbers"),
        ("bottles", "objects has dtype <U7; expected real numbers"),
        (np.zeros((1, 4), dtype=bool), "objects has dtype bool; expected real numbers"),
    ],
)
def test_objects_of_the_wrong_shape_or_type_give_the_zero_action_and_say_what_was_expected(objects, reason):
    f = SafetyFilter(DiscBarrier())
    f.step([0, 0], GOOD_OBJECTS, [0.01, 0])
    u, info = f.step([0, 0], objects, [0.01, 0])
    np.testing.assert_array_equal(u, [0, 0])
    assert info["untrusted"].startswith(reason), info["untrusted"]
    assert info["history_reset"]  # the step is missing from the history, which starts over


@pytest.mark.parametrize(
    "robot, u_nom, reason",
    [
        ([0, 0, 0], [0.01, 0], "robot_xy has shape (3,); expected (2,): the end effector's planar x, y in metres"),
        ([[0, 0]], [0.01, 0], "robot_xy has shape (1, 2); expected (2,)"),
        (0.0, [0.01, 0], "robot_xy has shape (); expected (2,)"),
        ("00", [0.01, 0], "robot_xy has dtype <U2; expected real numbers"),
        ([1j, 0], [0.01, 0], "robot_xy has dtype complex128; expected real numbers"),
        ([0, 0], [0.01], "u_nom has shape (1,); expected (2,): a planar step in metres"),
        ([0, 0], [[0.01], [0]], "u_nom has shape (2, 1); expected (2,)"),
        ([0, 0], [None, 0.0], "u_nom has dtype object; expected real numbers"),
        ([0, 0], [[0.01, 0], [0]], "u_nom cannot be read as one array"),
    ],
)
def test_a_robot_position_or_action_of_the_wrong_shape_or_type_gives_the_zero_action(robot, u_nom, reason):
    u, info = SafetyFilter(DiscBarrier()).step(robot, GOOD_OBJECTS, u_nom)
    np.testing.assert_array_equal(u, [0, 0])
    assert info["untrusted"].startswith(reason), info["untrusted"]


@pytest.mark.parametrize("empty", [np.zeros((0, 4)), [], np.array([]), ()], ids=["zeros(0,4)", "list", "array", "tuple"])
def test_no_objects_keeps_the_clipped_nominal(empty):
    u, info = SafetyFilter(DiscBarrier()).step([0, 0], empty, [0.03, 0.04])
    np.testing.assert_allclose(u, [0.006, 0.008])
    assert info["nominal_kept"] and info["untrusted"] is None and info["n_objects_evaluated"] == 0


anything = st.one_of(
    st.none(),
    st.text(max_size=4),
    st.lists(st.one_of(st.floats(), st.integers(), st.lists(st.floats(), max_size=5)), max_size=5),
    arrays(st.one_of(scalar_dtypes(), st.just(np.dtype(object))), array_shapes(min_dims=0, max_dims=3, min_side=0, max_side=5)),
)


@settings(max_examples=150, deadline=None)
@given(robot=anything, objects=anything, u_nom=anything)
def test_no_input_makes_the_filter_raise(robot, objects, u_nom):
    u, info = SafetyFilter(DiscBarrier()).step(robot, objects, u_nom)
    assert u.shape == (2,) and np.all(np.isfinite(u)) and np.linalg.norm(u) <= 0.01 + 1e-12
    assert info["untrusted"] is None or not np.any(u)


def test_a_mujoco_filter_over_no_objects_passes_the_nominal():
    model = mujoco.MjModel.from_xml_string(
        '<mujoco><worldbody><body name="hand" pos="0.1 0.2 0.3"><geom size="0.02"/></body></worldbody></mujoco>'
    )
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    mf = MujocoSafetyFilter(DiscBarrier(), model, data, end_effector="hand", objects=[])
    assert mf.object_states().shape == (0, 4)
    u, info = mf.filter(np.array([0.02, 0.0]))  # raised IndexError before
    np.testing.assert_allclose(u, [0.01, 0.0])
    assert info["nominal_kept"] and info["untrusted"] is None


def test_the_physics_oracle_refuses_an_action_it_cannot_read_the_same_way():
    from dcbf_zoo.runtime.oracle import PhysicsOracleFilter

    u, info = PhysicsOracleFilter().step([0, 0], GOOD_OBJECTS, [[0.01, 0]])  # refused before too, now saying what it expected
    np.testing.assert_array_equal(u, [0, 0])
    assert info["untrusted"].startswith("u_nom has shape (1, 2); expected (2,)")
    _, info = PhysicsOracleFilter().step([0, 0], GOOD_OBJECTS, ["a", "b"])  # raised ValueError before
    assert info["untrusted"].startswith("u_nom has dtype <U1")
