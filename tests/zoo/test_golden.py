"""Golden outputs: the shipped barrier must keep answering the stored inputs as it did.

Regenerate with `python tests/golden/make_golden.py` only when the barrier is republished.
"""

from pathlib import Path

import pytest
import torch
from safetensors.torch import load_file

import dcbf_zoo

GOLDEN = Path(__file__).resolve().parents[1] / "golden"


@pytest.mark.parametrize("name", ["bottles4-initial"])
def test_shipped_barrier_matches_its_golden_outputs(name, one_thread):
    stored = load_file(str(GOLDEN / f"{name}.safetensors"))
    barrier = dcbf_zoo.load_barrier(name)
    with torch.no_grad():
        encoding = barrier.encode(stored["history"])
        torch.testing.assert_close(barrier.score(encoding, stored["robot"]), stored["b"], atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(barrier.score(encoding, stored["candidates"]), stored["b_candidates"], atol=1e-5, rtol=1e-5)
    # the stored inputs cover both signs, so a barrier stuck on one side would fail
    assert (stored["b"] > 0).any() and (stored["b"] < 0).any()


@pytest.fixture
def one_thread():
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # as make_golden.py: float sums, and so near-tied choices, depend on it
    yield
    torch.set_num_threads(threads)


def test_the_filter_on_the_shipped_barrier_matches_its_golden_episode(one_thread):
    import numpy as np

    from dcbf_zoo.control import DoNothing
    from dcbf_zoo.runtime import SafetyFilter

    stored = {k: v.numpy() for k, v in load_file(str(GOLDEN / "filter-bottles4-initial.safetensors")).items()}
    safety, nominal = SafetyFilter(dcbf_zoo.load_barrier("bottles4-initial")), DoNothing()
    kept = []
    for t in range(len(stored["robot"])):
        observation = {"robot": stored["robot"][t], "goal": stored["goal"][t], "objects": stored["objects"][t]}
        u, info = safety.step(stored["robot"][t], stored["objects"][t], nominal.act(observation))
        np.testing.assert_allclose(u, stored["u_safe"][t], atol=1e-7)
        assert info["nominal_kept"] == bool(stored["nominal_kept"][t]) and info["fallback"] == bool(stored["fallback"][t])
        np.testing.assert_allclose(min(info["b_global"], 1e9), stored["b_global"][t], rtol=1e-4, atol=1e-5)
        kept.append(info["nominal_kept"])
    assert not all(kept)  # the episode exercises the rejection path
