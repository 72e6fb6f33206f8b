"""The `dcbf` command."""

from __future__ import annotations

import argparse
import sys

from dcbf_zoo.cli.commands import COMMANDS
from dcbf_zoo.data.format import DatasetError


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dcbf", description="Dense Contact Barrier Functions: datasets, barriers, filters.")
    commands = parser.add_subparsers(dest="command", required=True)
    for add in COMMANDS:
        add(commands)
    return parser


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        return args.run(args)
    except (ValueError, DatasetError) as error:  # bad settings or data: one clear line, no traceback
        print(f"dcbf {args.command}: error: {error}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
