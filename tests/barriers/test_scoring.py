"""`barriers.scoring.StepScorer` and the filter's nearest-first scoring: what they save changes no
decision. Still objects' kept encodings move B by float error only, and scoring nearest first
chooses what scoring every candidate chooses, on a recorded episode of the recommended barrier."""

import numpy as np
import pytest
import torch

import dcbf_zoo
from dcbf_zoo.barriers.scoring import KEEP_FROM, StepScorer
from dcbf_zoo.control import DoNothing
from dcbf_zoo.runtime import SafetyFilter, candidate_actions, choose
from dcbf_zoo.sim import ClutterWorld, SceneConfig, make_episode

KEPT_TOLERANCE = 1e-5
"""Largest |ΔB| a kept encoding may cost, on this episode (measured: 6.9e-7, float32 error)."""


@pytest.fixture(scope="module")
def episode():
    """A 40-bottle episode of Do Nothing behind the recommended barrier's filter: per step the robot,
    the objects, the nominal move, the sizes and the push height."""
    torch.set_num_threads(1)
    barrier = dcbf_zoo.load_barrier("recommended")
    config = SceneConfig(n_objects=40)
    spec, task = make_episode(config, 5)
    world = ClutterWorld(spec, config)
    world.reset(task.start)
    safety, nominal, steps = SafetyFilter(barrier), DoNothing(), []
    for _ in range(70):
        o = world.observation(task.goal)
        steps.append((o["robot"], o["objects"], nominal.act(o), {"sizes": o["object_sizes"], "push_height": o["push_height"]}))
        world.step(safety.step(*steps[-1][:3], **steps[-1][3])[0])
    return barrier, steps


def test_kept_encodings_of_still_objects_move_b_by_float_error_only(episode):
    barrier, steps = episode
    kept, fresh = (SafetyFilter(barrier, radius=10.0, keep_still=k) for k in (True, False))  # every object: the keeping applies
    largest, encoded = 0.0, []
    for robot, objects, u_nom, extra in steps:
        (u_k, i_k), (u_f, i_f) = kept.step(robot, objects, u_nom, **extra), fresh.step(robot, objects, u_nom, **extra)
        assert i_k["n_objects_evaluated"] == 40 >= KEEP_FROM
        encoded.append(kept._scorer.encoded)
        moves = candidate_actions(np.asarray(u_nom, float), 16, 4, 0.01)
        b_k, b_f = kept.global_b(robot, moves), fresh.global_b(robot, moves)
        largest = max(largest, float(np.max(np.abs(b_k - b_f))))
        if not np.array_equal(u_k, u_f):  # only where two moves' B are equal to float error
            assert abs(fresh.global_b(robot, [u_k])[0] - fresh.global_b(robot, [u_f])[0]) <= KEPT_TOLERANCE
    assert largest <= KEPT_TOLERANCE, largest
    assert np.median(encoded[1:]) < 10  # most objects rest, and were not encoded again


def test_nearest_first_chooses_what_scoring_every_candidate_chooses(episode):
    barrier, steps = episode
    nearest, every = (SafetyFilter(barrier, scoring=s) for s in ("nearest-first", "all"))
    refused, scored = 0, []
    for robot, objects, u_nom, extra in steps:
        (u_n, i_n), (u_a, i_a) = nearest.step(robot, objects, u_nom, **extra), every.step(robot, objects, u_nom, **extra)
        assert (i_n["nominal_kept"], i_n["fallback"]) == (i_a["nominal_kept"], i_a["fallback"])
        np.testing.assert_allclose(u_n, u_a, atol=1e-12)
        assert i_n["b_global"] == pytest.approx(i_a["b_global"], abs=1e-5)
        if not i_n["nominal_kept"]:
            refused += 1
            scored.append(i_n["n_candidates"])
    assert refused >= 5 and np.median(scored) < 66  # the refused steps were settled before the whole grid


def test_a_scorer_refuses_an_unknown_backend():
    with pytest.raises(ValueError, match=r"backend='jax': expected one of \('torch', 'onnxruntime'\)"):
        StepScorer(dcbf_zoo.load_barrier("bottles4-initial"), backend="jax")


def test_scoring_all_is_the_inference_modules_arithmetic_float_for_float(episode):
    """`scoring="all", keep_still=False` scores u alone and then every candidate in one call, as
    `inference.encode_window` and `score_actions` do: the same B to the last bit on torch."""
    from dcbf_zoo.barriers.inference import encode_window, score_actions

    barrier, steps = episode
    safety = SafetyFilter(barrier, scoring="all", keep_still=False)
    compared = 0
    for robot, objects, u_nom, extra in steps:
        u, info = safety.step(robot, objects, u_nom, **extra)
        if info["nominal_kept"] or info["untrusted"]:
            continue
        which = safety._evaluated(np.asarray(robot, float))
        geometry = safety.observed.geometry[which]
        with torch.inference_mode():
            encoding, origin = encode_window(barrier, safety.observed.read(which), 1, geometry, np.asarray(robot, float))
            clipped = np.asarray(u_nom, float) * min(1.0, 0.01 / max(np.linalg.norm(u_nom), 1e-12))
            b = score_actions(barrier, encoding, origin, np.asarray(robot, float), candidate_actions(clipped, 16, 4, 0.01), 1).min(axis=0)
        candidates = candidate_actions(clipped, 16, 4, 0.01)
        best, fell_back = choose(candidates, b, clipped, safety.config.margin, safety.config.ties, safety.config.fallback)
        assert info["b_global"] == b[best] and info["fallback"] == fell_back  # to the bit
        np.testing.assert_array_equal(u, candidates[best])
        assert info["n_candidates"] == 66
        compared += 1
    assert compared >= 5


@pytest.mark.parametrize("backend", ["torch", "onnxruntime"])
def test_a_filter_pickles_and_goes_on_as_it_was(backend):
    """A filter sent to another process (Ray, multiprocessing) mid-episode: pickled without its graphs
    or sessions, made again when unpickled, and its next moves are the original's."""
    import pickle

    if backend == "onnxruntime":
        pytest.importorskip("onnxruntime")
    barrier = dcbf_zoo.load_barrier("recommended")
    safety = SafetyFilter(barrier, radius=10.0, backend=backend)
    rng = np.random.default_rng(4)
    objects = np.column_stack([rng.uniform(-0.3, 0.3, (6, 2)), np.full(6, 0.1), np.zeros(6)])
    sizes, steps = np.tile([0.03, 0.2], (6, 1)), []
    for k in range(14):
        objects = objects + [0.002 * (k % 3 == 0), 0.0, 0.0, 0.0]
        steps.append((np.array([0.05, -0.02]), objects.copy(), np.array([0.01, 0.004])))
    for robot, state, u_nom in steps[:8]:
        safety.step(robot, state, u_nom, sizes=sizes, push_height=0.1)
    copy = pickle.loads(pickle.dumps(safety))
    assert (copy._scorer._graphs is not None) == (backend == "torch") and (copy._scorer._sessions is not None) == (backend == "onnxruntime")
    for robot, state, u_nom in steps[8:]:
        (u, info), (u_copy, info_copy) = (f.step(robot, state, u_nom, sizes=sizes, push_height=0.1) for f in (safety, copy))
        np.testing.assert_array_equal(u, u_copy)
        assert info["b_global"] == info_copy["b_global"] and info["n_objects_evaluated"] == 6
