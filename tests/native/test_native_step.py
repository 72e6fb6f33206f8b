"""The whole step in C++ (`NativeFilter`, `dcbf_filter_step`) takes the Python filter's decisions:
episodes in the package's world (turned, objects missing, with and without geometry) with the
Python filter driving and the native step given the same inputs; a 1 kHz caller (the histories
resampled at the barrier's period, the move judged as P of travel); untrusted input."""

import numpy as np
import pytest

import native_episodes
from native_episodes import drive

import dcbf_zoo
from dcbf_zoo.control import DoNothing
from dcbf_zoo.rollout import run_episode
from dcbf_zoo.runtime import FilteredController, SafetyFilter
from dcbf_zoo.runtime.native import NativeFilter
from dcbf_zoo.sim import SceneConfig

FLOATS = ("b_global", "b_nominal", "control_period")
"""info's real numbers: equal to within 1e-4 (B: float32 arithmetic in another order)."""
PYTHON_ONLY = ("envelope", "noise_pos_estimate", "noise_tilt_estimate_deg")
"""info keys the native step does not compute (the envelope's warnings, the noise meter)."""


class Twin(native_episodes.Twin):
    """The Python filter and the native step on the same inputs; the Python filter's move."""

    def __init__(self, barrier, **overrides) -> None:
        super().__init__(SafetyFilter(barrier, **overrides), NativeFilter(barrier, **overrides))


def mismatches(twin: Twin) -> list[str]:
    """Each step where the native move or info is not the Python filter's, said how."""
    out = []
    for t, (robot, u_nom, u, info, u_native, info_native) in enumerate(twin.steps):
        assert sorted(info_native) == sorted(info), t  # the same keys
        if not np.allclose(u, u_native, atol=1e-9):
            b = twin.python.global_b(robot, [u, u_native])  # a near-tie (B equal to 1e-5) may decide either way
            if abs(b[0] - b[1]) > 1e-5:
                out.append(f"step {t}: native {u_native}, python {u}")
            continue
        for key, value in info.items():
            other = info_native[key]
            if key in PYTHON_ONLY or (key == "untrusted" and (value is None) == (other is None)):
                continue
            same = abs(min(value, 1e9) - min(other, 1e9)) <= 1e-4 if key in FLOATS else value == other
            if not same:
                out.append(f"step {t}: info[{key!r}] native {other!r}, python {value!r}")
    return out


CASES = {
    "geometry-turned": ("mixed-canonical-refined", dict(n_objects=12, heading=(35.0, 35.0)), None),
    "geometry-missing": ("mixed-canonical-refined", dict(n_objects=12), dict(dropout=0.05, dropout_steps=10)),
    "paper-features-turned-missing": ("bottles4-initial", dict(n_objects=10, heading=(200.0, 200.0)), dict(dropout=0.05, dropout_steps=8)),
}


@pytest.mark.filterwarnings("ignore::dcbf_zoo.runtime.envelope.EnvelopeWarning")
@pytest.mark.parametrize("case", sorted(CASES))
def test_the_native_step_takes_the_python_filters_decisions(case, native_build):
    twin = drive(Twin, CASES[case])
    seeing = CASES[case][2]
    assert mismatches(twin) == []
    infos = [s[3] for s in twin.steps]
    assert sum(i["n_objects_evaluated"] > 0 for i in infos) >= 20 and not all(i["nominal_kept"] for i in infos)
    if seeing is not None:
        assert any(i["n_missing"] for i in infos) and any(i["n_unknown"] for i in infos)


def test_a_1khz_caller_gets_the_python_filters_moves(native_build):
    """Observations of a 25 Hz episode, interpolated to 1 kHz and filtered at each millisecond."""
    barrier = dcbf_zoo.load_barrier("mixed-canonical-refined")
    record = Twin(barrier)
    run_episode(SceneConfig(n_objects=10), seed=4, controller=FilteredController(DoNothing(), record), max_steps=12, record_states=False)
    frames = [(s[0], s[1]) for s in record.steps]
    objects = np.array([[0.05, 0.0, 0.1, 0.0], [0.2, 0.15, 0.12, 0.0], [-0.1, 0.25, 0.1, 0.0]])
    objects[:, :2] += frames[0][0] + 2 * frames[0][1] / np.linalg.norm(frames[0][1]) * 0.04  # ahead of the robot, on its way
    sizes, twin = np.array([[0.04, 0.2], [0.05, 0.24], [0.03, 0.2]]), Twin(barrier)
    for k in range(400):  # 0.4 s at 1 kHz: ten of the barrier's periods
        robot, u_nom = frames[min(k // 40, len(frames) - 1)]
        moving = objects + np.array([0.0, 0.0, 0.0, 0.002]) * (k / 40.0) * (np.arange(3) == 0)[:, None]  # the first one tilting
        twin.step(robot + u_nom * (k % 40) / 40.0, moving, u_nom / 40.0, time=k * 1e-3, sizes=sizes, push_height=0.1)
    assert mismatches(twin) == []
    assert all(abs(s[5]["control_period"] - 1e-3) < 1e-9 for s in twin.steps[1:])
    assert sum(s[3]["n_objects_evaluated"] > 0 for s in twin.steps) > 300
    assert sum(not s[3]["nominal_kept"] for s in twin.steps) > 50  # refused moves, and fallbacks, at 1 kHz


def test_40_objects_all_evaluated_keep_their_still_encodings_and_the_decisions(native_build):
    """32 or more objects evaluated: both keep the encodings of objects at rest from step to step (`barriers.scoring`)."""
    twin = Twin(dcbf_zoo.load_barrier("mixed-canonical-refined"), radius=10.0)
    run_episode(SceneConfig(n_objects=40), seed=3, controller=FilteredController(DoNothing(), twin), max_steps=40, record_states=False)
    assert mismatches(twin) == []
    assert all(s[3]["n_objects_evaluated"] == 40 for s in twin.steps) and not all(s[3]["nominal_kept"] for s in twin.steps)


@pytest.mark.filterwarnings("ignore::dcbf_zoo.runtime.InputWarning")
def test_untrusted_input_gives_the_zero_move_on_both(native_build):
    twin = Twin(dcbf_zoo.load_barrier("bottles4-initial"))
    bottle = [[0.1, 0.0, 0.1, 0.0]]
    twin.step([0.0, 0.0], bottle, [0.01, 0.0], time=0.0)
    twin.step([np.nan, 0.0], bottle, [0.01, 0.0], time=0.04)  # a robot position that is not finite
    twin.step([0.0, 0.0], [[0.1, np.nan, 0.1, 0.0]], [0.01, 0.0], time=0.08)  # a row partly missing
    twin.step([0.0, 0.0], bottle, [0.01, 0.0], time=0.12)
    twin.step([0.0, 0.0], bottle, [0.01, 0.0], time=0.12)  # the clock did not advance
    twin.step([0.0, 0.0], bottle, [np.inf, 0.0], time=0.16)
    assert mismatches(twin) == []
    untrusted = [s[5]["untrusted"] is not None for s in twin.steps]
    assert untrusted == [False, True, True, False, True, True]
    assert all(not np.any(s[4]) for s, bad in zip(twin.steps, untrusted) if bad)
