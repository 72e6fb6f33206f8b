"""The filter on what a camera reports: missing objects, objects not yet seen, noise (issue 24)."""

import math
import warnings

import numpy as np
import pytest
from toy_barriers import DiscBarrier

import dcbf_zoo
from dcbf_zoo.control import DoNothing
from dcbf_zoo.rollout import run_episode
from dcbf_zoo.runtime import FilteredController, Perception, PerceptionConfig, SafetyFilter
from dcbf_zoo.runtime.envelope import Envelope, EnvelopeError, EnvelopeWarning, describe
from dcbf_zoo.runtime.wrappers import filter_step
from dcbf_zoo.sim import ClutterWorld, SceneConfig, SceneSpec

P = 0.04  # the control period of a barrier without a card
GONE = [np.nan] * 4
UPRIGHT = lambda x, y: [x, y, 0.1, 0.0]  # noqa: E731


def test_a_missing_object_is_carried_forward_then_the_robot_may_not_approach_it():
    f = SafetyFilter(DiscBarrier(clearance=0.1), hold_missing=0.1)  # 2.5 steps
    ahead = [UPRIGHT(0.15, 0.0)]
    _, info = f.step([0, 0], ahead, [0.01, 0], time=0.0)
    assert info["nominal_kept"] and info["b_nominal"] == pytest.approx(0.04)
    for k in (1, 2):  # missing, within the hold: judged at its last state, as if seen
        u, info = f.step([0, 0], [GONE], [0.01, 0], time=k * P)
        assert (info["n_missing"], info["n_unknown"], info["n_objects_evaluated"]) == (1, 0, 1)
        assert info["nominal_kept"] and info["b_nominal"] == pytest.approx(0.04) and not info["history_reset"]
    u, info = f.step([0, 0], [GONE], [0.01, 0], time=3 * P)  # 0.12 s > 0.1 s: unknown
    assert (info["n_missing"], info["n_unknown"]) == (1, 1) and info["untrusted"] is None
    np.testing.assert_array_equal(u, [0, 0])  # straight at where it was: stop, and that is no fallback
    assert not info["fallback"] and info["binding_object"] == 0
    u, info = f.step([0, 0], [GONE], [0.007, 0.007], time=4 * P)  # at a slant: the nearest move that does not approach
    assert np.any(u) and np.hypot(0.15 - u[0], -u[1]) >= 0.15 - 1e-12 and not info["fallback"]
    u, info = f.step([0, 0], [GONE], [-0.01, 0], time=5 * P)  # away from it is free
    np.testing.assert_array_equal(u, [-0.01, 0])
    u, info = f.step([0, 0], ahead, [0.01, 0], time=6 * P)  # seen again: judged by the barrier again
    assert info["nominal_kept"] and (info["n_missing"], info["n_unknown"]) == (0, 0)


def test_an_unknown_object_beyond_the_radius_holds_nothing_back():
    f = SafetyFilter(DiscBarrier(clearance=0.1), hold_missing=0.0)
    f.step([0, 0], [UPRIGHT(0.5, 0.0)], [0.01, 0], time=0.0)
    u, info = f.step([0, 0], [GONE], [0.01, 0], time=P)
    assert info["n_unknown"] == 1 and info["nominal_kept"] and info["n_objects_evaluated"] == 0
    np.testing.assert_array_equal(u, [0.01, 0])


def test_histories_go_on_when_an_object_goes_missing():
    f = SafetyFilter(DiscBarrier(clearance=0.01, history=4))
    still, pushed = UPRIGHT(0.1, 0.3), UPRIGHT(0.31, 0.0)  # beyond the 0.3 m radius, within reach (`runtime.reach`)
    f.step([0, 0], [still, pushed], [0.01, 0], time=0.0)
    _, info = f.step([0, 0], [still, UPRIGHT(0.32, 0.0)], [0.01, 0], time=P)
    assert info["n_objects_evaluated"] == 1  # the object beyond the radius that moved
    _, info = f.step([0, 0], [GONE, UPRIGHT(0.32, 0.0)], [0.01, 0], time=2 * P)
    # had the history started over, the moved object's window would hold its new state alone
    assert not info["history_reset"] and info["n_objects_evaluated"] == 1 and info["n_missing"] == 1
    _, info = f.step([0, 0], [still, UPRIGHT(0.32, 0.0)], [0.01, 0], time=3 * P)
    assert not info["history_reset"] and info["n_objects_evaluated"] == 1


def test_an_object_not_yet_seen_does_not_exist_and_appears_as_if_it_had_stood_there():
    f = SafetyFilter(DiscBarrier(clearance=0.1))
    u, info = f.step([0, 0], [GONE, UPRIGHT(2.0, 0.0)], [0.01, 0], time=0.0)
    assert info["nominal_kept"] and info["n_objects_evaluated"] == 0 and (info["n_unseen"], info["n_missing"]) == (1, 0)
    _, info = f.step([0, 0], [UPRIGHT(1.0, 0.0), UPRIGHT(2.0, 0.0)], [0.01, 0], time=P)
    assert info["n_objects_evaluated"] == 0 and info["n_unseen"] == 0  # far, and not "moved" from nowhere
    _, info = f.step([0, 0], [UPRIGHT(0.12, 0.0), UPRIGHT(2.0, 0.0)], [0.01, 0], time=2 * P)
    assert info["n_objects_evaluated"] == 1 and info["b_nominal"] == pytest.approx(0.01, abs=1e-6)


@pytest.mark.parametrize("row", [[0.5, np.nan, 0.1, 0.0], [np.nan, np.nan, np.nan, np.inf], [0.5, 0.0, np.inf, 0.0]])
def test_a_row_only_partly_nan_or_infinite_is_still_untrusted(row):
    u, info = SafetyFilter(DiscBarrier()).step([0, 0], [UPRIGHT(1.0, 0.0), row], [0.01, 0])
    np.testing.assert_array_equal(u, [0, 0])
    assert "object state" in info["untrusted"] and "all NaN" in info["untrusted"]


def resting_scene() -> tuple[ClutterWorld, np.ndarray]:
    """12 bottles standing in a grid, the robot 0.6 m from the nearest, heading along +x past them."""
    config = SceneConfig(n_objects=12)
    grid = np.array([(x, y) for x in (0.0, 0.2, 0.4, 0.6) for y in (0.3, 0.5, 0.7)])
    world = ClutterWorld(SceneSpec.uniform(grid, config, friction=0.6), config)
    world.reset(np.array([-0.2, -0.3]))
    return world, np.array([2.0, -0.3])


def test_on_a_resting_scene_2mm_of_noise_is_not_motion_and_free_space_stays_free():
    world, goal = resting_scene()
    safety = SafetyFilter(dcbf_zoo.load_barrier("bottles4-hold10-refined-s0.01"))
    perception = Perception(noise_pos=0.002, noise_tilt_deg=0.5, seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvelopeWarning)  # the card states exact states: the noise is outside it
        for _ in range(25):
            seen = perception.observe(world.observation(goal))
            u, info = filter_step(safety, seen, np.array([0.01, 0.0]))
            # judged against the 2 mm tolerance, as before issue 24, all 12 were evaluated from the third step on
            assert info["n_objects_evaluated"] == 0 and info["nominal_kept"], info
            np.testing.assert_array_equal(u, [0.01, 0.0])
            world.step(u)
    assert info["noise_pos_estimate"] == pytest.approx(0.002, rel=0.25)
    assert info["noise_tilt_estimate_deg"] == pytest.approx(0.5, rel=0.35)


def resting_objects(perception: Perception, steps: int):
    """Six bottles at rest, far from a robot at the origin, as `perception` reports them."""
    exact = {"robot": np.zeros(2), "objects": np.array([UPRIGHT(1.0 + 0.2 * i, 1.0) for i in range(6)])}
    for _ in range(steps):
        yield perception.observe(exact)["objects"]


def with_envelope(**envelope) -> DiscBarrier:
    class Carded(DiscBarrier):
        class record:
            filter_defaults: dict = {}

    Carded.record.envelope = envelope
    return Carded()


def count_noise_warnings(safety: SafetyFilter, perception: Perception, steps: int = 15) -> tuple[int, list]:
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        infos = [safety.step([0, 0], objects, [0.01, 0])[1] for objects in resting_objects(perception, steps)]
    return sum("noise measured" in str(w.message) for w in caught if issubclass(w.category, EnvelopeWarning)), infos


def test_noise_beyond_the_cards_envelope_is_warned_once_per_episode_and_not_below():
    perception = Perception(noise_pos=0.002, noise_tilt_deg=0.5, seed=1)
    exact_card = SafetyFilter(with_envelope())
    warned, infos = count_noise_warnings(exact_card, perception)
    assert warned == 1 and "trained on exact states" in infos[-1]["envelope"][0]
    exact_card.reset()
    assert count_noise_warnings(exact_card, perception)[0] == 1  # a new episode warns again, once
    noisy_card = SafetyFilter(with_envelope(noise_pos=0.005, noise_tilt_deg=2.0, delay_steps=1))
    warned, infos = count_noise_warnings(noisy_card, perception)
    assert warned == 0 and infos[-1]["envelope"] == [] and infos[-1]["noise_pos_estimate"] > 0.001
    tilted_more = Perception(noise_pos=0.002, noise_tilt_deg=4.0, seed=1)
    warned, infos = count_noise_warnings(SafetyFilter(with_envelope(noise_pos=0.005, noise_tilt_deg=2.0)), tilted_more)
    assert warned == 1 and "tilt noise" in infos[-1]["envelope"][0] and "position" not in infos[-1]["envelope"][0]


def test_strict_raises_on_noise_beyond_the_envelope():
    safety = SafetyFilter(with_envelope(), strict=True)
    with pytest.raises(EnvelopeError, match="position noise measured at"):
        for objects in resting_objects(Perception(noise_pos=0.003, seed=2), 10):
            safety.step([0, 0], objects, [0.01, 0])


@pytest.mark.filterwarnings("ignore::dcbf_zoo.runtime.envelope.EnvelopeWarning")
def test_the_barrier_reads_a_noisy_object_at_rest_along_a_fitted_line():
    near = UPRIGHT(0.15, 0.0)  # B of the nominal: 0.14 - 0.1 = 0.04 on exact states
    exact = np.array([near] + [UPRIGHT(1.0 + 0.2 * i, 1.0) for i in range(5)])
    spread = {}
    for smooth in (True, False):
        safety, perception = SafetyFilter(DiscBarrier(clearance=0.1, history=10), smooth_resting=smooth), Perception(noise_pos=0.004, seed=3)
        b = [safety.step([0, 0], perception.observe({"objects": exact})["objects"], [0.01, 0])[1]["b_nominal"] for _ in range(90)]
        spread[smooth] = np.std(b[10:])
        assert np.mean(b[10:]) == pytest.approx(0.04, abs=0.002)
    # this toy barrier reads the newest state alone: a line fitted to 10 states has it at 0.59 of the noise
    assert spread[True] < 0.75 * spread[False]


class Recorded(FilteredController):
    """Do Nothing behind the filter, keeping each step's action and info."""

    def act(self, observation):
        u = super().act(observation)
        self.steps.append((u, self.last_info))
        return u


def test_on_exact_states_the_filter_measures_no_noise_and_decides_as_without_a_camera():
    barrier = dcbf_zoo.load_barrier("bottles4-hold10-refined-s0.01")
    runs = []
    for camera in (None, Perception(PerceptionConfig(), seed=0)):
        controller = Recorded(DoNothing(), SafetyFilter(barrier), perception=camera)
        controller.steps = []
        run_episode(SceneConfig(n_objects=10), seed=10000, controller=controller, record_states=False)
        runs.append(controller.steps)
    np.testing.assert_array_equal([u for u, _ in runs[0]], [u for u, _ in runs[1]])
    infos = [info for _, info in runs[0]]
    assert not all(i["nominal_kept"] for i in infos)  # the episode exercises the rejection path
    assert max(i["noise_pos_estimate"] for i in infos) < 1e-6 and max(i["noise_tilt_estimate_deg"] for i in infos) < 1e-3


def test_the_envelope_states_its_perception_only_where_not_exact():
    assert "noise_pos" not in Envelope().to_dict() and Envelope.from_dict(Envelope().to_dict()) == Envelope()
    stated = Envelope.from_dict({"noise_pos": 0.005, "noise_tilt_deg": 1.5, "delay_steps": 1})
    assert stated.to_dict()["noise_pos"] == 0.005 and Envelope.from_dict(stated.to_dict()) == stated
    assert any("5 mm" in line and "1 step(s) late" in line for line in describe(stated))
    assert not any("noise" in line for line in describe(Envelope()))
    assert math.isclose(Envelope.from_dict({"noise_tilt_deg": 2}).noise_tilt_deg, 2.0)


def test_explain_names_the_filters_own_reasons_under_noise_and_for_unknown_objects():
    f = SafetyFilter(DiscBarrier(clearance=0.1), hold_missing=0.05)
    f.step([0, 0], [UPRIGHT(0.15, 0.0), UPRIGHT(0.2, 0.1)], [0.01, 0], time=0.0)
    for k in (1, 2, 3):
        _, info = f.step([0, 0], [GONE, UPRIGHT(0.2, 0.1)], [0.01, 0], time=k * P, explain=True)
    assert info["n_unknown"] == 1
    assert dict(zip(info["evaluated"].tolist(), info["evaluated_why"])) == {1: "near", 0: "unknown"}
    rng = np.random.default_rng(0)
    resting = np.array([UPRIGHT(x, y) for x in (0.5, 0.8, 1.1) for y in (-0.3, 0.0, 0.3)] + [UPRIGHT(0.1, 0.0)])
    g = SafetyFilter(DiscBarrier(clearance=0.05))
    for k in range(15):  # 3 mm of noise on objects at rest: measured, and not taken for motion
        seen = resting.copy()
        seen[:, :3] += rng.normal(0, 0.003, (len(seen), 3))
        _, info = g.step([0, 0], seen, [0.01, 0], time=k * P, explain=True)
    assert info["noise_pos_estimate"] > 0.001
    assert set(info["evaluated_why"]) <= {"near", "near+moving", "moving"} and "near" in info["evaluated_why"][0]


@pytest.mark.parametrize("period", [0.04, 0.001])
def test_the_noise_is_measured_a_barrier_period_apart_whatever_the_loop_and_camera_rates(period):
    """A 1 kHz loop fed by a 30 Hz camera holds each frame for 33 steps: measured on every call, the
    repeats read as a still, noiseless scene; measured on observations one barrier period (40 ms)
    apart, it reads the camera's 3 mm, as the 40 ms loop does."""
    rng = np.random.default_rng(0)
    rest = np.array([UPRIGHT(1.0 + 0.2 * (k % 5), 0.2 * (k // 5)) for k in range(20)])  # far from the robot
    f = SafetyFilter(DiscBarrier(clearance=0.1), control_period=period)
    frame, shown_at = rest, -1.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvelopeWarning)  # the noise is above the (card-less) barrier's
        for k in range(int(1.2 / period)):
            now = k * period
            if now - shown_at >= 1 / 30 - 1e-9:  # a new camera frame
                frame, shown_at = rest + np.c_[rng.normal(0, 0.003, (20, 3)), np.zeros(20)], now
            _, info = f.step([0.0, 0.0], frame, [0.01, 0.0], time=now)
    assert info["noise_pos_estimate"] == pytest.approx(0.003, rel=0.35)


def test_on_a_long_counter_the_noise_is_measured_on_every_kth_object():
    """400 objects at rest under 2 mm of noise: the meter samples at most NOISE_OBJECTS of them
    (its partition would otherwise be the step's largest cost after the barrier), and still reads
    2 mm, and still does not read the jitter as motion."""
    from dcbf_zoo.runtime.observed import NOISE_OBJECTS, noise_rows

    assert noise_rows(NOISE_OBJECTS) == slice(None) and len(range(400)[noise_rows(400)]) == 100 and len(range(401)[noise_rows(401)]) == 81
    rng = np.random.default_rng(3)
    exact = np.column_stack([rng.uniform(-2.4, 2.4, 400), rng.uniform(-1.6, 1.6, 400), np.full(400, 0.1), np.zeros(400)])
    exact[np.hypot(exact[:, 0], exact[:, 1]) < 0.5, :2] += 1.0  # none near the robot
    safety = SafetyFilter(DiscBarrier(clearance=0.01))
    for k in range(15):
        seen = exact + np.column_stack([rng.normal(0, 0.002, (400, 3)), np.zeros(400)])
        u, info = safety.step([0, 0], seen, [0.01, 0], time=k * P)
    assert safety.observed.noise.level.objects <= NOISE_OBJECTS
    assert info["noise_pos_estimate"] == pytest.approx(0.002, rel=0.25)
    assert info["n_objects_evaluated"] == 0 and info["nominal_kept"]
