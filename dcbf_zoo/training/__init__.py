"""Lightning training of barriers: the LightningModule and the LightningDataModule.

Both import Lightning, so they load on first use; `training.checkpoints` stays light.
"""

__all__ = ["BarrierDataModule", "BarrierModule"]


def __getattr__(name: str):
    if name == "BarrierModule":
        from dcbf_zoo.training.module import BarrierModule

        return BarrierModule
    if name == "BarrierDataModule":
        from dcbf_zoo.training.datamodule import BarrierDataModule

        return BarrierDataModule
    raise AttributeError(f"module 'dcbf_zoo.training' has no attribute {name!r}")
