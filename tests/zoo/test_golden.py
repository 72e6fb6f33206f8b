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


NEAR_TIE = 1e-5
"""Barrier values closer than this are one value: which of two such candidates wins (or whether a
candidate this close to the margin passes) depends on the CPU's float order, not on the barrier."""


def near_tie(b_ours: float, b_stored: float, margin: float) -> bool:
    """Whether two moves' B are one value, or one of them sits on the margin."""
    return abs(b_ours - b_stored) <= NEAR_TIE or min(abs(b_ours - margin), abs(b_stored - margin)) <= NEAR_TIE


def test_the_filter_on_the_shipped_barrier_matches_its_golden_episode(one_thread):
    """Every step's move is the stored one, or one whose B is the stored move's to within NEAR_TIE
    (or on the margin): decided by B within a tolerance, whatever the CPU's float order."""
    import numpy as np

    from dcbf_zoo.control import DoNothing
    from dcbf_zoo.runtime import SafetyFilter

    stored = {k: v.numpy() for k, v in load_file(str(GOLDEN / "filter-bottles4-initial.safetensors")).items()}
    safety, nominal = SafetyFilter(dcbf_zoo.load_barrier("bottles4-initial")), DoNothing()
    kept = []
    for t in range(len(stored["robot"])):
        observation = {"robot": stored["robot"][t], "goal": stored["goal"][t], "objects": stored["objects"][t]}
        u, info = safety.step(stored["robot"][t], stored["objects"][t], nominal.act(observation))
        np.testing.assert_allclose(min(info["b_global"], 1e9), stored["b_global"][t], rtol=1e-4, atol=1e-5)
        if np.allclose(u, stored["u_safe"][t], atol=1e-7):
            assert info["nominal_kept"] == bool(stored["nominal_kept"][t]) and info["fallback"] == bool(stored["fallback"][t])
        else:  # another move won: only a near-tie may decide it, in the B of the two or at the margin
            b_ours, b_stored = safety.global_b(stored["robot"][t], [u, stored["u_safe"][t]])
            assert near_tie(b_ours, b_stored, safety.config.margin), (
                f"step {t}: chose {u} (B {b_ours:.8f}) where the golden episode chose {stored['u_safe'][t]} (B {b_stored:.8f})"
            )
        kept.append(info["nominal_kept"])
    assert not all(kept)  # the episode exercises the rejection path
    # no cap on how many steps a near-tie decides: float order differs between CPUs (and with how the
    # frame is rounded) by more than one episode's worth (an AMD EPYC had 22 here, an Xeon 2); a real
    # change moves B by more than NEAR_TIE, which the test below shows is caught


def test_a_near_tie_is_told_apart_from_a_changed_decision(one_thread):
    """The tolerance above cannot hide a real change: on the golden episode's states a filter made
    more cautious (its margin raised by 0.2, as if every B were 0.2 lower) takes other moves, and
    their B differ from the golden ones by more than NEAR_TIE, away from the margin."""
    import numpy as np

    from dcbf_zoo.control import DoNothing
    from dcbf_zoo.runtime import SafetyFilter

    stored = {k: v.numpy() for k, v in load_file(str(GOLDEN / "filter-bottles4-initial.safetensors")).items()}
    barrier = dcbf_zoo.load_barrier("bottles4-initial")
    margin = SafetyFilter(barrier).config.margin
    cautious = SafetyFilter(barrier, margin=margin + 0.2)
    changed = []
    for t in range(len(stored["robot"])):
        observation = {"robot": stored["robot"][t], "goal": stored["goal"][t], "objects": stored["objects"][t]}
        u, _ = cautious.step(stored["robot"][t], stored["objects"][t], DoNothing().act(observation))
        if not np.allclose(u, stored["u_safe"][t], atol=1e-7):
            b_ours, b_stored = cautious.global_b(stored["robot"][t], [u, stored["u_safe"][t]])
            changed.append(not near_tie(b_ours, b_stored, margin))
    assert len(changed) > 20 and sum(changed) >= len(changed) // 2
