"""The `dcbf` command."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _demo(args: argparse.Namespace) -> int:
    from dcbf_zoo.evaluation.demo import format_table, plot_demo, run_demo
    from dcbf_zoo.sim.config import SceneConfig

    config = SceneConfig(n_objects=args.objects)
    print(f"dcbf demo: {args.objects} bottles, seed {args.seed}", flush=True)
    rows = run_demo(config, args.seed, tuple(args.controllers))
    print(format_table(rows))
    out = plot_demo(rows, config, Path(args.out))
    print(f"picture: {out}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    from dcbf_zoo.control.baselines import CONTROLLERS

    parser = argparse.ArgumentParser(prog="dcbf", description="Dense Contact Barrier Functions: datasets, barriers, filters.")
    commands = parser.add_subparsers(dest="command", required=True)
    demo = commands.add_parser("demo", help="run the controllers on one seeded clutter task; print a table, draw a PNG")
    demo.add_argument("--objects", type=int, default=40, help="number of bottles (default 40)")
    demo.add_argument("--seed", type=int, default=3, help="task seed (default 3)")
    demo.add_argument("--out", default="demo.png", help="where to write the picture (default demo.png)")
    demo.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS, help="which controllers to run")
    demo.set_defaults(run=_demo)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except ValueError as error:  # bad settings: one clear line, no traceback
        print(f"dcbf {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
