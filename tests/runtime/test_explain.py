"""`SafetyFilter.step(..., explain=True)`: what a step knew, and that it agrees with what it decided."""

import math

import numpy as np
import pytest
from toy_barriers import DiscBarrier

import dcbf_zoo
from dcbf_zoo.runtime import SafetyFilter
from dcbf_zoo.runtime.explain import EXPLAIN_KEYS, Explaining, evaluation_reasons

UPRIGHT = lambda x, y: [x, y, 0.1, 0.0]  # noqa: E731


def agrees_with_the_decision(u: np.ndarray, info: dict) -> None:
    """The explanation names the move returned, its B is b_global, and the binding object is the argmin."""
    c, b, m = len(info["candidates"]), info["candidate_b"], len(info["evaluated"])
    assert info["candidates"].shape == (c, 2) and b.shape == (c,) and info["object_b"].shape == (m,)
    assert len(info["evaluated_why"]) == m and info["n_objects_evaluated"] == m
    # kept: u is the move shown; refused: every candidate, of which the step scored n_candidates
    assert c == 1 if info["nominal_kept"] else c >= info["n_candidates"]
    np.testing.assert_allclose(info["candidates"][info["chosen"]], u)
    assert b[info["chosen"]] == pytest.approx(info["b_global"])
    assert info["object_b"].min() == pytest.approx(info["b_global"])
    assert info["evaluated"][np.argmin(info["object_b"])] == info["binding_object"]


def test_a_rejected_nominal_explains_every_candidate_and_the_choice():
    f = SafetyFilter(DiscBarrier(clearance=0.1))
    u, info = f.step([0, 0], [UPRIGHT(0.105, 0), UPRIGHT(0.0, 0.2), UPRIGHT(2.0, 0)], [0.01, 0], explain=True)
    assert not info["nominal_kept"] and len(info["candidates"]) == 66 and info["margin"] == 0.0
    agrees_with_the_decision(u, info)
    np.testing.assert_array_equal(info["evaluated"], [0, 1])  # the far one is neither near nor moving
    assert info["evaluated_why"] == ["near", "near"]
    # B of each candidate is the disc's: distance to the nearest evaluated object less the clearance
    objects = np.array([[0.105, 0], [0.0, 0.2]])
    expected = np.min(np.linalg.norm(info["candidates"][:, None] - objects[None], axis=2), axis=1) - 0.1
    np.testing.assert_allclose(info["candidate_b"], expected, atol=1e-6)
    assert np.all(info["candidate_b"][info["candidate_b"] >= 0] >= 0) and info["candidate_b"][0] < 0  # the nominal failed


def test_a_kept_nominal_and_a_step_with_nothing_evaluated_explain_the_one_move_scored():
    f = SafetyFilter(DiscBarrier(clearance=0.1))
    u, info = f.step([0, 0], [UPRIGHT(0.25, 0)], [0.01, 0], explain=True)
    assert info["nominal_kept"] and info["chosen"] == 0
    agrees_with_the_decision(u, info)
    f.reset()
    u, info = f.step([0, 0], [UPRIGHT(2.0, 0)], [0.01, 0], explain=True)
    assert info["candidates"].shape == (1, 2) and info["candidate_b"][0] == math.inf and len(info["evaluated"]) == 0
    np.testing.assert_array_equal(info["candidates"][0], u)


def test_fallbacks_are_explained_too():
    f = SafetyFilter(DiscBarrier(clearance=0.5))
    u, info = f.step([0, 0], [UPRIGHT(0.05, 0)], [0.01, 0], explain=True)
    assert info["fallback"] and np.all(info["candidate_b"] < 0)
    agrees_with_the_decision(u, info)


def test_why_an_object_was_evaluated_near_moved_or_tilted():
    f = SafetyFilter(DiscBarrier(clearance=0.01))
    # within reach (a 5 cm object's centre within 0.33 m: `runtime.reach`), beyond the 0.3 m radius, and beyond reach
    objects = np.array([UPRIGHT(0.1, 0), UPRIGHT(0.31, 0), UPRIGHT(0, 0.325), UPRIGHT(1.0, 0), UPRIGHT(3.0, 0)])
    f.step([0, 0], objects, [0.01, 0])
    objects[[1, 3], 0] += 0.01  # moved 1 cm
    objects[2, 3] = math.radians(3)  # tilted 3 deg
    _, info = f.step([0, 0], objects, [0.01, 0], explain=True)
    assert dict(zip(info["evaluated"].tolist(), info["evaluated_why"])) == {0: "near", 1: "moved", 2: "tilted"}
    # beyond reach: not asked about, moving or not, and named as such
    assert info["n_out_of_reach"] == 2 and info["out_of_reach"].tolist() == [3, 4] and info["out_of_reach_moving"].tolist() == [3]
    history = np.array([objects, objects])
    history[0, 0, 0] -= 0.01
    assert evaluation_reasons(history, np.zeros(2), np.array([0]), 0.3, 0.002, 1.0) == ["near+moved"]


def test_explain_off_leaves_the_info_and_the_decision_as_they_were():
    """explain=False is the step without the parameter, key for key; explain=True only adds keys."""
    objects = [UPRIGHT(0.105, 0), UPRIGHT(0.0, 0.2)]
    runs = {}
    for mode in ("absent", False, True):
        f = SafetyFilter(DiscBarrier(clearance=0.1))
        steps = []
        for k in range(3):
            robot = [0.001 * k, 0.0]
            steps.append(f.step(robot, objects, [0.01, 0]) if mode == "absent" else f.step(robot, objects, [0.01, 0], explain=mode))
        runs[mode] = steps
    for (u0, i0), (u1, i1), (u2, i2) in zip(runs["absent"], runs[False], runs[True]):
        np.testing.assert_array_equal(u0, u1)
        np.testing.assert_array_equal(u0, u2)
        assert i0 == i1 and not set(EXPLAIN_KEYS) & set(i1)
        assert set(i2) == set(i0) | set(EXPLAIN_KEYS) and all(i2[k] == i0[k] for k in i0)


def test_an_untrusted_step_adds_no_explanation():
    _, info = SafetyFilter(DiscBarrier()).step([0, 0], [[0.1, 0, math.nan, 0]], [0.01, 0], explain=True)
    assert info["untrusted"] and not set(EXPLAIN_KEYS) & set(info)


def test_candidates_are_in_the_callers_units_when_it_calls_faster_than_the_barrier():
    f = SafetyFilter(DiscBarrier(clearance=0.1), control_period=0.02)  # half the barrier's 40 ms: moves judged twice as long
    u, info = f.step([0, 0], [UPRIGHT(0.105, 0)], [0.005, 0], explain=True)
    assert not info["nominal_kept"]  # 5 mm would keep 10 cm clear; judged as 1 cm it does not
    np.testing.assert_allclose(info["candidates"][info["chosen"]], u)
    assert np.max(np.linalg.norm(info["candidates"], axis=1)) == pytest.approx(0.005)


def test_a_published_barrier_explains_in_agreement_with_its_decisions():
    barrier = dcbf_zoo.load_barrier("bottles4-hold10-refined-s0.01")
    safety = Explaining(SafetyFilter(barrier, margin=0.5))  # a margin no move meets: candidates scored every step
    safety.reset()
    objects = np.array([UPRIGHT(0.09, 0.0), UPRIGHT(0.1, 0.12), UPRIGHT(0.9, 0.9)])
    for k in range(4):
        u, info = safety.step([0.002 * k, 0.0], objects, [0.01, 0.0])
        agrees_with_the_decision(u, info)
    assert len(safety.infos) == 4 and safety.infos[-1]["n_candidates"] == 66
    np.testing.assert_array_equal(safety.nominal[-1], [0.01, 0.0])
