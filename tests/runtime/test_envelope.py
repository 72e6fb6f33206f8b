"""The filter's operating envelope: control periods of 10, 20, 40 and 60 ms, and a clear word outside.

The scenes here are written for these tests (a pantry row of jars, a sphere pusher on a mocap
body, names of our own), not the package's.
"""

import math
import warnings

import mujoco
import numpy as np
import pytest
from toy_barriers import DiscBarrier

import dcbf_zoo
from dcbf_zoo.runtime.envelope import Envelope, EnvelopeError, EnvelopeWarning
from dcbf_zoo.runtime.filter import SafetyFilter
from dcbf_zoo.runtime.history import ObjectHistory
from dcbf_zoo.runtime.mujoco_filter import MujocoSafetyFilter

PERIODS = (0.01, 0.02, 0.04, 0.06)


def pantry(radius=0.05, height=0.20, pusher_z=0.12, timestep=0.002) -> str:
    jars = "\n".join(
        f'<body name="jar_{k}" pos="{0.3 + 0.11 * k:.3f} 0 {height / 2:.4f}"><freejoint/>'
        f'<geom type="cylinder" size="{radius} {height / 2:.4f}" mass="1.5" friction="0.5"/></body>'
        for k in range(3)
    )
    return f"""
<mujoco model="pantry">
  <option timestep="{timestep}"/>
  <worldbody>
    <geom name="shelf" type="plane" size="2 2 0.1" friction="0.05"/>
    <body name="pusher" mocap="true" pos="0 0 {pusher_z}">
      <geom type="sphere" size="0.02" contype="0" conaffinity="0"/>
      <site name="tip"/>
    </body>
    {jars}
  </worldbody>
</mujoco>"""


def run(filt, model, data, period, steps, u_nom=(0.01, 0.0)):
    """Call the filter once per control period, moving the pusher along its answer; the answers."""
    substeps = round(period / model.opt.timestep)
    answers = []
    for _ in range(steps):
        u, info = filt.filter(np.array(u_nom))
        answers.append((u, info))
        start = data.mocap_pos[0, :2].copy()
        for k in range(1, substeps + 1):
            data.mocap_pos[0, :2] = start + u * k / substeps
            mujoco.mj_step(model, data)
    return answers


def scene(**geometry):
    model = mujoco.MjModel.from_xml_string(pantry(**geometry))
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


@pytest.mark.parametrize("period", PERIODS)
def test_histories_are_kept_at_the_trained_period_whatever_the_call_period(period):
    history = ObjectHistory(length=4, period=0.04)
    for k in range(20):
        t = k * period
        history.push(t, np.array([[t, 2 * t, 0.1, 0.0]]))  # states that say when they were taken
    now = 19 * period
    expected = now - 0.04 * np.arange(3, -1, -1)
    np.testing.assert_allclose(history.window()[:, 0, 0], expected, atol=1e-6)  # interpolated where between


def test_at_the_trained_period_the_window_is_the_last_states_exactly():
    history, states = ObjectHistory(length=4, period=0.04), []
    for k in range(6):
        state = np.random.default_rng(k).normal(size=(3, 4))
        states.append(state)
        history.push(k * 0.002 * 20, state)  # a clock that adds up timesteps, as MuJoCo's does
    np.testing.assert_array_equal(history.window(), np.stack(states[-4:]))


@pytest.mark.parametrize("period, expected", [(0.01, 0.0025), (0.02, 0.005), (0.04, 0.01), (0.06, 0.01)])
def test_a_move_is_judged_over_the_trained_period_and_held_to_its_speed(period, expected):
    safety = SafetyFilter(DiscBarrier(clearance=0.01, history=4))
    objects = np.array([[1.0, 1.0, 0.1, 0.0]])  # far away: every move is safe
    for k in range(3):
        u, info = safety.step([0.0, 0.0], objects, [0.01, 0.0], time=k * period)
    assert np.linalg.norm(u) == pytest.approx(expected)
    assert info["control_period"] == pytest.approx(period)


def test_called_faster_the_judged_position_is_one_trained_period_ahead():
    # 2 mm steps towards an object: the step by itself keeps 3.9 cm of clearance (safe), 40 ms of
    # travel at its speed (8 mm) only 3.3 cm (unsafe with a 3.6 cm clearance)
    objects = np.array([[0.041, 0.0, 0.1, 0.0]])
    barrier = DiscBarrier(clearance=0.036, history=4)
    at_40, at_10 = SafetyFilter(barrier), SafetyFilter(barrier)
    for k in range(3):
        _, info_40 = at_40.step([0.0, 0.0], objects, [0.002, 0.0], time=k * 0.04)
        u_10, info_10 = at_10.step([0.0, 0.0], objects, [0.002, 0.0], time=k * 0.01)
    assert info_40["nominal_kept"]
    assert not info_10["nominal_kept"] and np.linalg.norm(u_10) <= 0.0025 + 1e-12


@pytest.mark.parametrize("period", PERIODS)
def test_the_mujoco_filter_measures_its_period_and_stays_quiet_inside_the_envelope(period):
    model, data = scene()
    barrier = dcbf_zoo.load_barrier("bottles4-hold10-refined-s0.01")
    mf = MujocoSafetyFilter(barrier, model, data, end_effector="tip", objects="jar_")
    np.testing.assert_allclose(mf.sizes, [[0.05, 0.20]] * 3)
    step = 0.01 * min(1.0, period / 0.04)  # at most the trained speed: inside the envelope
    with warnings.catch_warnings():
        warnings.simplefilter("error", EnvelopeWarning)
        answers = run(mf, model, data, period, steps=12, u_nom=(step, 0.0))
    assert mf.push_height() == pytest.approx(0.12, abs=1e-3)
    for u, info in answers[1:]:
        assert info["control_period"] == pytest.approx(period) and info["envelope"] == []
        assert np.linalg.norm(u) <= step + 1e-12


def test_a_robot_called_faster_than_trained_is_warned_once_per_episode_and_limited():
    model, data = scene()
    mf = MujocoSafetyFilter(dcbf_zoo.load_barrier("bottles4-hold10-refined-s0.01"), model, data, end_effector="tip", objects="jar_")
    with pytest.warns(EnvelopeWarning, match=r"nominal speed 0.500 m/s .* exceeds the barrier's 0.250 m/s") as caught:
        answers = run(mf, model, data, 0.02, steps=8)
    assert len([w for w in caught if issubclass(w.category, EnvelopeWarning)]) == 1
    # from the second call on, when the period has been measured (FilterConfig.control_period
    # gives it from the first)
    assert all(np.linalg.norm(u) <= 0.005 + 1e-12 for u, _ in answers[1:])
    assert any("nominal speed" in line for line in answers[-1][1]["envelope"])
    mf.reset()
    with pytest.warns(EnvelopeWarning, match="nominal speed"):
        run(mf, model, data, 0.02, steps=2)


@pytest.mark.parametrize(
    "geometry, period, match",
    [
        ({"radius": 0.035, "height": 0.28}, 0.04, r"object 0 has radius 3.5 cm \(3 object\(s\) outside\); the barrier was trained on radii of 5.0 cm"),
        ({"radius": 0.05, "height": 0.14}, 0.04, r"object 0 has height 14.0 cm"),
        # both outside: both named, in the one line
        ({"radius": 0.025, "height": 0.35}, 0.04, r"object 0 has radius 2.5 cm .* radii of 5.0 cm; object 0 has height 35.0 cm .* heights of 20.0 cm"),
        ({"pusher_z": 0.05}, 0.04, r"push height 5.0 cm above the table; the barrier was trained at 12.0 cm"),
        ({}, 0.1, r"control period 100.0 ms is more than 2x the barrier's 40.0 ms"),
    ],
)
def test_outside_the_envelope_it_warns_with_the_numbers_or_raises_when_strict(geometry, period, match):
    model, data = scene(**geometry)
    barrier = dcbf_zoo.load_barrier("bottles4-hold10-refined-s0.01")
    mf = MujocoSafetyFilter(barrier, model, data, end_effector="tip", objects="jar_")
    with pytest.warns(EnvelopeWarning, match=match):
        answers = run(mf, model, data, period, steps=3, u_nom=(0.005, 0.0))
    assert answers[-1][1]["envelope"]
    model, data = scene(**geometry)
    strict = MujocoSafetyFilter(barrier, model, data, end_effector="tip", objects="jar_", strict=True)
    with pytest.raises(EnvelopeError, match=match):
        run(strict, model, data, period, steps=3, u_nom=(0.005, 0.0))


def test_a_stated_period_holds_from_the_first_call():
    model, data = scene()
    mf = MujocoSafetyFilter(dcbf_zoo.load_barrier("bottles4-hold10-refined-s0.01"), model, data, end_effector="tip", objects="jar_", control_period=0.02)
    with pytest.warns(EnvelopeWarning):
        answers = run(mf, model, data, 0.02, steps=4)
    assert all(np.linalg.norm(u) <= 0.005 + 1e-12 for u, _ in answers)


def test_the_card_states_the_envelope_and_old_cards_get_the_default_scene():
    barrier = dcbf_zoo.load_barrier("bottles4-hold10-refined-s0.01")
    envelope = Envelope.from_dict(barrier.record.envelope)
    assert envelope.control_period == 0.04 and envelope.max_step == 0.01 and envelope.max_speed == pytest.approx(0.25)
    assert envelope.radius == (0.05, 0.05) and envelope.height == (0.2, 0.2) and envelope.push_height == (0.12, 0.12)
    assert Envelope.from_dict({}) == Envelope()
    assert Envelope.from_dict(envelope.to_dict()) == envelope


def test_an_unreadable_action_keeps_the_object_histories():
    safety = SafetyFilter(DiscBarrier(clearance=0.01, history=4))
    for k in range(3):
        safety.step([0.0, 0.0], [[0.5 + 0.01 * k, 0.0, 0.1, 0.0]], [0.01, 0.0], time=0.04 * k)
    u, info = safety.step([0.0, 0.0], [[0.53, 0.0, 0.1, 0.0]], [float("nan"), 0.0], time=0.12)
    assert not u.any() and info["untrusted"] and not info["history_reset"]
    assert "control_period" in info and info["envelope"] == []
    np.testing.assert_allclose(safety.observed.history[:, 0, 0], [0.50, 0.51, 0.52, 0.53], atol=1e-6)


def test_objects_that_appear_mid_episode_keep_the_measured_period():
    safety = SafetyFilter(DiscBarrier(clearance=0.01, history=4))
    for k in range(3):
        safety.step([0.0, 0.0], [[1.0, 1.0, 0.1, 0.0]], [0.002, 0.0], time=0.01 * k)
    u, info = safety.step([0.0, 0.0], [[1.0, 1.0, 0.1, 0.0], [-1.0, 1.0, 0.1, 0.0]], [0.01, 0.0], time=0.03)
    assert info["history_reset"] and info["control_period"] == pytest.approx(0.01)
    assert np.linalg.norm(u) <= 0.0025 + 1e-12  # still held to the trained speed


def test_at_the_trained_period_a_longer_command_is_only_clipped_not_outside():
    safety = SafetyFilter(DiscBarrier(clearance=0.01, history=4), strict=True)
    for k in range(3):
        u, info = safety.step([0.0, 0.0], [[1.0, 1.0, 0.1, 0.0]], [0.01, 0.01], time=0.04 * k)  # 1.41 cm
    assert info["envelope"] == [] and np.linalg.norm(u) == pytest.approx(0.01)


def test_the_step_by_step_window_resumes_after_an_irregular_stamp():
    history, states = ObjectHistory(length=4, period=0.04), []
    stamps = [0.0, 0.0, 0.04, 0.08, 0.12, 0.16, 0.20]  # a repeated call at the first moment
    for k, t in enumerate(stamps):
        states.append(np.full((2, 4), float(k)))
        history.push(t, states[-1])
        shifted = history.window().copy()
        history._window = None  # recomputed from the stamps, the window must be the same
        np.testing.assert_array_equal(shifted, history.window())
    assert history._window is not None


def test_masses_outside_the_trained_range_are_named_and_unknown_ones_are_not_checked():
    from dcbf_zoo.runtime.envelope import mass_problem

    envelope = Envelope(mass=(0.5, 2.0))
    assert mass_problem(envelope, [0.5, 1.0, 2.0, 2.09]) is None  # 5% tolerance
    assert mass_problem(envelope, [1.0, 0.01, 0.124]) == "object 1 has mass 10 g (2 object(s) outside); the barrier was trained on masses of 0.5-2 kg"
    assert mass_problem(envelope, [3.0]) == "object 0 has mass 3.00 kg (1 object(s) outside); the barrier was trained on masses of 0.5-2 kg"
    assert mass_problem(envelope, [0.0, math.nan]) is None  # a body with no inertia: its mass is unknown
    assert mass_problem(Envelope(), [0.01]) is None  # a record without masses: nothing to check against


def test_every_shipped_barrier_states_the_masses_of_its_training_scenes():
    for name in ("bottles4-hold10-refined-s0.01", "mixed-refined", "recommended"):
        mass = Envelope.from_dict(dcbf_zoo.load_barrier(name).record.envelope).mass
        assert mass is not None and 0.4 <= mass[0] < mass[1] <= 2.0
