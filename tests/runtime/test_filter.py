import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from toy_barriers import DiscBarrier

from dcbf_zoo.runtime import FilterConfig, SafetyFilter, candidate_actions, choose
from dcbf_zoo.runtime.filter import BATCHES

UPRIGHT = lambda x, y: [x, y, 0.1, 0.0]


def test_candidates_hold_the_nominal_and_zero_actions_and_never_exceed_one_centimetre():
    u = np.array([0.006, 0.008])
    c = candidate_actions(u, directions=16, lengths=4, max_step=0.01)
    assert c.shape == (66, 2)
    np.testing.assert_array_equal(c[0], u)
    np.testing.assert_array_equal(c[1], [0, 0])
    assert np.all(np.linalg.norm(c, axis=1) <= 0.01 + 1e-12)
    np.testing.assert_allclose(c[5], u)  # the grid's first heading runs along u_nom, full length


def test_choose_takes_the_safe_candidate_nearest_the_nominal_else_the_safest():
    candidates = np.array([[0.01, 0], [0, 0], [0.005, 0.005], [0, 0.01]])
    assert choose(candidates, np.array([-1.0, 0.2, 0.1, 0.5]), candidates[0]) == (2, False)
    assert choose(candidates, np.array([-1.0, -0.2, -0.3, -0.5]), candidates[0]) == (1, True)


def test_keeps_the_nominal_action_when_it_is_safe():
    barrier = DiscBarrier()
    f = SafetyFilter(barrier)
    u, info = f.step([0, 0], [UPRIGHT(0.25, 0)], [0.01, 0])
    np.testing.assert_array_equal(u, [0.01, 0])
    # the first call scores u and the candidates nearest it (`BATCHES`): u was kept on that one call
    assert info["nominal_kept"] and info["n_candidates"] == BATCHES[0] and info["b_global"] == pytest.approx(0.24 - 0.1)


def test_replaces_an_unsafe_nominal_with_the_nearest_safe_candidate():
    barrier = DiscBarrier(clearance=0.1)
    f = SafetyFilter(barrier)
    # the object is 10.49 cm ahead: a full step forward ends 9.49 cm from it, inside the clearance
    # (not 10.5 cm: the half step would end on the clearance itself, where float rounding decides)
    u, info = f.step([0, 0], [UPRIGHT(0.1049, 0)], [0.01, 0])
    assert not info["nominal_kept"] and not info["fallback"]
    assert np.linalg.norm([0.1049, 0] - u) >= 0.1 - 1e-9  # safe under the barrier
    c = candidate_actions(np.array([0.01, 0]), 16, 4, 0.01)
    safe = np.linalg.norm(np.array([0.1049, 0]) - c, axis=1) >= 0.1
    nearest = c[safe][np.argmin(np.linalg.norm(c[safe] - [0.01, 0], axis=1))]
    np.testing.assert_allclose(u, nearest)
    # scored nearest u first, a batch a call, until the choice was settled: not the whole grid
    assert info["binding_object"] == 0 and info["n_candidates"] < 66
    assert barrier.encode_calls == 1  # history encoded once, shared by nominal check and candidates
    sizes = [shape[1] for shape in barrier.score_shapes]
    assert sizes[:-1] == list(BATCHES[: len(sizes) - 1]) and sizes[-1] <= (BATCHES + (66,))[len(sizes) - 1]
    assert sum(shape[1] for shape in barrier.score_shapes) == info["n_candidates"]


def test_falls_back_to_the_safest_candidate_when_none_is_safe_under_the_papers_rule():
    barrier = DiscBarrier(clearance=0.5)
    f = SafetyFilter(barrier, fallback="safest")
    u, info = f.step([0, 0], [UPRIGHT(0.05, 0)], [0.01, 0])
    assert info["fallback"] and not info["nominal_kept"]
    assert u[0] < 0 and np.isclose(np.linalg.norm(u), 0.01)  # straight away from the object


def test_by_default_a_fallback_never_retreats_from_the_nominals_intent():
    # the same scene: the safest move overall runs away; the default rule stops instead
    f = SafetyFilter(DiscBarrier(clearance=0.5))
    u_nom = np.array([0.01, 0.0])
    u, info = f.step([0, 0], [UPRIGHT(0.05, 0)], u_nom)
    assert info["fallback"]
    assert np.linalg.norm(u - u_nom) <= np.linalg.norm(u_nom) + 1e-12  # no farther from r + u_nom than standing still
    assert np.allclose(u, 0.0)  # every allowed move nears the object; the zero move is the safest of them


def test_evaluates_only_near_or_moving_objects_and_ignores_jitter():
    f = SafetyFilter(DiscBarrier(clearance=0.01), FilterConfig(radius=0.3, motion_tolerance=0.002))
    # near; beyond the radius but within reach (a 5 cm object's centre within 0.33 m, `runtime.reach`); beyond reach
    objects = np.array([UPRIGHT(0.1, 0), UPRIGHT(0.31, 0), UPRIGHT(2.0, 0)])
    _, info = f.step([0, 0], objects, [0.01, 0])
    assert info["n_objects_evaluated"] == 1
    objects[1, 0] += 0.0005  # physics jitter, below the tolerance
    _, info = f.step([0, 0], objects, [0.01, 0])
    assert info["n_objects_evaluated"] == 1
    objects[1, 0] += 0.01  # an object beyond the radius that moved
    _, info = f.step([0, 0], objects, [0.01, 0])
    assert info["n_objects_evaluated"] == 2
    objects[2, 0] += 0.01  # one beyond reach that moved: not asked about
    _, info = f.step([0, 0], objects, [0.01, 0])
    assert info["n_objects_evaluated"] == 2 and info["n_out_of_reach"] == 1
    f.reset()
    _, info = f.step([0, 0], objects, [0.01, 0])
    assert info["n_objects_evaluated"] == 1 and info["history_reset"]


def test_positions_are_taken_relative_to_the_oldest_state_of_the_window():
    barrier = DiscBarrier(clearance=0.1, history=3)
    f = SafetyFilter(barrier)
    for x in (1.0, 0.95):
        f.step([0.0, 0], [UPRIGHT(x, 0)], [0, 0])
    _, info = f.step([0.8, 0], [UPRIGHT(0.9, 0)], [0.01, 0])
    # frame-invariant answer: the robot's next position (0.81) is 0.09 from the object's newest (0.9)
    assert info["b_nominal"] == pytest.approx(0.09 - 0.1, abs=1e-6)


@pytest.mark.parametrize(
    "robot, objects, u_nom, reason",
    [
        ([np.nan, 0], [UPRIGHT(0.5, 0)], [0.01, 0], "robot position"),
        ([0, 0], [[0.5, np.inf, 0.1, 0]], [0.01, 0], "object state"),
        ([0, 0], [UPRIGHT(0.5, 0)], [np.nan, 0], "nominal action"),
    ],
)
def test_untrusted_inputs_give_the_zero_action_and_say_why(robot, objects, u_nom, reason):
    u, info = SafetyFilter(DiscBarrier()).step(robot, objects, u_nom)
    np.testing.assert_array_equal(u, [0, 0])
    assert reason in info["untrusted"]


def test_a_barrier_returning_nan_gives_the_zero_action():
    u, info = SafetyFilter(DiscBarrier(nan=True)).step([0, 0], [UPRIGHT(0.05, 0)], [0.01, 0])
    np.testing.assert_array_equal(u, [0, 0])
    assert "non-finite" in info["untrusted"]


def test_an_empty_scene_and_objects_that_appear_or_vanish():
    f = SafetyFilter(DiscBarrier())
    u, info = f.step([0, 0], np.zeros((0, 4)), [0.02, 0])
    np.testing.assert_allclose(u, [0.01, 0])  # clipped nominal, nothing to check
    assert info["nominal_kept"] and info["n_objects_evaluated"] == 0
    f.step([0, 0], [UPRIGHT(0.5, 0)], [0.01, 0])
    _, info = f.step([0, 0], [UPRIGHT(0.5, 0), UPRIGHT(0.05, 0.05)], [0.01, 0])
    assert info["history_reset"] and info["n_objects_evaluated"] == 1


finite_or_not = st.floats(allow_nan=True, allow_infinity=True, width=64)


@settings(max_examples=200, deadline=None)
@given(
    robot=arrays(np.float64, 2, elements=finite_or_not),
    objects=st.integers(0, 6).flatmap(lambda n: arrays(np.float64, (n, 4), elements=finite_or_not)),
    u_nom=arrays(np.float64, 2, elements=finite_or_not),
)
def test_any_input_gives_a_finite_action_no_longer_than_one_centimetre(robot, objects, u_nom):
    f = SafetyFilter(DiscBarrier())
    for _ in range(2):
        u, info = f.step(robot, objects, u_nom)
        assert u.shape == (2,) and np.all(np.isfinite(u))
        assert np.linalg.norm(u) <= 0.01 + 1e-9
        assert {"b_global", "nominal_kept", "fallback", "binding_object", "n_objects_evaluated", "n_candidates"} <= set(info)
        seen = objects[~np.all(np.isnan(objects), axis=1)]  # a row of all NaN is an object not seen, not corrupt
        trusted = all(np.all(np.isfinite(v)) and np.all(np.abs(v) <= 1e4) for v in (robot, u_nom, seen))
        if not trusted:
            assert info["untrusted"] and not np.any(u)


def test_settings_come_from_the_card_unless_overridden():
    class WithRecord(DiscBarrier):
        class record:
            filter_defaults = {"radius": 0.7, "motion_tolerance": 0.004, "candidates": 32}

    f = SafetyFilter(WithRecord(), candidates=16)
    assert (f.config.radius, f.config.motion_tolerance, f.config.candidates) == (0.7, 0.004, 16)
    with pytest.raises(ValueError, match="FilterConfig.candidates=30"):
        FilterConfig(candidates=30)


def test_a_margin_refuses_moves_the_barrier_calls_safe_by_a_hair():
    # a full step forward ends 10.5 cm from the object: B = +0.005, safe at margin 0, not at 0.01
    objects, u_nom = [UPRIGHT(0.115, 0)], [0.01, 0]
    u, info = SafetyFilter(DiscBarrier(clearance=0.1)).step([0, 0], objects, u_nom)
    assert info["nominal_kept"] and info["b_global"] == pytest.approx(0.005)
    u, info = SafetyFilter(DiscBarrier(clearance=0.1), margin=0.01).step([0, 0], objects, u_nom)
    assert not info["nominal_kept"] and not info["fallback"]
    assert np.linalg.norm(np.array([0.115, 0]) - u) >= 0.11 - 1e-9  # the chosen move clears the margin
    assert choose(np.array([[0.01, 0], [0, 0]]), np.array([0.004, 0.02]), np.array([0.01, 0]), margin=0.01) == (1, False)


def test_a_negative_margin_is_refused_by_name():
    with pytest.raises(ValueError, match="FilterConfig.margin=-0.1"):
        FilterConfig(margin=-0.1)


@settings(max_examples=60, deadline=None)
@given(
    objects=arrays(np.float64, (6, 2), elements=st.floats(-0.2, 0.2)),
    heading=st.floats(-np.pi, np.pi),
    length=st.floats(0.001, 0.01),
    clearance=st.sampled_from([0.05, 0.08, 0.12]),
    ties=st.sampled_from(["grid", "barrier"]),
    fallback=st.sampled_from(["safest", "no-retreat"]),
    margin=st.sampled_from([0.0, 0.01]),
)
def test_scoring_nearest_first_chooses_what_scoring_every_candidate_chooses(objects, heading, length, clearance, ties, fallback, margin):
    """The filter scores moves nearest u first and stops once the choice is settled; the choice is
    the one `choose` makes with every candidate's B (`global_b`), tie rules and fallbacks alike."""
    barrier = DiscBarrier(clearance=clearance)
    f = SafetyFilter(barrier, ties=ties, fallback=fallback, margin=margin, radius=1.0)
    u_nom = length * np.array([np.cos(heading), np.sin(heading)])
    candidates = candidate_actions(u_nom, 16, 4, 0.01)
    for _ in range(2):  # the second step follows the first's outcome (after a fallback the calls are planned otherwise)
        u, info = f.step([0, 0], [UPRIGHT(x, y) for x, y in objects], u_nom)
        b = f.global_b([0, 0], candidates)
        if b[0] >= margin:
            assert info["nominal_kept"]
            np.testing.assert_array_equal(u, u_nom)
            continue
        best, fell_back = choose(candidates, b, u_nom, margin, ties, fallback)
        assert not info["nominal_kept"] and info["fallback"] == fell_back
        np.testing.assert_array_equal(u, candidates[best])
        assert info["b_global"] == pytest.approx(b[best], abs=1e-12)
        assert info["n_candidates"] == 66 or not fell_back  # a fallback is chosen among the whole grid
