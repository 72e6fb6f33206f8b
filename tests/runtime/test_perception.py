"""The perception model: seeded, and its noise, delay, occlusions and appearances are what it says."""

import math

import gymnasium as gym
import mujoco
import numpy as np
import pytest
from toy_barriers import DiscBarrier

from dcbf_zoo.runtime import InputWarning, Perception, PerceptionConfig, SafetyFilterWrapper
from dcbf_zoo.runtime.mujoco_filter import MujocoSafetyFilter


def scene(n: int = 5, tilt: float = 0.0) -> dict:
    """An observation as `ClutterWorld.observation` builds it: n bottles in a row."""
    objects = np.column_stack([np.arange(n) * 0.2, np.full(n, 0.5), np.full(n, 0.1), np.full(n, tilt)])
    return {"robot": np.array([0.0, 0.0]), "goal": np.array([1.0, 0.0]), "objects": objects, "object_sizes": np.tile([0.05, 0.2], (n, 1)), "push_height": 0.12}


def moving(steps: int, n: int = 3) -> list[dict]:
    """Observations in which object i stands at x = t + i at step t: every state tells its step."""
    out = []
    for t in range(steps):
        observation = scene(n)
        observation["objects"][:, 0] = t + np.arange(n)
        out.append(observation)
    return out


def nan_runs(column: np.ndarray) -> list[int]:
    """Lengths of the runs of True in a (T,) bool sequence."""
    runs, length = [], 0
    for missing in column:
        if missing:
            length += 1
        elif length:
            runs.append(length)
            length = 0
    return runs + ([length] if length else [])


NOISY = PerceptionConfig(noise_pos=0.005, noise_tilt_deg=1.5, delay_steps=1, dropout=0.1, dropout_steps=3, appear=0.4, appear_steps=5)


def test_the_same_seed_sees_the_same_and_a_new_seed_something_else():
    def episode(perception):
        return np.stack([perception.observe(o)["objects"] for o in moving(12, n=5)])

    first, again = episode(Perception(NOISY, seed=3)), episode(Perception(NOISY, seed=3))
    np.testing.assert_array_equal(first, again)  # NaN where missing, in the same places
    assert not np.array_equal(first, episode(Perception(NOISY, seed=4)), equal_nan=True)
    perception = Perception(NOISY, seed=3)
    episode(perception)
    perception.reset()  # the generators go on: the next episode differs
    assert not np.array_equal(first, episode(perception), equal_nan=True)
    perception.reset(seed=3)  # started over from the seed: the first episode again
    np.testing.assert_array_equal(first, episode(perception))


def test_the_noise_has_the_stated_std_and_the_tilt_stays_non_negative():
    perception = Perception(noise_pos=0.004, noise_tilt_deg=2.0, seed=0)
    leaning, upright = scene(400, tilt=0.5), scene(400, tilt=0.0)
    drawn = np.stack([perception.observe(leaning)["objects"] - leaning["objects"] for _ in range(10)])  # (10, 400, 4)
    # 4000 draws per coordinate: the sample std is within about 2% of the true one
    np.testing.assert_allclose(drawn[..., :3].reshape(-1, 3).std(axis=0), 0.004, rtol=0.05)
    np.testing.assert_allclose(np.abs(drawn[..., :3].reshape(-1, 3).mean(axis=0)), 0.0, atol=0.0005)
    assert drawn[..., 3].std() == pytest.approx(math.radians(2.0), rel=0.05)  # 0.5 rad leans far from the fold at 0
    tilts = np.stack([perception.observe(upright)["objects"][:, 3] for _ in range(10)])
    assert np.all(tilts >= 0)
    # an upright object's tilt is |N(0, std)|: mean std sqrt(2 / pi)
    assert tilts.mean() == pytest.approx(math.radians(2.0) * math.sqrt(2 / math.pi), rel=0.05)


def test_only_the_objects_change_and_the_observation_given_is_left_as_it_was():
    observation = scene(4)
    kept = {k: np.copy(v) for k, v in observation.items()}
    seen = Perception(noise_pos=0.01, seed=1).observe(observation)
    for key in ("robot", "goal", "object_sizes", "push_height"):
        np.testing.assert_array_equal(seen[key], kept[key])
    for key, value in kept.items():
        np.testing.assert_array_equal(observation[key], value)
    assert not np.array_equal(seen["objects"], kept["objects"])
    exact = Perception(PerceptionConfig(), seed=1).observe(observation)
    np.testing.assert_array_equal(exact["objects"], kept["objects"])  # exact perception changes nothing


@pytest.mark.parametrize("delay", [0, 1, 3])
def test_a_delay_returns_the_objects_of_that_many_calls_ago_and_the_first_at_the_start(delay):
    perception = Perception(delay_steps=delay, seed=0)
    for t, observation in enumerate(moving(8)):
        seen = perception.observe(observation)
        np.testing.assert_array_equal(seen["objects"][:, 0], max(t - delay, 0) + np.arange(3))
        np.testing.assert_array_equal(seen["robot"], observation["robot"])  # the robot knows where it is now
    perception.reset()  # a new episode starts with its own first observation
    np.testing.assert_array_equal(perception.observe(moving(5)[4])["objects"][:, 0], 4 + np.arange(3))


def test_an_occluded_object_is_a_nan_row_for_exactly_dropout_steps():
    perception = Perception(dropout=0.2, dropout_steps=4, seed=2)
    rows = np.stack([perception.observe(scene(20))["objects"] for _ in range(150)])  # (150, 20, 4)
    missing = np.isnan(rows).all(axis=2)
    assert np.array_equal(np.isnan(rows).any(axis=2), missing)  # whole rows, never part of one
    assert 0.05 < missing.mean() < 0.6
    for j in range(20):
        runs = nan_runs(missing[:, j])
        assert runs and all(r == 4 for r in runs[:-1]) and 1 <= runs[-1] <= 4  # the last may run past the end
    none = Perception(dropout=0.0, seed=2)
    assert not any(np.isnan(none.observe(scene(20))["objects"]).any() for _ in range(20))


def test_objects_that_appear_are_unseen_until_their_step_then_seen():
    perception = Perception(appear=0.25, appear_steps=10, seed=5)
    rows = np.stack([perception.observe(scene(20))["objects"] for _ in range(15)])
    missing = np.isnan(rows).all(axis=2)
    late = np.flatnonzero(missing[0])
    assert len(late) == 5  # a quarter of 20
    for j in range(20):
        first_seen = int(np.argmin(missing[:, j]))
        assert not missing[first_seen:, j].any()  # once in view, it stays (no occlusions here)
        assert first_seen <= 10 and (first_seen >= 1) == (j in late)


def test_a_cli_spec_is_parsed_and_a_bad_one_refused_in_one_line_naming_it():
    config = PerceptionConfig.parse("noise=0.005,tilt=1.5,delay=1,dropout=0.02,dropout_steps=5")
    assert config == PerceptionConfig(noise_pos=0.005, noise_tilt_deg=1.5, delay_steps=1, dropout=0.02, dropout_steps=5)
    assert PerceptionConfig.parse(" noise_pos = 0.002 , appear=0.1 ") == PerceptionConfig(noise_pos=0.002, appear=0.1)
    assert PerceptionConfig.parse("") == PerceptionConfig()
    assert PerceptionConfig(**config.to_dict()) == config
    for spec, named in [
        ("noise=0.005,blur=2", "'blur=2'"),
        ("noise", "'noise'"),
        ("delay=1.5", "delay='1.5' is not an integer"),
        ("noise=abc", "noise='abc' is not a number"),
        ("noise=-0.01", "PerceptionConfig.noise_pos=-0.01"),
        ("dropout=2", "PerceptionConfig.dropout=2.0"),
        ("noise=0.1,noise=0.2", "noise given twice"),
    ]:
        with pytest.raises(ValueError) as error:
            PerceptionConfig.parse(spec)
        message = str(error.value)
        assert named in message and "accepted keys: noise, tilt, delay, dropout, dropout_steps, appear" in message and "\n" not in message


def test_a_bad_setting_is_refused_by_name():
    with pytest.raises(ValueError, match="PerceptionConfig.dropout_steps=0"):
        PerceptionConfig(dropout_steps=0)
    with pytest.raises(ValueError, match="PerceptionConfig.noise_tilt_deg=nan"):
        PerceptionConfig(noise_tilt_deg=float("nan"))
    with pytest.raises(ValueError, match="unknown PerceptionConfig field"):
        Perception(blur=1.0)
    with pytest.raises(ValueError, match="objects has 4 rows; this episode's first had 5"):
        perception = Perception(seed=0)
        perception.observe(scene(5))
        perception.observe(scene(4))


MODEL = """
<mujoco>
  <worldbody>
    <geom type="plane" size="2 2 0.1"/>
    <body name="hand" pos="0 0 0.12"><geom type="sphere" size="0.02" contype="0" conaffinity="0"/></body>
    <body name="bottle_a" pos="0.6 0.2 0.1"><freejoint/><geom type="cylinder" size="0.05 0.1" mass="1.5"/></body>
    <body name="bottle_b" pos="0.6 -0.2 0.1"><freejoint/><geom type="cylinder" size="0.05 0.1" mass="1.5"/></body>
  </worldbody>
</mujoco>
"""


def test_a_mujoco_filter_sees_the_objects_through_its_perception():
    model = mujoco.MjModel.from_xml_string(MODEL)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    mf = MujocoSafetyFilter(DiscBarrier(), model, data, end_effector="hand", objects="bottle_", perception=Perception(dropout=1.0, dropout_steps=5, seed=0))
    with pytest.warns(InputWarning) as caught:  # called again at the same moment, too: no time for a move
        for _ in range(3):
            u, info = mf.filter(np.array([0.01, 0.0]))
    assert "none of the 2 objects has been seen" in str(caught[0].message)
    assert info["n_unseen"] == 2  # neither bottle has been seen through this camera
    np.testing.assert_array_equal(u, [0, 0])  # and with nothing seen, no move is judged safe
    assert not np.isnan(mf.observation()["objects"]).any()  # the world itself is as it is
    mf.reset()
    with pytest.warns(InputWarning):  # a new episode warns again
        _, info = mf.filter(np.array([0.01, 0.0]))
    assert info["n_unseen"] == 2


def test_the_gymnasium_wrapper_filters_on_what_its_perception_sees():
    env = SafetyFilterWrapper(gym.make("dcbf/Clutter-v0", n_objects=4), DiscBarrier(), perception=Perception(appear=1.0, appear_steps=3, seed=0))
    obs, _ = env.reset(seed=2)
    unseen = []
    with pytest.warns(InputWarning, match="none of the 4 objects"):  # the first call sees none of them
        for _ in range(5):
            obs, _, _, _, info = env.step(np.zeros(2))
            unseen.append(info["filter"]["n_unseen"])
            assert not np.isnan(obs["objects"]).any()  # the agent gets the env's own observation
    assert unseen[0] > 0 and unseen[-1] == 0  # every object comes into view by the third call
