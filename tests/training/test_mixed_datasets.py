"""Training on several datasets at once: ours plus one imported from a steps table."""

from __future__ import annotations

import subprocess

import lightning as L
import numpy as np
import pytest
import torch
import yaml

from factories import recipe_args

from dcbf_zoo.barriers import BarrierConfig
from dcbf_zoo.data import build_transitions, open_dataset
from dcbf_zoo.data.importing import import_steps
from dcbf_zoo.data.steps import write_steps
from dcbf_zoo.training import BarrierDataModule, BarrierModule
from dcbf_zoo.training.datamodule import dataset_sources
from dcbf_zoo.zoo import load_barrier, publish


@pytest.fixture
def imported(template_dataset, tmp_path):
    """The tiny dataset's episodes exported as a steps table and imported as a dataset of their own."""
    written, _ = write_steps(open_dataset(template_dataset), tmp_path / "steps", parquet=True)
    import_steps(written, tmp_path / "theirs", name="theirs", license="cc-by-4.0", source="the tiny dataset, exported")
    return tmp_path / "theirs"


def test_data_configs_name_one_dataset_or_several_with_a_version_each():
    assert dataset_sources("a", None) == [("a", None)]
    assert dataset_sources(["a", "b"], ["base", None]) == [("a", "base"), ("b", None)]
    with pytest.raises(ValueError, match="2 versions for 3 datasets"):
        dataset_sources(["a", "b", "c"], ["base", None])
    with pytest.raises(ValueError, match="expected a list of one version per dataset"):
        dataset_sources(["a", "b"], "base")


def test_a_mix_holds_every_sample_of_each_and_splits_each_by_its_own_episodes(dataset, imported):
    mixed = BarrierDataModule(dataset=[str(dataset), str(imported)], history=6, val_fraction=0.25)
    mixed.setup("fit")
    alone = [build_transitions(open_dataset(d), mixed.transitions.config) for d in (dataset, imported)]
    assert len(mixed.transitions) == sum(len(t) for t in alone)
    # the imported copy's samples are the original's: the mix is the same samples twice over
    half = len(alone[0])
    w = mixed.transitions.windows(np.arange(len(mixed.transitions)))
    assert all(np.array_equal(v[:half], v[half:]) for v in w.values())
    assert set(mixed.train_idx) | set(mixed.val_idx) == set(range(len(mixed.transitions)))
    assert [r["name"] for r in mixed.record()["datasets"]] == ["tiny", "theirs"]


def test_a_barrier_fitted_on_ours_plus_an_imported_dataset_lists_both_on_its_card(dataset, imported, tmp_path):
    L.seed_everything(0)
    dm = BarrierDataModule(dataset=[str(dataset), str(imported)], history=6, batch_size=256, val_fraction=0.25)
    module = BarrierModule(BarrierConfig(history=6, lstm_hidden=8, robot_hidden=(8,), head_hidden=(16,)))
    trainer = L.Trainer(max_epochs=1, accelerator="cpu", logger=False, default_root_dir=tmp_path, enable_progress_bar=False, enable_model_summary=False)
    trainer.fit(module, datamodule=dm)
    trainer.save_checkpoint(tmp_path / "mixed.ckpt")
    folder = publish(tmp_path / "mixed.ckpt", "test-mixed", cards_dir=tmp_path / "cards")
    card = (folder / "README.md").read_text()
    front = yaml.safe_load(card.split("---")[1])
    assert front["datasets"] == ["tiny", "theirs"]
    assert [d["name"] for d in front["dcbf"]["datasets"]] == ["tiny", "theirs"]
    assert "Data: `tiny` version `base`" in card and "; `theirs` version `base`" in card
    barrier = load_barrier(folder)
    assert [d["version"] for d in barrier.record.datasets] == ["base", "base"]
    assert barrier.record.registry_entry()["dataset"] == "tiny@base + theirs@base"


def test_the_recipe_trains_on_a_list_of_datasets(dataset, imported, tmp_path):
    args = recipe_args(tmp_path, f"[{dataset}, {imported}]", "--data.version=[base, null]", "--trainer.fast_dev_run=true")
    result = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]


def test_the_recipe_trains_on_an_imported_dataset_alone(imported, tmp_path):
    args = recipe_args(tmp_path, str(imported), "--trainer.max_epochs=1")
    result = subprocess.run(args, capture_output=True, text=True, cwd=tmp_path, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    checkpoint = next((tmp_path / "runs").rglob("last.ckpt"))
    assert torch.load(checkpoint, weights_only=True)["dcbf"]["data"]["dataset"]["name"] == "theirs"
