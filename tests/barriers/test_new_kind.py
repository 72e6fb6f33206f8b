"""A new barrier kind is one file and one registration: this module defines one (a two-layer MLP
over the flattened history), and the house's own path trains it (BarrierModule on the tiny
dataset), publishes it, loads it by the type its record carries and filters with it."""

import shutil
from dataclasses import asdict, dataclass

import lightning as L
import numpy as np
import pytest
import torch
from torch import nn

from dcbf_zoo.barriers import BarrierConfig, barrier_config, barrier_types, build_barrier, register_barrier
from dcbf_zoo.configs import from_known_fields
from dcbf_zoo.runtime import SafetyFilter
from dcbf_zoo.training import BarrierDataModule, BarrierModule
from dcbf_zoo.zoo import load_barrier, publish
from dcbf_zoo.zoo.load import BarrierLoadError
from dcbf_zoo.zoo.publish import rewrite_record

KIND = "test-flat-mlp"


@dataclass(frozen=True)
class FlatMLPConfig:
    history: int = 6
    hidden: int = 16
    type: str = KIND

    @property
    def uses_geometry(self) -> bool:
        return False

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, values: dict) -> "FlatMLPConfig":
        return from_known_fields(cls, values)


@register_barrier(KIND, config=FlatMLPConfig)
class FlatMLPBarrier(nn.Module):
    """B = MLP([history (T * 4), robot (2)]): the encoding is the flattened history itself."""

    def __init__(self, config: FlatMLPConfig) -> None:
        super().__init__()
        self.config = config
        self.net = nn.Sequential(nn.Linear(4 * config.history + 2, config.hidden), nn.SiLU(), nn.Linear(config.hidden, 1))

    def encode(self, history: torch.Tensor, geometry: torch.Tensor | None = None) -> torch.Tensor:
        return history.reshape(len(history), -1)

    def score(self, encoding: torch.Tensor, robot: torch.Tensor) -> torch.Tensor:
        if robot.dim() == 3:
            encoding = encoding.unsqueeze(1).expand(-1, robot.shape[1], -1)
        return self.net(torch.cat([encoding, robot], dim=-1)).squeeze(-1)

    def forward(self, robot: torch.Tensor, history: torch.Tensor, geometry: torch.Tensor | None = None) -> torch.Tensor:
        return self.score(self.encode(history, geometry), robot)


@pytest.fixture(scope="module")
def published(template_dataset, tmp_path_factory):
    """The new kind, fitted for a full epoch on the tiny dataset and published: its folder."""
    folder = tmp_path_factory.mktemp("flat-mlp")
    L.seed_everything(0)
    dm = BarrierDataModule(dataset=str(template_dataset), history=6, batch_size=256, val_fraction=0.25)
    module = BarrierModule(barrier=FlatMLPConfig(history=6), lr=3e-3)
    trainer = L.Trainer(max_epochs=1, accelerator="cpu", logger=False, default_root_dir=folder, enable_progress_bar=False, enable_model_summary=False)
    trainer.fit(module, datamodule=dm)
    trainer.save_checkpoint(folder / "flat.ckpt")
    return publish(folder / "flat.ckpt", "test-flat-mlp", cards_dir=folder / "cards")


def test_a_new_kind_trains_publishes_loads_by_its_type_and_filters(published):
    barrier = load_barrier(published)
    assert isinstance(barrier, FlatMLPBarrier) and barrier.config == FlatMLPConfig(history=6)
    assert barrier.record.config == {"history": 6, "hidden": 16, "type": KIND}
    assert barrier.record.parameters == sum(p.numel() for p in barrier.parameters())
    assert KIND in barrier_types()

    safety = SafetyFilter(barrier)
    objects = np.array([[0.05, 0.0, 0.05, 0.0], [-0.2, 0.1, 0.05, 0.0]])
    u, info = safety.step([0.0, 0.0], objects, [0.01, 0.0])
    assert u.shape == (2,) and np.all(np.isfinite(u)) and np.linalg.norm(u) <= safety.config.max_step + 1e-12
    assert info["untrusted"] is None and info["n_objects_evaluated"] >= 1 and np.isfinite(info["b_global"])


def test_configs_are_built_by_the_type_they_carry_and_old_dicts_read_as_the_paper_kind():
    old = BarrierConfig(history=7, lstm_hidden=8).to_dict()
    assert "type" not in old  # written back as records without a type were written
    assert barrier_config(old) == BarrierConfig(history=7, lstm_hidden=8)
    assert barrier_config({**old, "type": "dcbf-lstm"}) == BarrierConfig(history=7, lstm_hidden=8)
    assert type(build_barrier(old)).__name__ == "DenseContactBarrier"
    assert isinstance(build_barrier({"type": KIND, "history": 3}), FlatMLPBarrier)
    with pytest.raises(ValueError, match=r"unknown barrier type 'no-such-kind'; expected one of \[.*'dcbf-lstm'"):
        barrier_config({"type": "no-such-kind"})
    with pytest.raises(ValueError, match="BarrierConfig.type='test-flat-mlp'"):
        BarrierConfig(type=KIND)


def test_a_kind_is_registered_once_and_under_its_config_type():
    with pytest.raises(ValueError, match="already"):
        register_barrier(KIND, config=FlatMLPConfig)(type("Other", (nn.Module,), {}))
    with pytest.raises(ValueError, match="expected 'other-name'"):
        register_barrier("other-name", config=FlatMLPConfig)


def test_a_record_of_a_kind_this_install_lacks_is_refused_naming_the_kinds_it_has(published, tmp_path):
    shutil.copytree(published, tmp_path / "cards" / published.name)
    folder = rewrite_record(published.name, tmp_path / "cards", config={"type": "not-installed", "history": 6})
    with pytest.raises(BarrierLoadError, match=r"unknown barrier type 'not-installed'; expected one of \[.*'dcbf-lstm'"):
        load_barrier(folder)
