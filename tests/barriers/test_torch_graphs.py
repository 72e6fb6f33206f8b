"""`barriers.torch_graphs`: the torch backend's frozen step graphs give the eager modules' numbers to
the bit, on inputs of other sizes than they were traced on; a barrier whose trace would not give them
keeps its eager modules; the graphs follow the weights."""

import numpy as np
import pytest
import torch

import dcbf_zoo
from dcbf_zoo.barriers.scoring import StepScorer
from dcbf_zoo.barriers.torch_graphs import step_graphs
from dcbf_zoo.runtime import SafetyFilter


def _inputs(barrier, m: int, c: int, seed: int = 1):
    """Histories (m, T, 4), geometry (m, 3) and the robot now (m, 2) where the barrier reads them, and
    moves (m, c, 2): a little motion, bottles' sizes, the robot 5-30 cm away."""
    rng = np.random.default_rng(seed)
    t = barrier.config.history
    history = np.zeros((m, t, 4), np.float32)
    history[:, :, :2] = np.cumsum(rng.normal(0, 0.002, (m, t, 2)), axis=1)
    history[:, :, 2] = rng.uniform(0.05, 0.12, (m, 1))
    history[:, :, 3] = np.abs(np.cumsum(rng.normal(0, 0.01, (m, t)), axis=1))
    inputs = [history]
    if barrier.config.uses_geometry:
        inputs.append(np.column_stack([rng.uniform(0.02, 0.05, m), rng.uniform(0.1, 0.25, m), np.full(m, 0.05)]).astype(np.float32))
    if barrier.config.frame != "translate":
        inputs.append(rng.uniform(-0.3, 0.3, (m, 2)).astype(np.float32))
    robot = rng.uniform(-0.3, 0.3, (m, c, 2)).astype(np.float32)
    return [torch.from_numpy(a) for a in inputs], torch.from_numpy(robot)


def _eager_encode(barrier, inputs):
    geometry = inputs[1] if barrier.config.uses_geometry else None
    rest = inputs[2:] if barrier.config.uses_geometry else inputs[1:]
    return barrier.encode(inputs[0], geometry, *rest)


@pytest.mark.parametrize("name", ["recommended", "bottles4-initial"])
def test_the_graphs_give_the_eager_numbers_to_the_bit(name):
    """The recommended barrier (geometry, canonical frame) and a paper barrier (neither)."""
    barrier = dcbf_zoo.load_barrier(name)
    graphs = step_graphs(barrier, barrier.config.uses_geometry, barrier.config.frame != "translate")
    assert graphs.reason is None
    for m, c in ((1, 1), (12, 9), (40, 66)):  # not the probe's sizes
        inputs, robot = _inputs(barrier, m, c)
        with torch.inference_mode():
            encoding = _eager_encode(barrier, inputs)
            b = barrier.score(encoding, robot)
            fused_b, fused_encoding = graphs.fused(*inputs, robot)
            assert torch.equal(graphs.encode(*inputs), encoding)
            assert torch.equal(graphs.score(encoding, robot), b)
            assert torch.equal(fused_b, b) and torch.equal(fused_encoding, encoding)


def test_the_scorer_with_graphs_scores_as_without(tmp_path):
    barrier = dcbf_zoo.load_barrier("recommended")
    compiled, eager = StepScorer(barrier), StepScorer(barrier, traced=False)
    rng = np.random.default_rng(3)
    window = np.zeros((barrier.config.history, 6, 4))
    window[:, :, :2] = rng.uniform(-0.2, 0.2, (6, 2)) + np.cumsum(rng.normal(0, 0.002, (barrier.config.history, 6, 2)), axis=0)
    window[:, :, 2] = 0.1
    geometry = np.tile([0.03, 0.2, 0.05], (6, 1))
    for scorer in (compiled, eager):
        scorer.begin(window, geometry, np.array([0.01, -0.02]))
    moves = rng.uniform(-0.01, 0.01, (9, 2))
    first = compiled.score(moves)
    assert compiled._graphs is not None and eager._graphs is None
    np.testing.assert_array_equal(first, eager.score(moves))
    np.testing.assert_array_equal(compiled.score(moves[::-1]), eager.score(moves[::-1]))  # the score graph, after the fused one


def test_a_barrier_the_trace_cannot_reproduce_keeps_its_eager_modules():
    """A barrier whose score draws noise: traced, its numbers are not the eager ones, so the check refuses
    the graphs and the filter runs the modules themselves."""
    barrier = dcbf_zoo.load_barrier("bottles4-initial")

    class Noisy(type(barrier)):
        def score(self, encoding, robot):
            return super().score(encoding, robot) + 1e-3 * torch.rand(robot.shape[:-1])

    noisy = Noisy(barrier.config)
    noisy.load_state_dict(barrier.state_dict())
    noisy.eval()
    graphs = step_graphs(noisy, False, False)
    assert graphs.fused is None and "differ" in graphs.reason
    safety = SafetyFilter(noisy, radius=10.0)
    objects = np.array([[0.1, 0.0, 0.1, 0.0], [0.3, 0.2, 0.1, 0.0]])
    for _ in range(barrier.config.history):
        _, info = safety.step(np.zeros(2), objects, np.array([0.005, 0.0]))
    assert info["untrusted"] is None and info["n_objects_evaluated"] == 2
    assert safety._scorer._graphs is None


def test_the_graphs_follow_the_weights():
    barrier = dcbf_zoo.load_barrier("bottles4-initial")
    first = step_graphs(barrier, False, False)
    assert step_graphs(barrier, False, False) is first  # traced once for every filter on this barrier
    with torch.no_grad():
        barrier.head[-1].bias.add_(0.25)  # what an optimiser's step does to the weights
    second = step_graphs(barrier, False, False)
    assert second is not first
    inputs, robot = _inputs(barrier, 3, 4)
    with torch.inference_mode():
        assert torch.equal(second.fused(*inputs, robot)[0], barrier.score(_eager_encode(barrier, inputs), robot))


def test_a_filter_with_the_graphs_takes_the_moves_it_takes_without():
    """A 12-bottle episode of Do Nothing behind the recommended barrier, turned to 120 degrees: the
    traced filter's moves and B are the untraced one's to the bit, every step."""
    from dcbf_zoo.control import DoNothing
    from dcbf_zoo.sim import ClutterWorld, SceneConfig, make_episode

    barrier = dcbf_zoo.load_barrier("recommended")
    config = SceneConfig(n_objects=12, heading=(120.0, 120.0))
    spec, task = make_episode(config, 7)
    world = ClutterWorld(spec, config)
    world.reset(task.start)
    traced, untraced, nominal = SafetyFilter(barrier), SafetyFilter(barrier, traced=False), DoNothing()
    assert traced._scorer._graphs is not None  # traced when the filter was made: a loop's first step does not pay for it
    refused = 0
    for _ in range(60):
        o = world.observation(task.goal)
        args, extra = (o["robot"], o["objects"], nominal.act(o)), {"sizes": o["object_sizes"], "push_height": o["push_height"]}
        (u_t, i_t), (u_u, i_u) = traced.step(*args, **extra), untraced.step(*args, **extra)
        np.testing.assert_array_equal(u_t, u_u)
        assert (i_t["b_global"], i_t["b_nominal"], i_t["n_candidates"]) == (i_u["b_global"], i_u["b_nominal"], i_u["n_candidates"])
        refused += not i_t["nominal_kept"]
        world.step(u_t)
    assert traced._scorer._graphs is not None and untraced._scorer._graphs is None
    assert refused >= 3  # the refused path was taken, not only the nominal one


def _make_and_step() -> None:
    """In a forked child: make a traced filter (the graphs are traced here, this barrier being new to
    this process) and take a step."""
    barrier = dcbf_zoo.load_barrier("recommended")
    safety = SafetyFilter(barrier)
    objects = np.array([[0.1, 0.0, 0.1, 0.0], [0.2, 0.1, 0.1, 0.0]])
    _, info = safety.step(np.zeros(2), objects, np.array([0.01, 0.0]), sizes=np.tile([0.03, 0.2], (2, 1)), push_height=0.1)
    assert info["untrusted"] is None and safety._scorer._graphs is not None


def test_a_filter_made_in_a_forked_worker_does_not_hang():
    """A benchmark's workers are forked from a process whose torch has run on two threads (OpenMP's pool
    started); a child entering a parallel region then waits forever. The graphs are traced on one
    thread, as the steps run, so a filter made in such a worker traces and steps."""
    import multiprocessing

    if "fork" not in multiprocessing.get_all_start_methods():
        pytest.skip("no fork on this platform")
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        lstm = torch.nn.LSTM(8, 64, batch_first=True)
        with torch.inference_mode():
            for _ in range(3):  # the parent's pool runs, as a training step or an eager inference does
                lstm(torch.randn(64, 10, 8))
        child = multiprocessing.get_context("fork").Process(target=_make_and_step)
        child.start()
        child.join(timeout=60)
        hung = child.is_alive()
        if hung:
            child.kill()
            child.join()
    finally:
        torch.set_num_threads(before)
    assert not hung, "the forked worker hung making its filter"
    assert child.exitcode == 0
