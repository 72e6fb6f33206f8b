"""Which geometry inputs a barrier should read (issue 33.3): train the same small barrier on the
same data with and without each candidate input, and compare them on the validation episodes.

The base reads `features.GEOMETRY` (x, y, dz, tilt, radius, height, push); each variant adds one
of `features.EXTRA` (mass, extent along the push, centre-of-mass height), or all three. Every
variant sees the same split (by episode, `val_fraction`), the same batches in the same order and
the same number of steps; only its inputs differ. The extras are computed once and cached.

    python recipes/geometry_inputs.py --dataset runs/household --out runs/geometry-inputs --seeds 0 1

writes one JSON line per (variant, seed) to OUT/results.jsonl: validation balanced accuracy, the
false-safe rate (unsafe samples given B >= 0), the false-unsafe rate, and the same on the
validation samples of thin objects (footprint extent along the push under 0.6 of the radius).
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import lightning as L
import numpy as np
import torch

from dcbf_zoo.barriers.configuration_dcbf import BarrierConfig
from dcbf_zoo.barriers.features import GEOMETRY
from dcbf_zoo.training import BarrierDataModule, BarrierModule
from dcbf_zoo.training.geometry_inputs import ExtendedTransitionSet, version_extras

VARIANTS = {
    "base": GEOMETRY,
    "+mass": (*GEOMETRY, "mass"),
    "+extent": (*GEOMETRY, "extent"),
    "+com": (*GEOMETRY, "com"),
    "+all": (*GEOMETRY, "mass", "extent", "com"),
}
THIN = 0.6
"""A sample is of a thin object when its footprint extent along the push is under this fraction of its radius."""


def data(dataset: str, cache: Path, seed: int) -> BarrierDataModule:
    """The datamodule over `dataset` (newest version) with the extras attached, from `cache` when there."""
    dm = BarrierDataModule(dataset=dataset, history=10, free_space_keep=0.1, val_fraction=0.15, batch_size=1024, seed=seed)
    dm.setup()
    if cache.exists():
        extras = np.load(cache)
    else:
        extras = np.concatenate([version_extras(v) for v in dm.versions])
        np.save(cache, extras)
    dm.transitions = ExtendedTransitionSet(dm.transitions, extras)
    dm.train_batches.transitions = dm.transitions
    return dm


@torch.no_grad()
def evaluate(module: BarrierModule, dm: BarrierDataModule) -> dict[str, float]:
    """Sign figures of the barrier on the validation split: overall and on thin objects."""
    module.eval()
    b, label, thin = [], [], []
    for start in range(0, len(dm.val_idx), 8192):
        w = dm.transitions.windows(dm.val_idx[start : start + 8192])
        t = {k: torch.from_numpy(v) for k, v in w.items()}
        b.append(module.barrier(t["robot"], t["history"], t["geometry"], t["reference"]).numpy())
        label.append(w["label"].astype(bool))
        thin.append(w["geometry"][:, 4] < THIN * w["geometry"][:, 0])
    b, unsafe, thin = np.concatenate(b), np.concatenate(label), np.concatenate(thin)
    return {**rates(b, unsafe, ""), **rates(b[thin], unsafe[thin], "thin_")}


def rates(b: np.ndarray, unsafe: np.ndarray, prefix: str) -> dict[str, float]:
    """Balanced accuracy, false-safe and false-unsafe rates of values `b` against labels `unsafe`."""
    false_safe = float(np.mean(b[unsafe] >= 0)) if unsafe.any() else float("nan")
    false_unsafe = float(np.mean(b[~unsafe] < 0)) if (~unsafe).any() else float("nan")
    return {
        f"{prefix}balanced_acc": 1 - 0.5 * (false_safe + false_unsafe),
        f"{prefix}false_safe": false_safe,
        f"{prefix}false_unsafe": false_unsafe,
        f"{prefix}n_unsafe": int(unsafe.sum()),
        f"{prefix}n": int(len(unsafe)),
    }


def train(name: str, dm: BarrierDataModule, seed: int, steps: int, epochs: int) -> dict:
    """Fit variant `name` for `epochs` epochs of `steps` batches; its validation figures."""
    L.seed_everything(seed, workers=True)
    config = BarrierConfig(history=10, object_features=VARIANTS[name], frame="canonical", lstm_hidden=32, robot_hidden=(32, 32), head_hidden=(64, 32))
    module = BarrierModule(config, sigma=0.01, lr=2e-3, free_margin=0.2)
    trainer = L.Trainer(
        accelerator="cpu", max_epochs=epochs, limit_train_batches=steps, limit_val_batches=0, logger=False,
        enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False,
    )
    start = time.time()
    trainer.fit(module, datamodule=dm)
    return {"variant": name, "seed": seed, "steps": steps * epochs, "seconds": round(time.time() - start), **evaluate(module, dm)}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", required=True)
    parser.add_argument("--out", required=True)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--steps", type=int, default=150, help="batches per epoch")
    parser.add_argument("--epochs", type=int, default=4)
    args = parser.parse_args()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    dm = data(args.dataset, out / "extras.npy", seed=0)  # one split for every seed: the seeds vary the training
    for seed in args.seeds:
        for name in args.variants:
            row = train(name, dm, seed, args.steps, args.epochs)
            print(json.dumps(row), flush=True)
            with open(out / "results.jsonl", "a") as f:
                f.write(json.dumps(row) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
