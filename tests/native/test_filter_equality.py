"""The native backend takes the Python filter's moves: episodes in the package's world, the torch
filter driving, the native filter given the same inputs every step (recorded as they happen) and
its move compared with torch's, decisions by B within a tolerance as the golden tests compare them.
Turned, noisy, with objects missing, with and without geometry."""

import numpy as np
import pytest

import native_episodes
from native_episodes import drive

import dcbf_zoo
from dcbf_zoo.runtime import SafetyFilter

NEAR_TIE = 1e-5
"""B closer than this are one value (tests/zoo/test_golden.py): which of two such moves wins is float order."""
SAME_INFO = ("nominal_kept", "fallback", "n_objects_evaluated", "n_out_of_reach", "untrusted", "n_missing", "n_unknown", "history_reset")


class Twin(native_episodes.Twin):
    """Torch's filter and the native backend's on the same inputs; torch's move, and B of both
    moves where they differ (taken at the step, from the native filter's state then)."""

    def __init__(self, barrier) -> None:
        super().__init__(SafetyFilter(barrier), SafetyFilter(barrier, backend="native"))

    def record(self, robot, u_nom, u, info, u_native, info_native) -> tuple:
        b_pair = self.native.global_b(robot, [u, u_native]) if not np.allclose(u, u_native, atol=1e-7) else None
        return robot, u, info, u_native, info_native, b_pair


def compare(twin: Twin) -> int:
    """Assert every step's native move is torch's, or a near-tie of it; the number of steps decided."""
    margin = twin.python.config.margin
    for t, (robot, u, info, u_native, info_native, b_pair) in enumerate(twin.steps):
        assert sorted(info) == sorted(info_native), t  # the same info keys
        if b_pair is None:
            assert all(info[k] == info_native[k] for k in SAME_INFO), (t, {k: (info[k], info_native[k]) for k in SAME_INFO})
            assert abs(min(info["b_global"], 1e9) - min(info_native["b_global"], 1e9)) <= 1e-4, t
        else:
            b_python, b_native = b_pair
            near = abs(b_python - b_native) <= NEAR_TIE or min(abs(b_python - margin), abs(b_native - margin)) <= NEAR_TIE
            assert near, f"step {t}: native chose {u_native} (B {b_native:.8f}), torch {u} (B {b_python:.8f})"
    return sum(1 for s in twin.steps if s[2]["n_objects_evaluated"] > 0)


CASES = {
    "geometry-turned": ("mixed-canonical-refined", dict(n_objects=12, heading=(35.0, 35.0)), None),
    "geometry-noisy-missing": ("mixed-canonical-refined", dict(n_objects=12), dict(noise_pos=0.003, noise_tilt_deg=1.0, dropout=0.05)),
    "paper-features": ("bottles4-initial", dict(n_objects=10), None),
    "paper-features-noisy-turned": ("bottles4-initial", dict(n_objects=10, heading=(200.0, 200.0)), dict(noise_pos=0.002, dropout=0.03)),
}


@pytest.mark.filterwarnings("ignore::dcbf_zoo.runtime.envelope.EnvelopeWarning")
@pytest.mark.parametrize("case", sorted(CASES))
def test_the_native_backend_takes_the_python_filters_moves(case, native_build):
    twin = drive(Twin, CASES[case])
    seeing = CASES[case][2]
    decided = compare(twin)
    assert decided >= 20  # the barrier was asked on most steps ...
    assert not all(s[2]["nominal_kept"] for s in twin.steps)  # ... and refused some moves
    if seeing is not None and seeing.get("dropout"):
        assert any(s[2]["n_missing"] for s in twin.steps)
