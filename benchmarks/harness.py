"""The harness every benchmark entry point stands on: subcommands, and variants timed side by side.

An entry point (`latency.py`, `rates.py`, `throughput.py`, `physics.py`) is a `Suite`: one
subcommand per measurement, each a function whose docstring is its `--help` and whose options are
declared beside it (`arg`), as pyperf's and asv's commands are.

    suite = Suite(__doc__)

    @suite.command("filter", arg("--repeats", type=int, default=200))
    def filter_latency(args): ...

    if __name__ == "__main__":
        sys.exit(suite.main())

Timing follows four rules, the same in every subcommand:

- variants take turns call by call (`take_turns`, `side_by_side`, or `turns` inside a loop of
  one's own), so drifts in the machine's load fall on all of them alike;
- a figure is a median (or a best of, where the slowest runs are the machine's and not the
  code's), with its p99 and max where the tail matters (`summary_ms`);
- the filter is timed on one torch thread (`one_torch_thread`) unless a variant is about threads;
- `busy_core` spins a process beside the timed block, for the figures with the other core busy.

Only the standard library is imported here: a subcommand imports what it measures.
"""

from __future__ import annotations

import argparse
import importlib.util
import subprocess
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from contextlib import contextmanager
from typing import Any

Options = tuple[tuple[str, ...], dict[str, Any]]


def arg(*flags: str, **options: Any) -> Options:
    """One option of a subcommand, as `argparse.ArgumentParser.add_argument` takes it."""
    return flags, options


class Suite:
    """The subcommands of one entry point, each a function of the parsed arguments."""

    def __init__(self, doc: str) -> None:
        self.doc = doc
        self.commands: dict[str, tuple[Callable[[argparse.Namespace], int | None], tuple[Options, ...]]] = {}

    def command(self, name: str, *options: Options) -> Callable:
        """Register the decorated function as subcommand `name`, with `options`."""

        def register(run: Callable[[argparse.Namespace], int | None]) -> Callable:
            if name in self.commands:
                raise ValueError(f"subcommand {name!r} is registered twice")
            self.commands[name] = (run, options)
            return run

        return register

    def parser(self) -> argparse.ArgumentParser:
        parser = argparse.ArgumentParser(description=self.doc, formatter_class=argparse.RawDescriptionHelpFormatter)
        sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
        for name, (run, options) in self.commands.items():
            doc = run.__doc__ or ""
            command = sub.add_parser(name, help=doc.splitlines()[0] if doc else None, description=doc,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
            for flags, kwargs in options:
                command.add_argument(*flags, **kwargs)
            command.set_defaults(run=run)
        return parser

    def main(self, argv: Sequence[str] | None = None) -> int:
        """Parse `argv` (default: the command line) and run its subcommand; its exit status."""
        args = self.parser().parse_args(argv)
        return int(args.run(args) or 0)


def turns(names: Sequence[str], round_: int) -> list[str]:
    """The order of the variants in round `round_`: each first, second, ... in turn."""
    k = round_ % len(names)
    return list(names[k:]) + list(names[:k])


def take_turns(variants: Mapping[str, Callable[[], float]], repeats: int, rotate: bool = False) -> dict[str, list[float]]:
    """Seconds of each variant's calls, the variants called in turn `repeats` times (in their order,
    or, with `rotate`, each first in turn); each call times what it means to time and returns it
    (a filter primed with its history, then its one step timed)."""
    times: dict[str, list[float]] = {name: [] for name in variants}
    for k in range(repeats):
        for name in turns(list(variants), k) if rotate else variants:
            times[name].append(variants[name]())
    return times


def side_by_side(calls: Mapping[str, Callable[[], Any]], repeats: int, rotate: bool = False) -> dict[str, list[float]]:
    """Seconds of each whole call, the calls taking turns `repeats` times (`take_turns`)."""
    return take_turns({name: timer(call) for name, call in calls.items()}, repeats, rotate)


def timer(call: Callable[[], Any]) -> Callable[[], float]:
    """`call` made to return the seconds it took."""

    def timed() -> float:
        started = time.perf_counter()
        call()
        return time.perf_counter() - started

    return timed


def summary_ms(seconds: Sequence[float]) -> tuple[float, float, float]:
    """Median, p99 and max of `seconds`, in ms."""
    import numpy as np

    t = 1e3 * np.array(seconds)
    return float(np.median(t)), float(np.percentile(t, 99)), float(t.max())


def fmt(values: Sequence[float], sep: str = " | ") -> str:
    """Figures to three decimals, joined (a table's cells by default)."""
    return sep.join(f"{v:.3f}" for v in values)


def one_torch_thread() -> None:
    """The filter's rule for a timed step: torch on one thread (what `FilterConfig.threads` sets)."""
    import torch

    torch.set_num_threads(1)


def default_backends() -> list[str]:
    """torch and, when it is installed, onnxruntime."""
    return ["torch"] + (["onnxruntime"] if importlib.util.find_spec("onnxruntime") else [])


def utc_now() -> str:
    return time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())


@contextmanager
def busy_core():
    """A process spinning on one core for the duration of the block (what a controller, a simulator
    or a second worker does to the machine)."""
    spinner = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    time.sleep(0.5)  # let it start spinning before anything is timed
    try:
        yield
    finally:
        spinner.kill()
        spinner.wait()
