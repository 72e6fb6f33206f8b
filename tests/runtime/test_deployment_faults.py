"""Faults found on the deployment path (issue 35), each as a user or an attacker met it: a clock that
does not advance, a lost object in fallback, a world far from its origin, absurd states, nothing seen."""

import math
import warnings

import mujoco
import numpy as np
import pytest
from toy_barriers import DiscBarrier

from dcbf_zoo import MujocoSafetyFilter, load_barrier
from dcbf_zoo.runtime import InputWarning, Perception, SafetyFilter

P = 0.04  # the control period of a barrier without a card
GONE = [np.nan] * 4
FAR = [[1.0, 1.0, 0.1, 0.0]]  # a bottle 1.4 m away: nothing holds the robot back


# -- row 4: calls at one instant ----------------------------------------------------------------


def travel(f: SafetyFilter, times: list[float]) -> float:
    robot, total = np.zeros(2), 0.0
    for t in times:
        u, _ = f.step(robot, FAR, [0.01, 0.0], time=t)
        robot, total = robot + u, total + float(np.hypot(*u))
    return total


def test_calls_at_one_instant_give_one_move_and_a_warning():
    f = SafetyFilter(DiscBarrier())
    with pytest.warns(InputWarning, match="did not advance") as caught:
        assert travel(f, [1.0] * 50) == pytest.approx(0.01)  # the first call's move; the other 49 none
    assert len([w for w in caught if issubclass(w.category, InputWarning)]) == 1  # once per episode
    _, info = f.step([0, 0], FAR, [0.01, 0], time=1.0)
    assert "did not advance" in info["untrusted"]
    u, info = f.step([0, 0], FAR, [0.01, 0], time=1.0 + P)  # the clock moves on: so does the robot
    np.testing.assert_array_equal(u, [0.01, 0])
    assert info["untrusted"] is None


def test_calls_a_nanosecond_apart_do_not_add_up():
    f = SafetyFilter(DiscBarrier())
    with pytest.warns(InputWarning):
        assert travel(f, [k * 1e-9 for k in range(200)]) <= 0.01 + 1e-12  # 0.2 us: one move at most


# -- row 5: the lost-object rule in fallback -------------------------------------------------


@pytest.mark.parametrize("fallback", ["no-retreat", "safest"])
@pytest.mark.parametrize("ties", ["barrier", "grid"])
def test_in_fallback_no_move_brings_the_robot_nearer_an_object_it_lost(fallback, ties):
    """The robot inside a seen bottle's disc (no move meets the margin: a fallback) and the lost one
    straight ahead, where the safest move goes: it may go anywhere but nearer the lost one."""
    f = SafetyFilter(DiscBarrier(clearance=0.1), hold_missing=0.1, fallback=fallback, ties=ties)
    behind, lost = [-0.05, 0.0, 0.1, 0.0], np.array([0.15, 0.0])
    f.step([0, 0], [behind, [*lost, 0.1, 0.0]], [0.01, 0], time=0.0)
    for k in range(1, 5):
        u, info = f.step([0, 0], [behind, GONE], [0.01, 0], time=k * P)
    assert info["n_unknown"] == 1 and info["fallback"]
    assert np.hypot(*(lost - u)) >= np.hypot(*lost) - 1e-12, u  # before the fix: (0.01, 0), 1 cm nearer it


def test_the_perceived_task_of_the_issue_never_falls_back_toward_a_lost_object():
    """The report's own loop: 10 bottles through a lossy camera, seeds 3, 5, 7; no fallback step
    moves nearer an object missing longer than the hold and last seen within the radius."""
    from dcbf_zoo.evaluation.closed_loop import filtered_nominal, scene_for, scene_filter
    from dcbf_zoo.rollout import run_episode

    barrier, config = load_barrier("recommended"), scene_for(10)
    settings = dict(noise_pos=0.01, noise_tilt_deg=3, delay_steps=2, dropout=0.2, dropout_steps=12, appear=0.5, appear_steps=30)
    checked = 0
    for seed in (3, 5, 7):
        safety = scene_filter(barrier, config)
        checked += _lost_approaches(safety, config, seed, Perception(**settings, seed=seed), run_episode, filtered_nominal)
    assert checked > 0  # fallback steps with a lost object near did occur, and none approached it


def _lost_approaches(safety, config, seed, perception, run_episode, filtered_nominal) -> int:
    """Run the episode, checking each fallback step with unknown objects near; how many there were."""
    step, checked = safety.step, [0]

    def watched(robot, objects, u_nom, **kw):
        u, info = step(robot, objects, u_nom, **kw)
        lost = safety.observed.lost_positions()
        if info["fallback"] and len(lost):
            now, after = np.hypot(*(lost - robot).T), np.hypot(*(lost - robot - u).T)
            assert np.all(after >= now - 1e-9), (seed, now - after)
            checked[0] += 1
        return u, info

    safety.step = watched
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        run_episode(config, seed, filtered_nominal(safety, config, perception=perception, seed=seed), record_states=False)
    return checked[0]


# -- row 10: far from the world's origin ---------------------------------------------------------

JARS = {"jar_a": (0.02, 0.03, "cylinder", "0.035 0.09"), "jar_b": (0.14, -0.06, "box", "0.03 0.03 0.09"),
        "jar_c": (-0.1, 0.09, "cylinder", "0.04 0.09"), "jar_d": (0.24, 0.04, "cylinder", "0.03 0.09")}


def jar_scene() -> str:
    bodies = "".join(
        f'<body name="{n}" pos="{x} {y} 0.09" euler="0 0 20"><freejoint/><geom type="{kind}" size="{size}" mass="1.2" friction="0.6 0.005 0.0001"/></body>'
        for n, (x, y, kind, size) in JARS.items()
    )
    return f"""<mujoco model="jars"><option timestep="0.002" integrator="implicitfast" cone="elliptic"><flag multiccd="enable"/></option>
  <worldbody><geom type="plane" size="2 2 0.1" friction="0.6 0.005 0.0001"/>{bodies}
    <body name="pusher" mocap="true" pos="-0.3 0.01 0.1"><geom type="sphere" size="0.025"/></body></worldbody></mujoco>"""


def recorded_jars(steps: int = 90) -> list[dict]:
    """A closed loop through my jars with the recommended barrier: each step's filter inputs."""
    model = mujoco.MjModel.from_xml_string(jar_scene())
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    safety = MujocoSafetyFilter(load_barrier("recommended"), model, data, end_effector="pusher", objects="jar_")
    goal, record = np.array([0.4, 0.0]), []
    for _ in range(steps):
        robot = data.mocap_pos[0, :2].copy()
        u_nom = (goal - robot) * min(1.0, 0.01 / max(np.linalg.norm(goal - robot), 1e-9))
        record.append({**safety.observation(), "u_nom": u_nom})
        u, _ = safety.filter(u_nom)
        for k in range(1, 21):
            data.mocap_pos[0, :2] = robot + u * k / 20
            mujoco.mj_step(model, data)
    return record


def replay(record: list[dict], shift: np.ndarray) -> tuple[np.ndarray, list[float], int]:
    f = SafetyFilter(load_barrier("recommended"))
    moves, b, refused = [], [], 0
    for step in record:
        objects = step["objects"].copy()
        objects[:, :2] += shift
        u, info = f.step(step["robot"] + shift, objects, step["u_nom"], sizes=step["object_sizes"], push_height=step["push_height"])
        moves.append(u)
        b.append(info["b_global"])
        refused += not info["nominal_kept"]
    return np.array(moves), b, refused


def test_decisions_do_not_depend_on_where_the_worlds_origin_lies():
    """The same recorded episode 9 km along x (and 7 km back along y): the same moves and B
    (before the fix, histories in float32 off by half a millimetre there: 4 of 149 moves differed)."""
    record = recorded_jars()
    moves, b, refused = replay(record, np.zeros(2))
    assert refused >= 10  # the episode asks the barrier real questions
    for shift in ([9000.0, 0.0], [9000.0, -7000.0]):
        far_moves, far_b, _ = replay(record, np.array(shift))
        np.testing.assert_allclose(far_moves, moves, atol=1e-9)
        np.testing.assert_allclose(far_b, b, rtol=1e-5, atol=1e-6)


# -- row 11: absurd states and times --------------------------------------------------------


@pytest.mark.parametrize(
    "row, what",
    [([0.2, 0.0, 0.1, -3.0], "tilt"), ([0.2, 0.0, 0.1, 100.0], "tilt"), ([0.2, 0.0, -5.0, 0.0], "height"), ([0.2, 0.0, 9.0, 0.0], "height")],
)
def test_absurd_tilts_and_heights_are_untrusted(row, what):
    f = SafetyFilter(DiscBarrier())
    for objects in (np.array([row]), [row], np.array([row, GONE])):  # the fast path, the full one, with a missing row
        u, info = f.step(np.zeros(2), objects, np.array([0.01, 0.0]))
        np.testing.assert_array_equal(u, [0, 0])
        assert what in info["untrusted"] and "[0, pi]" in info["untrusted"], info["untrusted"]


def test_a_tilted_object_within_range_is_still_read():
    f = SafetyFilter(DiscBarrier())
    _, info = f.step(np.zeros(2), np.array([[1.0, 1.0, 0.05, math.pi / 2]]), np.array([0.01, 0.0]))
    assert info["untrusted"] is None and info["nominal_kept"]


@pytest.mark.parametrize("time", [True, np.bool_(False), 1e300, -1e11])
def test_a_time_that_is_not_seconds_is_untrusted(time):
    u, info = SafetyFilter(DiscBarrier()).step(np.zeros(2), FAR, np.array([0.01, 0.0]), time=time)
    np.testing.assert_array_equal(u, [0, 0])
    assert info["untrusted"].startswith("time=") and "seconds" in info["untrusted"]


# -- row 17: no object ever seen -------------------------------------------------------------


def test_objects_of_which_none_was_ever_seen_give_no_move_and_a_warning():
    f = SafetyFilter(DiscBarrier())
    with pytest.warns(InputWarning, match="none of the 3 objects has been seen"):
        for k in range(5):
            u, info = f.step([0, 0], [GONE] * 3, [0.01, 0], time=k * P)
            np.testing.assert_array_equal(u, [0, 0])
            assert info["n_unseen"] == 3 and "none of the 3" in info["untrusted"]
    u, info = f.step([0, 0], [GONE, GONE, [1.0, 1.0, 0.1, 0.0]], [0.01, 0], time=5 * P)  # one comes into view
    np.testing.assert_array_equal(u, [0.01, 0])
    assert info["untrusted"] is None and info["n_unseen"] == 2
    u, info = SafetyFilter(DiscBarrier()).step([0, 0], np.zeros((0, 4)), [0.01, 0])  # an empty table is free
    np.testing.assert_array_equal(u, [0.01, 0])


# -- row 12: the perception spec -----------------------------------------------------------


@pytest.mark.parametrize(
    "spec, said",
    [
        ("noise=1e308", "noise_pos=1e+308: expected a number in [0, 0.5] m"),
        ("noise=\u0663", "is not a number (plain ASCII decimal"),  # an Arabic-Indic three, which float() reads as 3
        ("noise=1_000", "is not a number (plain ASCII decimal"),
        ("noise=inf", "is not a number (plain ASCII decimal"),
        ("tilt=nan", "is not a number (plain ASCII decimal"),
        ("tilt=120", "noise_tilt_deg=120.0: expected a number in [0, 90] degrees"),
        ("delay=99999999999", "delay_steps=99999999999: expected an integer in [0, 10000] steps"),
        ("delay=3.0", "is not an integer (ASCII digits only)"),
        ("dropout_steps=0", "expected an integer in [1, 1e+06] steps"),
    ],
)
def test_a_perception_spec_takes_plain_numbers_in_range_only(spec, said):
    from dcbf_zoo.runtime import PerceptionConfig

    with pytest.raises(ValueError, match="perception spec") as caught:
        PerceptionConfig.parse(spec)
    assert said in str(caught.value) and "\n" not in str(caught.value)


def test_a_plain_perception_spec_still_reads():
    from dcbf_zoo.runtime import PerceptionConfig

    config = PerceptionConfig.parse("noise=5e-3,tilt=1.5,delay=2,dropout=.02,dropout_steps=5,appear=0.5,appear_steps=30")
    assert (config.noise_pos, config.noise_tilt_deg, config.delay_steps, config.dropout) == (0.005, 1.5, 2, 0.02)


def test_the_benchmark_refuses_an_absurd_perception_before_any_episode(capsys, tmp_path):
    from dcbf_zoo.cli import main

    assert main(["benchmark", "--perception", "noise=1e308", "--objects", "4", "--episodes", "1", "--out", str(tmp_path / "b")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "noise_pos=1e+308" in err
    assert not (tmp_path / "b").exists()
