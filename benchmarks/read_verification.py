"""What verifying a dataset on every read costs: opening bottles-4 and cutting its transitions.

    python benchmarks/read_verification.py [--dataset datasets/bottles-4] [--repeats 7]

Three ways, alternated so the machine's noise falls on all alike: without content verification
(`open_dataset(..., verify=False)`, what every reader did before), verified with a warm cache
(the parts verified once before: the usual case), and verified from a cold cache (every part
hashed). Medians and their ratios to the unverified read; the target is at most 1.3x.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time

from dcbf_zoo.data import TransitionConfig, build_transitions, open_dataset


def read(path: str, verify: bool) -> float:
    started = time.perf_counter()
    version = open_dataset(path, verify=verify)
    build_transitions(version, TransitionConfig(history=10))
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dataset", default="datasets/bottles-4")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    times: dict[str, list[float]] = {"unverified": [], "verified, warm cache": [], "verified, cold cache": []}
    with tempfile.TemporaryDirectory() as warm:
        os.environ["DCBF_ZOO_CACHE"] = warm
        read(args.dataset, True)  # fills the warm cache (and the OS page cache)
        for _ in range(args.repeats):
            times["unverified"].append(read(args.dataset, False))
            times["verified, warm cache"].append(read(args.dataset, True))
            with tempfile.TemporaryDirectory() as cold:
                os.environ["DCBF_ZOO_CACHE"] = cold
                times["verified, cold cache"].append(read(args.dataset, True))
            os.environ["DCBF_ZOO_CACHE"] = warm
    base = statistics.median(times["unverified"])
    print(f"{args.dataset}: open + build_transitions (T = 10), median of {args.repeats} alternated runs\n")
    print("| read | median (s) | ratio to unverified |")
    print("|---|---|---|")
    for name, values in times.items():
        print(f"| {name} | {statistics.median(values):.3f} | {statistics.median(values) / base:.2f} |")


if __name__ == "__main__":
    main()
