"""`dcbf publish CHECKPOINT --name NAME`: a Lightning checkpoint becomes a published barrier.

The checkpoint is read with `torch.load(weights_only=True)` (no arbitrary objects), the barrier
is re-measured on its validation split, and `cards/NAME/model.safetensors` and
`cards/NAME/README.md` are written from one `BarrierRecord`, each to a temporary file first.
"""

from __future__ import annotations

import re
from dataclasses import replace
from pathlib import Path
from typing import Any

from dcbf_zoo._version import __version__
from dcbf_zoo.files import atomic_write_text, file_sha256
from dcbf_zoo.runtime.filter import FilterConfig
from dcbf_zoo.training.checkpoints import barrier_from_checkpoint, module_from_checkpoint, public, read_checkpoint
from dcbf_zoo.zoo.load import load_barrier, resolve
from dcbf_zoo.zoo.record import CARD, WEIGHTS, BarrierRecord

NAME = re.compile(r"^[a-z0-9][a-z0-9.\-_]{1,80}$")


def validate_checkpoint(checkpoint: dict[str, Any]) -> dict[str, float]:
    """Re-measure the checkpoint's barrier on the validation split of the data it was trained on."""
    import lightning as L

    from dcbf_zoo.training.datamodule import BarrierDataModule  # lightning: loaded when publishing

    module, data_hp = module_from_checkpoint(checkpoint)
    recorded = checkpoint["dcbf"]["data"]["dataset"]
    data_hp["version"] = recorded["version"]
    datamodule = BarrierDataModule(**data_hp)
    trainer = L.Trainer(accelerator="cpu", devices=1, logger=False, enable_progress_bar=False, enable_model_summary=False)
    datamodule.setup("validate")
    if datamodule.dataset_ref["checksum"] != recorded["checksum"]:
        raise ValueError(
            f"dataset {recorded['path']} version {recorded['version']} now has checksum {datamodule.dataset_ref['checksum']}, "
            f"but the barrier was trained on {recorded['checksum']}"
        )
    (metrics,) = trainer.validate(module, datamodule=datamodule, verbose=False)
    return {k.removeprefix("val/"): float(v) for k, v in metrics.items()}


def publish(
    checkpoint_path: str | Path,
    name: str,
    cards_dir: str | Path = "cards",
    command: str | None = None,
    summary: str = "",
    limitations: list[str] | None = None,
    extra_training: dict[str, Any] | None = None,
    results: list[dict[str, Any]] | None = None,
    figures: list[dict[str, str]] | None = None,
    margin: float = 0.0,
) -> Path:
    """Write `cards_dir/name/` from a checkpoint and return the folder."""
    if not NAME.match(name):
        raise ValueError(f"barrier name {name!r}: use lower-case letters, digits, '.', '-' or '_'")
    checkpoint = read_checkpoint(checkpoint_path)
    barrier = barrier_from_checkpoint(checkpoint)
    config = barrier.config
    metrics = validate_checkpoint(checkpoint)
    data = checkpoint["dcbf"]["data"]
    hyper = public(checkpoint["hyper_parameters"])
    training = {
        "command": command or f"python recipes/train.py fit --config <config>  # then: dcbf publish <ckpt> --name {name}",
        "hyperparameters": hyper,
        "data_hyperparameters": public(checkpoint["datamodule_hyper_parameters"]),
        "transitions": data["transitions"],
        "epochs": int(checkpoint["epoch"]) + 1,
        "train_samples": data["train_samples"],
        "val_samples": data["val_samples"],
        **_throughput(checkpoint["dcbf"].get("throughput", {})),
        **(extra_training or {}),
    }
    record = BarrierRecord(
        name=name,
        config=config.to_dict(),
        dataset={k: data["dataset"][k] for k in ("name", "path", "version", "checksum")},
        training=training,
        metrics=metrics,
        parameters=barrier.num_parameters(),
        code_version=__version__,
        summary=summary,
        limitations=list(limitations or []),
        results=list(results or []),
        figures=list(figures or []),
        filter_defaults=FilterConfig(margin=float(margin)).to_card(),
    )
    return write_published(barrier, record, Path(cards_dir) / name)


def _throughput(values: dict[str, Any]) -> dict[str, Any]:
    """Training wall time and samples per second (one process, training epochs only)."""
    seconds, samples = values.get("train_seconds", 0.0), values.get("train_samples", 0)
    if not seconds:
        return {}
    return {"wall_time_s": round(seconds, 1), "samples_per_s": round(samples / seconds)}


def rewrite_record(name: str, cards_dir: str | Path | None = None, **changes: Any) -> Path:
    """Rewrite a published barrier's card and metadata with some record fields changed (weights unchanged)."""
    barrier = load_barrier(name, cards_dir)
    return write_published(barrier, replace(barrier.record, **changes), resolve(name, cards_dir))


def write_published(barrier, record: BarrierRecord, folder: Path) -> Path:
    """Weights then card, each written to a temporary name and renamed into place."""
    from safetensors.torch import save_file

    folder.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().contiguous().clone() for k, v in barrier.state_dict().items()}
    tmp = folder / f".{WEIGHTS}.tmp"
    save_file(tensors, str(tmp), metadata=record.metadata())
    tmp.chmod(0o644)  # safetensors writes owner-only files; published weights are for everyone
    tmp.replace(folder / WEIGHTS)
    atomic_write_text(folder / CARD, record.card(file_sha256(folder / WEIGHTS)))
    return folder
