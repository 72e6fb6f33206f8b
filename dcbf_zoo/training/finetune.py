"""Fine-tuning a trained barrier further on another dataset version (a refinement round's).

The barrier's input statistics are frozen (`fit_normalisation=False`), so its frame never
shifts between rounds; the epoch with the best validation balanced accuracy is kept. Lightning
loads when `fit_further` runs, so importing this module stays cheap.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any


@dataclass(frozen=True)
class FinetuneConfig:
    epochs: int = 3
    """Fine-tuning epochs per round; the epoch with the best validation balanced accuracy is kept."""
    lr: float = 5e-4
    """Learning rate of the fine-tuning."""
    sigma: float = 0.01
    """Robustness margin of the decrease loss L_d (paper Sec. V-B)."""
    batch_size: int = 1024
    """Samples per batch."""


def fit_further(module, data_hparams: dict[str, Any], dataset, version, settings: FinetuneConfig, out: Path) -> str:
    """Fit a copy of `module` (a BarrierModule) further on `dataset@version`, reading it as
    `data_hparams` (the module's own data settings) say; returns the best epoch's checkpoint.
    Run it on one torch thread for the same weights on any machine."""
    import lightning as L

    from dcbf_zoo.training.datamodule import BarrierDataModule
    from dcbf_zoo.training.module import BarrierModule

    hp = {k: v for k, v in module.hparams.items() if not k.startswith("_")}
    hp.update(lr=settings.lr, sigma=settings.sigma, fit_normalisation=False)
    tuned = BarrierModule(**hp)
    tuned.load_state_dict(module.state_dict())
    datamodule = BarrierDataModule(**{**data_hparams, "dataset": dataset, "version": version, "batch_size": settings.batch_size})
    L.seed_everything(0)
    best = L.pytorch.callbacks.ModelCheckpoint(dirpath=str(out), filename="finetuned", monitor="val/balanced_acc", mode="max")
    trainer = L.Trainer(
        max_epochs=settings.epochs,
        accelerator="cpu",
        devices=1,
        default_root_dir=str(out),
        logger=L.pytorch.loggers.CSVLogger(str(out), name="finetune"),
        callbacks=[best],
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    trainer.fit(tuned, datamodule=datamodule)
    return best.best_model_path  # the epoch with the best validation balanced accuracy
