"""The canonical object frame: B and the filter's decision do not depend on heading or mirror.

Inputs are recorded ones (windows of the shipped mixed-6-sample dataset, real MuJoCo episodes),
turned about the vertical and mirrored as a whole."""

import math

import numpy as np
import pytest
import torch

from dcbf_zoo.barriers.configuration_dcbf import BarrierConfig
from dcbf_zoo.barriers.features import GEOMETRY
from dcbf_zoo.barriers.frames import canonical_planar
from dcbf_zoo.barriers.modeling_dcbf import DenseContactBarrier
from dcbf_zoo.data import TransitionConfig, build_transitions, open_dataset
from dcbf_zoo.runtime.candidates import choose
from dcbf_zoo.runtime.filter import SafetyFilter
from dcbf_zoo.training.augment import turned

TURNS = [(0.7, False), (math.pi / 2, False), (math.pi, False), (4.0, False), (0.0, True), (2.2, True)]


@pytest.fixture(scope="module")
def recorded():
    version = open_dataset("datasets/mixed-6-sample")
    transitions = build_transitions(version, TransitionConfig(history=10))
    which = np.random.default_rng(0).choice(len(transitions), 2048, replace=False)
    return transitions.windows(which)


@pytest.fixture(scope="module")
def barrier():
    torch.manual_seed(3)
    b = DenseContactBarrier(BarrierConfig(object_features=GEOMETRY, frame="canonical"))
    with torch.no_grad():  # statistics of the order of the data's, so every input matters
        b.object_mean.copy_(torch.tensor([0.0, 0.05, 0.02, -0.01, 0.02, 0.04, 0.2, 0.5]))
        b.object_std.copy_(torch.tensor([0.01, 0.01, 0.01, 0.01, 0.05, 0.01, 0.05, 0.1]))
        b.robot_mean.copy_(torch.tensor([0.1, 0.05, 0.0]))
        b.robot_std.copy_(torch.tensor([0.1, 0.05, 0.05]))
    return b.eval()


def values(barrier, w):
    t = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in w.items()}
    with torch.no_grad():
        return barrier(t["robot"], t["history"], t["geometry"], t["reference"]).numpy().astype(np.float64)


@pytest.mark.parametrize("angle,mirror", TURNS)
def test_b_of_recorded_inputs_is_unchanged_when_turned_or_mirrored(barrier, recorded, angle, mirror):
    n = len(recorded["robot"])
    moved = turned(recorded, np.full(n, angle), np.full(n, mirror))
    before, after = values(barrier, recorded), values(barrier, moved)
    assert np.ptp(before) > 0.01  # the inputs tell the samples apart: the check is not of a constant
    assert np.max(np.abs(after - before)) <= 1e-5


@pytest.mark.parametrize("angle,mirror", TURNS)
def test_the_recommended_barrier_gives_recorded_inputs_the_same_b_turned_or_mirrored(recorded, angle, mirror):
    from dcbf_zoo import load_barrier

    barrier = load_barrier("recommended")
    n = len(recorded["robot"])
    moved = turned(recorded, np.full(n, angle), np.full(n, mirror))
    assert np.max(np.abs(values(barrier, moved) - values(barrier, recorded))) <= 1e-5


def test_the_paper_frame_is_not_invariant_which_is_why_the_canonical_one_exists(recorded):
    torch.manual_seed(3)
    paper = DenseContactBarrier(BarrierConfig(object_features=GEOMETRY)).eval()
    n = len(recorded["robot"])
    moved = turned(recorded, np.full(n, math.pi / 2), np.zeros(n, bool))
    t0 = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in recorded.items()}
    t1 = {k: torch.from_numpy(np.ascontiguousarray(v)) for k, v in moved.items()}
    with torch.no_grad():
        change = paper(t1["robot"], t1["history"], t1["geometry"]) - paper(t0["robot"], t0["history"], t0["geometry"])
    assert change.abs().max() > 1e-3


def test_the_frame_points_at_the_robot_and_its_sign_is_soft():
    history = torch.zeros(2, 10, 4)
    history[1, :, 1] = torch.linspace(0, 0.02, 10)  # an object pushed 2 cm across the reference direction
    planar, frame = canonical_planar(history[..., :2], torch.tensor([[0.0, -0.3], [0.3, 0.0]]))
    along = torch.matmul(torch.tensor([[0.0, -0.3]]), frame[0])
    assert torch.allclose(along, torch.tensor([[0.3, 0.0, 0.0]]))  # the robot lies along the reference direction
    assert torch.all(frame[0, :, 2] == 0)  # at rest: no mirror to fix, only magnitudes across
    sign = frame[1, 1, 2] / frame[1, 1, 1]  # across * sign over across
    assert 0.8 < sign < 1.0  # moved to one side by 1 cm on average: nearly the hard sign
    assert torch.allclose(planar[1, -1], torch.tensor([0.0, 0.02, 0.02 * sign]))


def test_a_canonical_barrier_needs_the_robot_now_and_says_so(barrier, recorded):
    t = {k: torch.from_numpy(np.ascontiguousarray(v[:4])) for k, v in recorded.items()}
    with pytest.raises(ValueError, match="reference"):
        barrier(t["robot"], t["history"], t["geometry"])


def test_the_frame_is_named_in_the_config_and_left_out_at_its_default():
    assert "frame" not in BarrierConfig().to_dict()
    assert BarrierConfig.from_dict(BarrierConfig(frame="canonical").to_dict()).frame == "canonical"
    with pytest.raises(ValueError, match="frame"):
        BarrierConfig(frame="polar")


def turn_points(points: np.ndarray, angle: float, mirror: bool) -> np.ndarray:
    flip = np.array([1.0, -1.0 if mirror else 1.0])
    c, s = math.cos(angle), math.sin(angle)
    return (points * flip) @ np.array([[c, s], [-s, c]])


def turn_objects(objects: np.ndarray, angle: float, mirror: bool) -> np.ndarray:
    out = objects.copy()
    out[:, :2] = turn_points(objects[:, :2], angle, mirror)
    return out


def recorded_steps(n_steps: int = 12):
    """A real episode's object states and robot positions (mixed-6-sample's first episode with contact)."""
    part = open_dataset("datasets/mixed-6-sample").parts[0]
    objects, robot = part.read("steps/objects"), part.read("steps/robot")
    sizes = np.stack([part.read("episodes/radius"), part.read("episodes/height")], -1)[0]
    push = float(part.read("steps/push_height")[0])
    first = int(np.argmax(objects[: part.ends[0], :, 3].max(axis=1) > math.radians(2)))
    start = max(0, first - n_steps)
    return objects[start : start + n_steps], robot[start : start + n_steps + 1], sizes, push


@pytest.fixture(scope="module")
def margin(barrier):
    """A margin between the episode's nominal values, so that some steps keep the nominal and some
    score the candidates (with some safe: not every scored step falls back)."""
    objects, robot, sizes, push = recorded_steps()
    probe = SafetyFilter(barrier, margin=10.0)
    b = [probe.step(robot[k], objects[k], robot[k + 1] - robot[k] + np.array([0.004, 0.001]), sizes=sizes, push_height=push)[1]["b_nominal"] for k in range(len(objects))]
    return float(np.median(b))


@pytest.mark.parametrize("angle,mirror", TURNS)
def test_the_filters_decision_on_a_turned_or_mirrored_scene_is_the_turned_decision(barrier, margin, angle, mirror):
    objects, robot, sizes, push = recorded_steps()
    plain = SafetyFilter(barrier, margin=margin)
    turned_filter = SafetyFilter(barrier, margin=margin)
    scored = 0
    for k in range(len(objects)):
        u_nom = robot[k + 1] - robot[k] + np.array([0.004, 0.001])
        u0, i0 = plain.step(robot[k], objects[k], u_nom, sizes=sizes, push_height=push)
        u1, i1 = turned_filter.step(
            turn_points(robot[k][None], angle, mirror)[0], turn_objects(objects[k], angle, mirror),
            turn_points(u_nom[None], angle, mirror)[0], sizes=sizes, push_height=push,
        )
        assert (i0["nominal_kept"], i0["fallback"]) == (i1["nominal_kept"], i1["fallback"])
        assert np.allclose(turn_points(u0[None], angle, mirror)[0], u1, atol=1e-9)
        assert abs(i0["b_global"] - i1["b_global"]) <= 1e-5
        scored += i0["n_candidates"] > 1
    assert scored > 0


def test_two_safe_candidates_equally_near_the_nominal_are_told_apart_by_b():
    candidates = np.array([[0.01, 0.0], [0.0, 0.0], [0.0, 0.01], [0.0, -0.01]])
    u_nom = np.array([0.01, 0.0])
    b = np.array([-1.0, -1.0, 0.3, 0.5])  # the nominal and the zero move refused; the two sideways moves equally near it
    assert choose(candidates, b, u_nom, ties="grid") == (2, False)  # the first in the grid
    assert choose(candidates, b, u_nom, ties="barrier") == (3, False)  # the safer, whatever the grid's order
    assert choose(candidates[[0, 1, 3, 2]], b[[0, 1, 3, 2]], u_nom, ties="barrier") == (2, False)
