"""Fine-tune a published barrier on several datasets together (issue 33.3: the household barrier).

The barrier's own data settings (history, perception noise, free-space margin) and input
statistics are kept (`training.finetune.fit_further`); the epoch with the best validation
balanced accuracy over the datasets' validation episodes is returned, ready for `dcbf publish`.

    python recipes/household_finetune.py --start mixed-canonical-refined \\
        --dataset datasets/mixed-6-sample runs/household --epochs 2 --out runs/household-mixed
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dcbf_zoo.training.finetune import FinetuneConfig, fit_further
from dcbf_zoo.zoo.reference import BarrierReference


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--start", required=True, help="the barrier to start from: a published name or folder, or a .ckpt")
    parser.add_argument("--dataset", nargs="+", required=True, help="dataset folders or names, trained on together (each at its newest version)")
    parser.add_argument("--epochs", type=int, default=2)
    parser.add_argument("--lr", type=float, default=5e-4)
    parser.add_argument("--sigma", type=float, default=0.01)
    parser.add_argument("--out", required=True, help="folder for the checkpoint and the per-epoch CSV")
    args = parser.parse_args()
    module, data = BarrierReference(args.start).trainable()
    settings = FinetuneConfig(epochs=args.epochs, lr=args.lr, sigma=args.sigma)
    best = fit_further(module, data, list(args.dataset), [None] * len(args.dataset), settings, Path(args.out))
    print(f"best checkpoint: {best}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
