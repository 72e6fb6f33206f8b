"""Filter latency in the canonical object frame against the paper's translation: N = 40, K = 64, one thread.

    python benchmarks/frame_latency.py [--repeats 300] [--objects 40] [--published mixed-refined mixed-canonical-refined] [--busy-core]

Two barriers of the zoo's widths reading the same geometry features, one in the `translate`
frame and one in the `canonical` frame (`barriers.frames`), weights drawn from one seed, so the
difference is the frame's cost alone: turning each history and every candidate, and the extra
input column. Every object is evaluated and the nominal always rejected (the filter's worst
case: N encodings and N x K scores a step), timed step by step alternately from one state of a
seeded 40-object `mixed` scene (geometry_latency.scene_state). `--published A B` times two zoo
barriers the same way; `--busy-core` keeps the other core busy with a spinning process.
Target (issue 23): the canonical step at most 1.1x the translate one.
"""

from __future__ import annotations

import argparse
import multiprocessing
import warnings

import torch

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))  # run as a script from the repository root
from geometry_latency import compare, scene_state  # noqa: E402
from dcbf_zoo.barriers.configuration_dcbf import BarrierConfig
from dcbf_zoo.barriers.features import GEOMETRY
from dcbf_zoo.barriers.modeling_dcbf import DenseContactBarrier
from dcbf_zoo.runtime import SafetyFilter
from dcbf_zoo.zoo import load_barrier

TARGET = 1.1


def barrier(frame: str) -> DenseContactBarrier:
    torch.manual_seed(0)
    return DenseContactBarrier(BarrierConfig(object_features=GEOMETRY, frame=frame)).eval()


def spin() -> None:
    while True:
        pass


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--repeats", type=int, default=300)
    parser.add_argument("--objects", type=int, default=40)
    parser.add_argument("--published", nargs=2, default=None, metavar=("TRANSLATE", "CANONICAL"), help="two zoo barriers to time as well")
    parser.add_argument("--busy-core", action="store_true", help="keep another core busy while timing")
    args = parser.parse_args()
    torch.set_num_threads(1)
    warnings.simplefilter("ignore")  # random barriers have no envelope
    busy = multiprocessing.Process(target=spin, daemon=True) if args.busy_core else None
    if busy:
        busy.start()
    try:
        state = scene_state(args.objects)
        settings = dict(radius=10.0, margin=1e9, threads=1, control_period=0.04)
        load = "the other core busy" if busy else "no extra load"
        print(f"N = {args.objects} objects (mixed family), K = 64 candidates, every object evaluated, nominal always rejected, {load}; medians of {args.repeats}\n")
        print("| barriers | translate frame (ms) | canonical frame (ms) | ratio | target |")
        print("|---|---|---|---|---|")
        a, b = compare(SafetyFilter(barrier("translate"), **settings), SafetyFilter(barrier("canonical"), **settings), state, args.repeats)
        print(f"| same widths, random weights | {a:.3f} | {b:.3f} | {b / a:.2f}x | <= {TARGET}x |")
        if args.published:
            first, second = (SafetyFilter(load_barrier(name), **settings) for name in args.published)
            a, b = compare(first, second, state, args.repeats)
            print(f"| {args.published[0]} vs {args.published[1]} | {a:.3f} | {b:.3f} | {b / a:.2f}x | <= {TARGET}x |")
    finally:
        if busy:
            busy.terminate()


if __name__ == "__main__":
    main()
