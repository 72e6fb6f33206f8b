"""`FilterConfig.backend`: onnxruntime takes torch's decisions on recorded episodes, and says in one
line what is missing when it is not installed."""

import sys

import numpy as np
import pytest
import torch
from safetensors.numpy import load_file

import dcbf_zoo
from dcbf_zoo.control import DoNothing
from dcbf_zoo.runtime import Deployment, FilterConfig, SafetyFilter
from dcbf_zoo.sim import ClutterWorld, SceneConfig, make_episode
from zoo.test_golden import GOLDEN, near_tie

needs_onnxruntime = pytest.mark.skipif(
    __import__("importlib").util.find_spec("onnxruntime") is None, reason='the onnxruntime backend needs the onnx extra: pip install "dcbf_zoo[onnx]"'
)


@pytest.fixture
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def golden_episode():
    """The stored 10-bottle episode of bottles4-initial (translate frame, no geometry): per step robot, objects, nominal."""
    stored = load_file(str(GOLDEN / "filter-bottles4-initial.safetensors"))
    nominal = DoNothing()
    return [
        (stored["robot"][t], stored["objects"][t], nominal.act({"robot": stored["robot"][t], "goal": stored["goal"][t], "objects": stored["objects"][t]}), {})
        for t in range(len(stored["robot"]))
    ]


def recorded_episode(barrier, seed: int = 3, steps: int = 120):
    """A 10-bottle episode of Do Nothing behind the torch filter (the sizes and push height included)."""
    config = SceneConfig(n_objects=10)
    spec, task = make_episode(config, seed)
    world = ClutterWorld(spec, config)
    world.reset(task.start)
    safety, nominal, recorded = SafetyFilter(barrier), DoNothing(), []
    for _ in range(steps):
        o = world.observation(task.goal)
        recorded.append((o["robot"], o["objects"], nominal.act(o), {"sizes": o["object_sizes"], "push_height": o["push_height"]}))
        world.step(safety.step(*recorded[-1][:3], **recorded[-1][3])[0])
    return recorded


def compare(barrier, episode):
    """Replay the episode through both backends: on every step the same flags (nominal kept, fell
    back) and the same move, but for near-ties: two moves whose B differ by at most 1e-5, or sit on
    the margin (where a barrier saturates, many candidates share one B to 1e-8, and float order picks)."""
    backends = {b: SafetyFilter(barrier, backend=b) for b in ("torch", "onnxruntime")}
    rejected, ties = 0, []
    for t, (robot, objects, u_nom, extra) in enumerate(episode):
        (u_t, i_t), (u_o, i_o) = (f.step(robot, objects, u_nom, **extra) for f in backends.values())
        assert i_t["untrusted"] is None and i_o["untrusted"] is None
        assert i_o["n_objects_evaluated"] == i_t["n_objects_evaluated"] and i_o["binding_object"] == i_t["binding_object"]
        if np.isfinite(i_t["b_global"]):
            assert abs(i_o["b_global"] - i_t["b_global"]) <= 1e-5
        rejected += not i_t["nominal_kept"]
        assert (i_o["nominal_kept"], i_o["fallback"]) == (i_t["nominal_kept"], i_t["fallback"]), f"step {t}"
        if not np.array_equal(u_t, u_o):
            b_t, b_o = backends["torch"].global_b(robot, [u_t, u_o])
            assert near_tie(b_t, b_o, backends["torch"].config.margin), f"step {t}: torch chose {u_t} (B {b_t:.7f}), onnxruntime {u_o} (B {b_o:.7f})"
            ties.append(t)
    return rejected, ties


@needs_onnxruntime
def test_onnxruntime_takes_torchs_decisions_on_the_golden_episode(one_thread):
    rejected, ties = compare(dcbf_zoo.load_barrier("bottles4-initial"), golden_episode())
    assert rejected > 100 and len(ties) < rejected / 4  # the ties: fallbacks on the barrier's plateau at B = -0.0010761


@needs_onnxruntime
def test_onnxruntime_takes_torchs_decisions_with_the_canonical_frame_and_geometry(one_thread):
    barrier = dcbf_zoo.load_barrier("recommended")
    assert barrier.config.frame == "canonical" and barrier.config.uses_geometry
    rejected, ties = compare(barrier, recorded_episode(barrier, seed=8))
    assert rejected > 15 and len(ties) < rejected / 4


@needs_onnxruntime
def test_the_onnxruntime_backend_judges_a_late_step_as_torch_does(one_thread):
    """global_b, the lead and unknown objects (a NaN row held past hold_missing) on the fused path."""
    barrier = dcbf_zoo.load_barrier("bottles4-initial")
    objects = np.array([[0.105, 0.0, 0.1, 0.0], [0.0, 0.12, 0.1, 0.0], [0.5, 0.5, 0.1, 0.0]])
    filters = [SafetyFilter(barrier, backend=b, lead=0.5, hold_missing=0.0) for b in ("torch", "onnxruntime")]
    for f in filters:
        f.step(np.zeros(2), objects, np.array([0.01, 0.0]), time=0.0)
        hidden = objects.copy()
        hidden[1] = np.nan
        u, info = f.step(np.zeros(2), hidden, np.array([0.01, 0.0]), time=0.04)
        assert info["n_unknown"] == 1
    moves = np.array([[0.01, 0.0], [0.0, 0.01], [0.0, -0.01], [0.0, 0.0]])
    b_torch, b_onnx = (f.global_b(np.zeros(2), moves) for f in filters)
    np.testing.assert_allclose(b_onnx, b_torch, atol=1e-5)


def test_without_onnxruntime_the_backend_is_refused_in_one_line(monkeypatch):
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # as if not installed: importing it raises ImportError
    with pytest.raises(ImportError) as error:
        SafetyFilter(dcbf_zoo.load_barrier("bottles4-initial"), backend="onnxruntime")
    (line,) = str(error.value).splitlines()
    assert line == 'the onnxruntime backend needs onnxruntime, which is not installed: pip install "dcbf_zoo[onnx]"'
    SafetyFilter(dcbf_zoo.load_barrier("bottles4-initial"))  # torch, the default, needs none of it


def test_an_unknown_backend_is_refused_naming_the_choices():
    with pytest.raises(ValueError, match=r"Deployment.backend='tensorrt': expected one of \('torch', 'onnxruntime', 'native'\)"):
        Deployment(backend="tensorrt")
    assert "backend" not in FilterConfig().to_card(Deployment(backend="onnxruntime"))  # a deployment choice, not the card's
