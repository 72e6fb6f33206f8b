"""`ObjectHistory` keeps its stamps in arrays and reads the window vectorised; it must read exactly
what the plain reading does: each target time's state, a stamp's own within MATCH, the first before
the first stamp, the newest after the last, else the linear interpolation of the two around it."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from dcbf_zoo.runtime.history import MATCH, ObjectHistory


def plain_window(times: list[float], states: list[np.ndarray], length: int, period: float) -> np.ndarray:
    """The window read target by target from every state pushed (nothing forgotten)."""
    times_a, states_a = np.array(times), np.stack(states)
    out = []
    for target in times_a[-1] - period * np.arange(length - 1, -1, -1):
        after = int(np.searchsorted(times_a, target - MATCH, side="left"))
        if after >= len(times_a):
            out.append(states_a[-1])
        elif abs(times_a[after] - target) <= MATCH or after == 0:
            out.append(states_a[after])
        elif abs(times_a[after - 1] - target) <= MATCH:
            out.append(states_a[after - 1])
        else:
            w = (target - times_a[after - 1]) / (times_a[after] - times_a[after - 1])
            out.append((1 - w) * states_a[after - 1] + w * states_a[after])
    return np.stack(out)  # float64, as kept: the frame is subtracted before anything is rounded


@settings(max_examples=80, deadline=None)
@given(
    gaps=st.lists(st.sampled_from([0.0, 0.001, 0.0013, 0.01, 0.02, 0.04, 0.04, 0.04, 0.07]), min_size=1, max_size=120),
    length=st.integers(1, 10),
    seed=st.integers(0, 1000),
)
def test_the_window_is_the_plain_reading_at_any_stamps(gaps, length, seed):
    rng = np.random.default_rng(seed)
    history, period = ObjectHistory(length, 0.04), 0.04
    times, states, now = [], [], 0.0
    for gap in [0.0, *gaps]:
        now += gap
        state = rng.normal(size=(3, 4))
        restarted = history.push(now, state)
        if restarted:
            times, states = [], []
        if times and abs(now - times[-1]) <= MATCH:
            states[-1] = state  # a second call at the same moment replaces the first
        else:
            times.append(now)
            states.append(state)
        np.testing.assert_allclose(history.window(), plain_window(times, states, length, period), rtol=0, atol=1e-12)  # float64: to rounding
    assert history.last_time == times[-1]


def test_a_kilohertz_loop_keeps_only_what_brackets_the_window():
    history = ObjectHistory(10, 0.04)
    for k in range(5000):
        history.push(k * 0.001, np.full((2, 4), float(k)))
    held = history._times
    assert len(held) <= 362 and held[0] <= 4.999 - 9 * 0.04 + MATCH  # 360 ms of 1 ms stamps, and the one before
    np.testing.assert_allclose(history.window()[:, 0, 0], 4999 - 40 * np.arange(9, -1, -1))
    assert len(history._time_store) <= 4 * 362  # the store grew to hold the window, not the episode
