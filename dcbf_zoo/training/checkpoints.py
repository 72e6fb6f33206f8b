"""Reading the recipe's Lightning checkpoints: plain tensors and types only (weights_only=True).

A checkpoint is a pickle, so only these functions open one, and only as an input to
publishing, refinement and fine-tuning; published barriers are loaded from safetensors.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from dcbf_zoo.barriers import build_barrier


def read_checkpoint(path: str | Path) -> dict[str, Any]:
    import torch

    checkpoint = torch.load(str(path), map_location="cpu", weights_only=True)
    if "dcbf" not in checkpoint or "state_dict" not in checkpoint:
        raise ValueError(f"{path}: not a checkpoint of dcbf_zoo's BarrierModule (no 'dcbf' record)")
    return checkpoint


def public(hyperparameters: dict[str, Any]) -> dict[str, Any]:
    """Saved hyperparameters without Lightning's private entries (such as `_instantiator`)."""
    return {k: v for k, v in hyperparameters.items() if not k.startswith("_")}


def module_from_checkpoint(checkpoint: dict[str, Any]):
    """The BarrierModule with its weights, and the data module's saved settings."""
    from dcbf_zoo.training.module import BarrierModule  # lightning: loaded when a checkpoint is

    module = BarrierModule(**public(checkpoint["hyper_parameters"]))
    module.load_state_dict(checkpoint["state_dict"])
    return module, public(checkpoint["datamodule_hyper_parameters"])


def barrier_from_checkpoint(checkpoint: dict[str, Any]):
    """The bare barrier of a checkpoint (of the kind its config names), in eval mode."""
    barrier = build_barrier(checkpoint["dcbf"]["barrier_config"])
    prefix = "barrier."
    barrier.load_state_dict({k[len(prefix) :]: v for k, v in checkpoint["state_dict"].items() if k.startswith(prefix)})
    return barrier.eval()
