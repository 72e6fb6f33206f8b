"""Sign figures of published barriers on the validation episodes of several datasets, split as a
fine-tune over those datasets together splits them (the first barrier's data settings).

    python recipes/compare_barriers.py --barrier mixed-canonical-refined household-mixed \\
        --dataset datasets/mixed-6-sample runs/household

prints, per barrier and dataset, the balanced accuracy, the false-safe rate (unsafe samples with
B >= 0) and the false-unsafe rate, without perception noise, as a Markdown table.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from dcbf_zoo.training import BarrierDataModule
from dcbf_zoo.zoo.reference import BarrierReference


def validation_data(reference: str, datasets: list[str]) -> tuple[BarrierDataModule, np.ndarray]:
    """The datamodule over `datasets` with `reference`'s data settings (no perception noise), and
    (B,) the dataset each validation sample comes from."""
    _, hp = BarrierReference(reference).trainable()
    keep = {k: v for k, v in hp.items() if k in ("history", "free_space_keep", "val_fraction", "seed")}
    dm = BarrierDataModule(dataset=datasets, version=[None] * len(datasets), **keep)
    dm.setup()
    bounds = np.cumsum([len(open_set.tracks) for open_set in _sets(dm, datasets)])
    return dm, np.searchsorted(bounds, dm.transitions.index.track_row[dm.val_idx], side="right")


def _sets(dm: BarrierDataModule, datasets: list[str]):
    """Each dataset's own transitions, cut as the datamodule cut them (for their track counts)."""
    from dcbf_zoo.data.transitions import build_transitions

    return [build_transitions(v, dm.transitions.config) for v in dm.versions]


@torch.no_grad()
def values(reference: str, dm: BarrierDataModule) -> tuple[np.ndarray, np.ndarray]:
    """B and the unsafe labels of every validation sample under barrier `reference`."""
    module, _ = BarrierReference(reference).trainable()
    module.eval()
    b, unsafe = [], []
    for start in range(0, len(dm.val_idx), 8192):
        w = {k: torch.from_numpy(v) for k, v in dm.transitions.windows(dm.val_idx[start : start + 8192]).items()}
        b.append(module.barrier(w["robot"], w["history"], w["geometry"], w["reference"]).numpy())
        unsafe.append(w["label"].numpy().astype(bool))
    return np.concatenate(b), np.concatenate(unsafe)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--barrier", nargs="+", required=True)
    parser.add_argument("--dataset", nargs="+", required=True)
    args = parser.parse_args()
    dm, source = validation_data(args.barrier[0], args.dataset)
    print("| barrier | dataset | val samples (unsafe) | balanced accuracy | false safe | false unsafe |\n|---|---|---|---|---|---|")
    for name in args.barrier:
        b, unsafe = values(name, dm)
        for k, dataset in enumerate(args.dataset):
            mine, bad = source == k, unsafe[source == k]
            fs, fu = float(np.mean(b[mine][bad] >= 0)), float(np.mean(b[mine][~bad] < 0))
            print(f"| {name} | {dataset} | {int(mine.sum())} ({int(bad.sum())}) | {1 - (fs + fu) / 2:.4f} | {fs:.4f} | {fu:.4f} |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
