"""Real checkpoints of a tiny barrier, fitted on the tiny dataset, and a published one."""

import lightning as L
import pytest

from dcbf_zoo.barriers import BarrierConfig
from dcbf_zoo.training import BarrierDataModule, BarrierModule
from dcbf_zoo.zoo import publish


def fit_checkpoint(dataset, folder, **trainer_settings):
    """Fit a tiny barrier with these Trainer settings and save its checkpoint; (path, module)."""
    L.seed_everything(0)
    dm = BarrierDataModule(dataset=str(dataset), history=6, batch_size=256, val_fraction=0.25)
    module = BarrierModule(BarrierConfig(history=6, lstm_hidden=8, robot_hidden=(8,), head_hidden=(16,)))
    settings = dict(accelerator="cpu", logger=False, default_root_dir=folder, enable_progress_bar=False, enable_model_summary=False)
    trainer = L.Trainer(**{**settings, **trainer_settings})
    trainer.fit(module, datamodule=dm)
    checkpoint = folder / "tiny.ckpt"
    trainer.save_checkpoint(checkpoint)
    return checkpoint, module


@pytest.fixture(scope="session")
def trained(template_dataset, tmp_path_factory):
    """A real checkpoint of a tiny barrier trained for two full epochs on the tiny dataset."""
    return fit_checkpoint(template_dataset, tmp_path_factory.mktemp("trained"), max_epochs=2)


@pytest.fixture(scope="session")
def fit(template_dataset, tmp_path_factory):
    """Fit a tiny barrier with the given Trainer settings: fit(**settings) -> (checkpoint, module)."""
    return lambda **settings: fit_checkpoint(template_dataset, tmp_path_factory.mktemp("fit"), **settings)


@pytest.fixture
def published(trained, tmp_path):
    checkpoint, module = trained
    folder = publish(checkpoint, "test-tiny", cards_dir=tmp_path / "cards", command="python recipes/train.py fit --config x.yaml")
    return folder, module
