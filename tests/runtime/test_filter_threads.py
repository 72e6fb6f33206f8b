"""The filter's inference runs on its own torch thread count and gives the caller's back."""

import numpy as np
import pytest
import torch
from toy_barriers import DiscBarrier

from dcbf_zoo.runtime import Deployment, FilterConfig, SafetyFilter
from dcbf_zoo.barriers.inference import encode_window, score_actions, torch_threads

NEAR = [[0.1049, 0.0, 0.1, 0.0]]  # a full step forward is rejected: encode and both scorings run (no candidate on the clearance)


class CountingThreads(DiscBarrier):
    """Records torch's thread count at every encode and score call."""

    def __init__(self, fail: bool = False, **kwargs) -> None:
        super().__init__(**kwargs)
        self.threads_seen: list[int] = []
        self.fail = fail

    def encode(self, history):
        self.threads_seen.append(torch.get_num_threads())
        if self.fail:
            raise RuntimeError("inference failed")
        return super().encode(history)

    def score(self, encoding, robot):
        self.threads_seen.append(torch.get_num_threads())
        return super().score(encoding, robot)


@pytest.fixture
def caller_threads():
    """The caller's process runs torch on 3 threads (neither the filter's 1 nor this machine's default)."""
    before = torch.get_num_threads()
    torch.set_num_threads(3)
    yield 3
    torch.set_num_threads(before)


def test_inference_runs_on_one_thread_and_the_callers_count_is_restored(caller_threads):
    barrier = CountingThreads()
    _, info = SafetyFilter(barrier).step([0, 0], NEAR, [0.01, 0])
    assert not info["nominal_kept"] and barrier.threads_seen == [1, 1, 1]  # encode, nominal score, candidate scores
    assert torch.get_num_threads() == caller_threads


def test_the_thread_count_is_a_setting(caller_threads):
    barrier = CountingThreads()
    SafetyFilter(barrier, threads=2).step([0, 0], NEAR, [0.01, 0])
    assert set(barrier.threads_seen) == {2} and torch.get_num_threads() == caller_threads


def test_the_callers_count_is_restored_when_inference_raises(caller_threads):
    with pytest.raises(RuntimeError, match="inference failed"):
        SafetyFilter(CountingThreads(fail=True)).step([0, 0], NEAR, [0.01, 0])
    assert torch.get_num_threads() == caller_threads


def test_encode_window_and_score_actions_run_on_their_thread_count(caller_threads):
    barrier = CountingThreads()
    encoding, origin = encode_window(barrier, np.zeros((4, 2, 4)))
    score_actions(barrier, encoding, origin, np.zeros(2), np.zeros((3, 2)), threads=2)
    assert barrier.threads_seen == [1, 2] and torch.get_num_threads() == caller_threads
    with torch_threads(caller_threads):  # already the count: nothing changes
        assert torch.get_num_threads() == caller_threads


@pytest.mark.parametrize("threads", [0, -1, 1.5, True, "1", None])
def test_a_thread_count_that_is_not_a_positive_integer_is_refused_by_name(threads):
    with pytest.raises(ValueError, match=r"Deployment.threads=.*expected an integer >= 1"):
        Deployment(threads=threads)
    with pytest.raises(ValueError, match=r"Deployment.threads=.*expected an integer >= 1"):
        SafetyFilter(DiscBarrier(clearance=0.01), threads=threads)


def test_cards_written_before_the_setting_existed_load_with_one_thread():
    old_card = {"radius": 0.3, "motion_tolerance": 0.002, "candidates": 64, "margin": 0.08}
    assert Deployment.from_card(old_card).threads == 1
    assert FilterConfig().to_card()["threads"] == 1  # new cards carry it, as the deployment's default
    assert FilterConfig().to_card(Deployment(threads=2))["threads"] == 2
