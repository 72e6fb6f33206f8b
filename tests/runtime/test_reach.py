"""The reach rule (issue 34, `runtime.reach`): an object no move can bring the robot into contact with
within the barrier's horizon is not asked about, however it moves; within reach it is judged as before.
On the recommended barrier, whose B for a bottle sliding on its own 2-4 m away extrapolates below zero."""

import math

import numpy as np
import pytest

from dcbf_zoo import load_barrier
from dcbf_zoo.runtime import SafetyFilter

BOTTLE = (0.05, 0.2)  # radius and height, m: inside the recommended barrier's envelope
THIN = (0.03, 0.3)  # a thin, tall one: the recommended barrier refuses to push it at 12 cm
PUSH = 0.1
SLIDE = 0.003  # m a step: 7.5 cm/s at the barrier's 40 ms
DIRECTIONS = [k * math.pi / 4 for k in range(8)]


@pytest.fixture(scope="module")
def recommended():
    return load_barrier("recommended")


def unit(angle: float) -> np.ndarray:
    return np.array([math.cos(angle), math.sin(angle)])


def sliding_bottle_episode(barrier, distance: float, bearing: float, heading: float, steps: int = 12) -> int:
    """Steps on which the nominal (1 cm along +x) was kept: the robot in free space, one bottle
    `distance` m away at `bearing`, sliding 3 mm a step along `heading` on its own."""
    safety, robot, kept = SafetyFilter(barrier), np.zeros(2), 0
    start = unit(bearing) * distance
    for t in range(steps):
        bottle = start + t * SLIDE * unit(heading)
        u, info = safety.step(robot, [[*bottle, BOTTLE[1] / 2, 0.0]], [0.01, 0.0], sizes=[BOTTLE], push_height=PUSH)
        assert info["untrusted"] is None and info["n_unknown"] == 0 and info["n_missing"] == 0
        kept += bool(info["nominal_kept"])
        robot = robot + u
    return kept


@pytest.mark.parametrize("distance", [0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0])
def test_a_bottle_sliding_on_its_own_out_of_reach_keeps_the_nominal(recommended, distance):
    """The issue's target: the nominal kept on >= 95% of steps, the bottle at 8 bearings sliding in 8
    headings (before the rule: 37% at 1.5 m, 8-9% from 2 m)."""
    kept = sum(sliding_bottle_episode(recommended, distance, b, h) for b in DIRECTIONS for h in DIRECTIONS)
    assert kept / (12 * 64) >= 0.95, f"{distance} m: the nominal kept on {kept} of {12 * 64} steps"


def test_the_reach_of_the_recommended_barrier(recommended):
    """(1 + 25 hold steps) * 1 cm between surfaces: a 5 cm bottle is within reach of the zoo's 2 cm
    end effector while its centre is within 0.33 m."""
    from dcbf_zoo.runtime.reach import LABEL_HOLD, Reach

    reach = SafetyFilter(recommended).reach
    assert LABEL_HOLD == 25 and reach == Reach(distance=pytest.approx(0.26), ee_radius=0.02, object_radius=pytest.approx(0.06, abs=1e-4))
    centres = np.array([0.329, 0.331, np.nan])
    np.testing.assert_array_equal(reach.within(centres, np.full(3, 0.05)), [True, False, False])
    np.testing.assert_array_equal(reach.within(centres, None), [True, True, False])  # unknown sizes: the envelope's largest, 6 cm
    with pytest.raises(ValueError, match="hold=-1"):
        Reach.of(0.01, hold=-1)


def test_a_bottle_sliding_into_reach_is_evaluated_and_can_still_refuse_a_move_that_would_hit_it(recommended):
    """A thin bottle slides from 0.5 m to the robot and stops against it: beyond reach it is named out of
    reach and not asked about; within reach it is judged on the history it slid in with, and the
    move into it is refused."""
    safety, robot = SafetyFilter(recommended), np.zeros(2)
    contact = THIN[0] + 0.02
    xs = np.concatenate([np.arange(0.5, contact, -SLIDE), np.full(4, contact)])
    seen = []
    for x in xs:
        u, info = safety.step(robot, [[x, 0.0, THIN[1] / 2, 0.0]], [0.01, 0.0], sizes=[THIN], push_height=0.12, explain=True)
        beyond = x - THIN[0] - 0.02 > safety.reach.distance + 1e-9
        seen.append(beyond)
        if beyond:
            assert info["n_objects_evaluated"] == 0 and info["n_out_of_reach"] == 1 and info["nominal_kept"]
            assert info["out_of_reach"].tolist() == [0] and info["out_of_reach_moving"].tolist() == ([0] if x < 0.5 else [])
        else:
            assert info["n_out_of_reach"] == 0 and info["evaluated"].tolist() == [0] and "moved" in info["evaluated_why"][0]
    assert any(seen) and not all(seen)
    assert not info["nominal_kept"] and info["b_nominal"] < safety.config.margin and u[0] < 0.01 - 1e-6  # it would hit the bottle


def test_an_object_out_of_reach_cannot_change_which_move_is_safe(recommended):
    """Beside a bottle the robot is pushing, a bottle sliding 2 m away changes no decision (before the
    rule its B, below zero, held the robot back), and is neither missing nor unknown."""
    rows = {}
    for far in (False, True):
        safety, robot, steps = SafetyFilter(recommended), np.array([-0.2, 0.0]), []
        for t in range(30):
            objects = [[0.0, 0.0, THIN[1] / 2, 0.0]] + ([[2.0 - t * SLIDE, 0.5, THIN[1] / 2, 0.0]] if far else [])
            u, info = safety.step(robot, objects, [0.01, 0.0], sizes=[THIN] * len(objects), push_height=0.12)
            assert info["n_unknown"] == 0 and info["n_missing"] == 0 and info["n_out_of_reach"] == int(far)
            steps.append((u, info["nominal_kept"], info["b_global"]))
            robot = robot + u
        rows[far] = steps
    assert not all(kept for _, kept, _ in rows[False])  # the near bottle did refuse moves
    for (u0, kept0, b0), (u1, kept1, b1) in zip(rows[False], rows[True]):
        np.testing.assert_array_equal(u0, u1)
        assert kept0 == kept1 and b0 == b1
