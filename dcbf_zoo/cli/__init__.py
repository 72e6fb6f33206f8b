"""The `dcbf` command.

One rule for every subcommand: an error is one line on stderr, `dcbf <command>: error: <what was
wrong and what was expected>`, exit code 2 (a failed check such as `dcbf dataset validate` exits
1 on its own); Ctrl-C is one line saying what was kept, exit code 130. `dcbf --debug <command>`
lets the exception through instead, traceback and all.
"""

from __future__ import annotations

import argparse
import sys

INTERRUPTED = 130
"""The shell's code for a process ended by SIGINT (128 + 2)."""
LOADING_INTERRUPTED = "dcbf: interrupted; stopped before starting, nothing written"

# The console script imports this module before `main` runs, and the commands (numpy, zarr,
# mujoco behind them) take most of a second to load: Ctrl-C then is the same one line.
try:
    from dcbf_zoo.cli.commands import COMMANDS
    from dcbf_zoo.data.format import DatasetError
    from dcbf_zoo.jobs import WorkerLost
except KeyboardInterrupt:
    print(LOADING_INTERRUPTED, file=sys.stderr)
    raise SystemExit(INTERRUPTED) from None


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a bad option is reported like every other error: one line, exit 2 (`--help`
    still shows the usage)."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message}\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(prog="dcbf", description="Dense Contact Barrier Functions: datasets, barriers, filters.")
    parser.add_argument("--debug", action="store_true", help="on an error, raise it with its traceback instead of one line")
    commands = parser.add_subparsers(dest="command", required=True)  # subparsers are OneLineParsers too
    for add in COMMANDS:
        add(commands)
    return parser


def command_name(args: argparse.Namespace) -> str:
    """`dcbf dataset validate`, `dcbf collect`, ...: the words that chose the subcommand."""
    words = [args.command] + [getattr(args, f"{args.command}_command", None) or ""]
    return " ".join(["dcbf", *filter(None, words)])


def one_line(error: BaseException) -> str:
    """An exception as one line: our own errors say what was wrong; others also say what they are."""
    text = " ".join(str(error).split())
    if isinstance(error, (ValueError, DatasetError, OSError)) and text:  # ours, and the file system's
        return text
    return f"{type(error).__name__}: {text or 'no message'} (dcbf --debug ... shows where)"


def main(argv: list[str] | None = None) -> int:
    try:
        args = parse(argv)
    except KeyboardInterrupt:  # before a subcommand was chosen: while parsing
        print(LOADING_INTERRUPTED, file=sys.stderr)
        return INTERRUPTED
    return args if isinstance(args, int) else run(args)


def parse(argv: list[str] | None) -> argparse.Namespace | int:
    """The parsed command line, or the exit code when parsing ended the run (--help, a bad option)."""
    try:
        return build_parser().parse_args(argv)
    except SystemExit as stop:  # --help, or a bad option already reported in one line
        return stop.code if isinstance(stop.code, int) else 0 if stop.code is None else 2


def run(args: argparse.Namespace) -> int:
    """Run the chosen subcommand; an error or Ctrl-C is one line (unless --debug)."""
    try:
        return args.run(args)
    except KeyboardInterrupt:
        if args.debug:
            raise
        kept = getattr(args, "kept", None) or "stopped before finishing"
        print(f"{command_name(args)}: interrupted; {kept}", file=sys.stderr)
        return INTERRUPTED
    except Exception as error:
        if args.debug:
            raise
        # a run that stopped part-way (a Ray worker lost for good) keeps what an interrupted one does
        kept = f"; {args.kept}" if isinstance(error, WorkerLost) and getattr(args, "kept", None) else ""
        print(f"{command_name(args)}: error: {one_line(error)}{kept}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
