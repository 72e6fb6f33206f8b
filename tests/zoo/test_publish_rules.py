"""Publish takes only checkpoints of full fits, and says in one line what it refuses and what it expected."""

import pytest
import torch

from dcbf_zoo.zoo import load_barrier, publish
from dcbf_zoo.zoo.publish import PublishError


def refusal(checkpoint, tmp_path, name="test-refused", **settings) -> str:
    with pytest.raises(PublishError) as refused:
        publish(checkpoint, name, cards_dir=tmp_path / "cards", **settings)
    message = str(refused.value)
    assert "\n" not in message and "expected" in message, message
    assert not (tmp_path / "cards" / name).exists()  # nothing written
    return message


def test_a_full_fit_records_how_it_ran_and_publishes(trained, tmp_path):
    checkpoint, _ = trained
    fit = torch.load(checkpoint, weights_only=True)["dcbf"]["fit"]
    assert fit == {"stage": "fit", "fast_dev_run": False, "limit_train_batches": 1.0, "limit_val_batches": 1.0, "max_epochs": 2, "sanity_checking": False}
    assert load_barrier(publish(checkpoint, "test-full", cards_dir=tmp_path)).record.name == "test-full"


def test_a_fast_dev_run_checkpoint_is_refused(fit, tmp_path):
    checkpoint, _ = fit(fast_dev_run=True)
    assert "fast_dev_run=True; expected a full fit (fast_dev_run off)" in refusal(checkpoint, tmp_path)


@pytest.mark.parametrize("limit", ["limit_train_batches", "limit_val_batches"])
def test_a_fit_over_limited_batches_is_refused(fit, tmp_path, limit):
    checkpoint, _ = fit(max_epochs=1, **{limit: 1})
    assert f"fitted with {limit}=1; expected a full fit ({limit}=1.0, every batch)" in refusal(checkpoint, tmp_path)


def test_a_checkpoint_that_does_not_record_its_fit_is_refused(trained, tmp_path):
    checkpoint, _ = trained
    older = torch.load(checkpoint, weights_only=True)
    del older["dcbf"]["fit"]  # as written before the record existed
    torch.save(older, tmp_path / "older.ckpt")
    assert "records no fit settings" in refusal(tmp_path / "older.ckpt", tmp_path)


def test_every_other_refusal_is_one_line_saying_what_was_expected(trained, tmp_path):
    checkpoint, _ = trained
    assert "barrier name 'Bad Name' is not a zoo name; expected" in refusal(checkpoint, tmp_path, name="Bad Name")
    assert "margin -0.1: expected a non-negative number" in refusal(checkpoint, tmp_path, margin=-0.1)
    assert "cannot be read (FileNotFoundError" in refusal(tmp_path / "missing.ckpt", tmp_path)
    (tmp_path / "garbage.ckpt").write_bytes(b"not a checkpoint")
    assert "garbage.ckpt: cannot be read" in refusal(tmp_path / "garbage.ckpt", tmp_path)
    torch.save({"state_dict": {}}, tmp_path / "other.ckpt")
    assert "not a checkpoint of dcbf_zoo's BarrierModule" in refusal(tmp_path / "other.ckpt", tmp_path)
    moved = torch.load(checkpoint, weights_only=True)
    moved["datamodule_hyper_parameters"]["dataset"] = str(tmp_path / "gone")  # the data was moved away
    torch.save(moved, tmp_path / "moved.ckpt")
    assert f"cannot be re-measured on {tmp_path / 'gone'}@base" in refusal(tmp_path / "moved.ckpt", tmp_path)
