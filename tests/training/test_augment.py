"""Training batches seen through perception and turned: what changes and what must not."""

import math

import numpy as np
import pytest

from dcbf_zoo.data import TransitionConfig, build_transitions, open_dataset
from dcbf_zoo.training.augment import Perturbation, noisy_history, turned
from dcbf_zoo.training.datamodule import BarrierDataModule


@pytest.fixture(scope="module")
def transitions():
    return build_transitions(open_dataset("datasets/mixed-6-sample"), TransitionConfig(history=10))


def test_a_noisy_history_is_recentred_on_its_own_noisy_oldest_state_and_the_robot_moves_with_it(transitions):
    w = transitions.windows(np.arange(256))
    rng = np.random.default_rng(0)
    noisy, shift = noisy_history(w["history"], np.full(256, 0.005), np.full(256, math.radians(1.5)), rng)
    assert np.all(noisy[:, 0, :2] == 0)  # object-centric again
    assert np.all(noisy[..., 3] >= 0)  # a tilt stays a magnitude
    spread = (noisy[:, 1:, :2] - w["history"][:, 1:, :2] + shift[:, None]).std()
    assert 0.004 < spread < 0.006  # the noise asked for, on every step but the oldest (which sets the frame)


def test_a_delayed_window_is_the_history_of_an_earlier_step_and_keeps_its_label_and_robot(transitions):
    which = np.arange(100, 164)
    now, late = transitions.windows(which), transitions.windows(which, delay=np.ones(64, int))
    assert np.array_equal(now["label"], late["label"])
    earlier = transitions.windows(which - 1)
    same_episode = transitions.index.start_row[which] <= transitions.index.track_row[which] - 1
    assert np.allclose(late["history"][same_episode], earlier["history"][same_episode])


def test_turning_a_batch_keeps_every_distance_and_mirrors_half(transitions):
    w = transitions.windows(np.arange(512))
    rng = np.random.default_rng(1)
    mirror = rng.random(512) < 0.5
    out = turned(w, rng.uniform(0, 2 * np.pi, 512), mirror)
    for key in ("robot", "reference", "next_robot"):
        assert np.allclose(np.linalg.norm(out[key], axis=1), np.linalg.norm(w[key], axis=1), atol=1e-6)
    cross = lambda a, b: a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]  # noqa: E731 - its sign flips under a mirror only
    c0, c1 = cross(w["robot"], w["reference"]), cross(out["robot"], out["reference"])
    big = np.abs(c0) > 1e-4
    assert np.all(np.sign(c1[big]) == np.where(mirror[big], -1, 1) * np.sign(c0[big]))
    assert np.array_equal(out["history"][..., 2:], w["history"][..., 2:])  # heights and tilts untouched


def test_the_datamodule_perturbs_training_batches_only_and_records_what_it_showed():
    dm = BarrierDataModule("datasets/mixed-6-sample", noise_pos=0.005, noise_tilt_deg=1.5, delay_steps=1, batch_size=256)
    dm.setup()
    exact = BarrierDataModule("datasets/mixed-6-sample", batch_size=256)
    exact.setup()
    a, b = dm.train_batches[0], exact.train_batches[0]
    assert np.array_equal(a["label"].numpy(), b["label"].numpy())  # labels stay the true physics
    assert not np.allclose(a["history"].numpy(), b["history"].numpy())
    val = next(iter(dm.val_dataloader()))
    val_exact = next(iter(exact.val_dataloader()))
    assert np.array_equal(val["history"].numpy(), val_exact["history"].numpy())  # validation reads exact states
    assert dm.record()["perception"] == {"noise_pos": 0.005, "noise_tilt_deg": 1.5, "delay_steps": 1, "fraction": 0.5, "turn": False}
    assert "perception" not in exact.record()
    again = BarrierDataModule("datasets/mixed-6-sample", noise_pos=0.005, noise_tilt_deg=1.5, delay_steps=1, batch_size=256)
    again.setup()
    assert np.array_equal(again.train_batches[0]["history"].numpy(), a["history"].numpy())  # seeded


def test_bad_perturbations_name_the_field():
    with pytest.raises(ValueError, match="noise_pos"):
        Perturbation(noise_pos=-1)
    with pytest.raises(ValueError, match="delay_steps"):
        Perturbation(delay_steps=1.5)
