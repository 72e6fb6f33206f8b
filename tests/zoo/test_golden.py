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
def test_shipped_barrier_matches_its_golden_outputs(name):
    stored = load_file(str(GOLDEN / f"{name}.safetensors"))
    barrier = dcbf_zoo.load_barrier(name)
    with torch.no_grad():
        encoding = barrier.encode(stored["history"])
        torch.testing.assert_close(barrier.score(encoding, stored["robot"]), stored["b"], atol=1e-5, rtol=1e-5)
        torch.testing.assert_close(barrier.score(encoding, stored["candidates"]), stored["b_candidates"], atol=1e-5, rtol=1e-5)
    # the stored inputs cover both signs, so a barrier stuck on one side would fail
    assert (stored["b"] > 0).any() and (stored["b"] < 0).any()
