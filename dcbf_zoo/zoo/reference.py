"""One answer to "which barrier does this reference name?": a training checkpoint or a published barrier.

A reference ending in `.ckpt` is a Lightning checkpoint of `recipes/train.py` (read with
`torch.load(weights_only=True)`, as an input to refinement and fine-tuning only); anything
else is a published barrier, by zoo name or folder (`load_barrier`, safetensors, no pickle).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dcbf_zoo.files import file_sha256
from dcbf_zoo.training.checkpoints import barrier_from_checkpoint, module_from_checkpoint, read_checkpoint
from dcbf_zoo.zoo.load import load_barrier, resolve
from dcbf_zoo.zoo.record import WEIGHTS


@dataclass(frozen=True)
class BarrierReference:
    reference: str
    """A published barrier's name or folder, or a training checkpoint (.ckpt)."""

    @property
    def is_checkpoint(self) -> bool:
        return Path(self.reference).suffix == ".ckpt"

    def barrier(self):
        """The bare DenseContactBarrier, in eval mode."""
        if self.is_checkpoint:
            return barrier_from_checkpoint(read_checkpoint(self.reference))
        return load_barrier(self.reference)

    def producer(self, barrier=None) -> dict[str, Any]:
        """What a dataset delta records of the barrier that made it: name, checksum (and checkpoint path)."""
        if self.is_checkpoint:
            path = Path(self.reference)
            return {"name": path.name, "checkpoint": str(path), "checksum": file_sha256(path)}
        name = (barrier if barrier is not None else load_barrier(self.reference)).record.name
        return {"name": name, "checksum": file_sha256(resolve(self.reference) / WEIGHTS)}

    def trainable(self) -> tuple[Any, dict[str, Any]]:
        """A BarrierModule holding the barrier's weights, and the data module settings it was trained with."""
        if self.is_checkpoint:
            return module_from_checkpoint(read_checkpoint(self.reference))
        from dcbf_zoo.training.module import BarrierModule  # lightning: loaded when fine-tuning

        barrier = load_barrier(self.reference)
        training = barrier.record.training
        module = BarrierModule(**training["hyperparameters"])
        module.barrier.load_state_dict(barrier.state_dict())
        data = dict(training.get("data_hyperparameters", {}))
        data.setdefault("history", barrier.config.history)
        data.setdefault("free_space_keep", training["transitions"]["free_space_keep"])
        data.setdefault("seed", training["transitions"]["seed"])
        return module, data

    def dataset_version(self) -> str:
        """The dataset version the barrier was trained on."""
        if self.is_checkpoint:
            return read_checkpoint(self.reference)["dcbf"]["data"]["dataset"]["version"]
        return load_barrier(self.reference).record.dataset["version"]
