"""Do the committed benchmark rates hold on the MuJoCo, torch and NumPy installed here?

    python benchmarks/committed_rates.py                      # every committed method but the oracle, 4-40 bottles, 30 tasks
    python benchmarks/committed_rates.py --objects 4 --episodes 10 --methods do_nothing   # a quick look

Run from the repository root. Reruns the first --episodes tasks of docs/benchmark's cells (or
--results) on this stack and prints, for every cell, the committed safe-and-reach and safe rates
beside the rerun's 99% Wilson interval, then the versions on both sides. Exits 1 when a rate moved
outside its interval, naming it. On the pinned stack (`make setup`) the rerun's rows are the
committed ones; on another it is the statistical check the exact tests skip in favour of.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from dcbf_zoo._version import describe, differences, stack_versions
from dcbf_zoo.evaluation.benchmark import recorded_versions
from dcbf_zoo.evaluation.reproduce import check_rates


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=Path("docs/benchmark"), help="the committed benchmark folder")
    parser.add_argument("--objects", type=int, nargs="+", default=[4, 10, 20, 40])
    parser.add_argument("--episodes", type=int, default=30, help="tasks rerun per cell (the first of the committed ones)")
    parser.add_argument("--methods", nargs="+", default=None, help="default: every committed method but the oracle")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        checks = check_rates(args.results, Path(out), tuple(args.objects), args.episodes, tuple(args.methods or ()) or None, args.workers)
    print("| method | objects | metric | committed | rerun | rerun 99% interval | |")
    print("|---|---|---|---|---|---|---|")
    for c in checks:
        print(f"| {c.method} | {c.objects} | {c.metric} | {c.committed:.0%} ({c.committed_tasks}) | {c.rerun:.0%} ({c.tasks}) | "
              f"{c.interval[0]:.0%}-{c.interval[1]:.0%} | {'inside' if c.inside else 'MOVED'} |")
    recorded = recorded_versions(args.results)
    print(f"\ncommitted with: {describe(recorded) if recorded else 'no versions recorded'}")
    print(f"rerun with:     {describe(stack_versions())}" + (f" ({'; '.join(moved)})" if (moved := differences(recorded)) else " (the same)"))
    moved_cells = [c for c in checks if not c.inside]
    print(f"{len(checks) - len(moved_cells)}/{len(checks)} committed rates inside the rerun's interval "
          f"({time.perf_counter() - started:.0f} s)")
    for c in moved_cells:
        print(f"moved: {c.describe()}")
    return 1 if moved_cells else 0


if __name__ == "__main__":
    sys.exit(main())
