"""Lightning training of barriers: the LightningModule and the LightningDataModule."""

from dcbf_zoo.training.datamodule import BarrierDataModule
from dcbf_zoo.training.module import BarrierModule

__all__ = ["BarrierDataModule", "BarrierModule"]
