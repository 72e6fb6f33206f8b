"""The filter's step against an earlier version of the package, side by side in one run.

Each version runs in a process of its own (its checkout on PYTHONPATH: the earlier one is written
out of git with `git archive`, nothing is installed), on the same rejected state
(`filter_latency.rejected_state`: the seeded 40-bottle scene, the first step where the learned
filter refuses Do Nothing's move), with the same barrier, on one torch thread. The processes take
turns step by step, the coordinator asking each for one timed step in alternation, so the machine's
load falls on both alike; medians, p99 and the ratio of medians per backend.

    python benchmarks/step_speedup.py [--before 4b6dd54] [--barrier recommended] [--repeats 300] [--backends torch onnxruntime] [--objects 40]

Target (issue 26): the torch backend's median at least 2x faster than before at the same state.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
WORKER = r"""
import json, sys, time
import numpy as np, torch
sys.path.insert(0, sys.argv[1] + "/benchmarks")
torch.set_num_threads(1)
from filter_latency import rejected_state, scaled_window
import dcbf_zoo
from dcbf_zoo.runtime import SafetyFilter
barrier = dcbf_zoo.load_barrier(sys.argv[2])
_, window, robot, u_nom, sizes, push = rejected_state(barrier)
window, sizes = scaled_window(window, sizes, robot, int(sys.argv[4]))
safety = SafetyFilter(barrier, backend=sys.argv[3])
print(json.dumps({"ready": dcbf_zoo.__file__}), flush=True)
for line in sys.stdin:
    safety.reset()
    for t in range(len(window) - 1):
        safety.step(robot, window[t], np.zeros(2), sizes=sizes, push_height=push)
    started = time.perf_counter()
    u, info = safety.step(robot, window[-1], u_nom, sizes=sizes, push_height=push)
    elapsed = time.perf_counter() - started
    assert not info["nominal_kept"] and not info["untrusted"], "the nominal was kept: this would not time the refused step"
    print(json.dumps({"s": elapsed, "u": [float(v) for v in u], "evaluated": info["n_objects_evaluated"]}), flush=True)
"""


def checkout(ref: str, into: Path) -> Path:
    """The tree of git `ref` written out under `into` (what the package, its cards and its benchmarks were then)."""
    archive = into / "tree.tar"
    subprocess.run(["git", "-C", str(ROOT), "archive", "--format=tar", "-o", str(archive), ref], check=True)
    tree = into / "tree"
    with tarfile.open(archive) as tar:
        tar.extractall(tree, filter="data")
    return tree


class Worker:
    """One version's filter in its own process, timing one refused step per request."""

    def __init__(self, tree: Path, barrier: str, backend: str, objects: int) -> None:
        env = {**os.environ, "PYTHONPATH": str(tree), "OMP_NUM_THREADS": "1"}
        self.process = subprocess.Popen(
            [sys.executable, "-c", WORKER, str(tree), barrier, backend, str(objects)],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=str(tree),
        )
        ready = json.loads(self.process.stdout.readline())
        if not ready["ready"].startswith(str(tree)):
            raise RuntimeError(f"the worker imported {ready['ready']}, not the tree at {tree}")
        self.times: list[float] = []
        self.last: dict = {}

    def step(self) -> None:
        self.process.stdin.write("go\n")
        self.process.stdin.flush()
        self.last = json.loads(self.process.stdout.readline())
        self.times.append(self.last["s"])

    def stats(self) -> tuple[float, float, float]:
        t = 1e3 * np.array(self.times)
        return float(np.median(t)), float(np.percentile(t, 99)), float(t.max())

    def close(self) -> None:
        self.process.stdin.close()
        self.process.wait(timeout=30)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--before", default="4b6dd54", help="the git ref to compare against (default: the package as issue 26's work began)")
    parser.add_argument("--barrier", default="recommended")
    parser.add_argument("--repeats", type=int, default=300)
    parser.add_argument("--backends", nargs="+", default=["torch", "onnxruntime"])
    parser.add_argument("--objects", type=int, default=40)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as scratch:
        before = checkout(args.before, Path(scratch))
        print(f"barrier {args.barrier}; N = {args.objects}, K = 64, nominal refused, one thread; {args.repeats} timed steps per cell, "
              f"every version's processes taking turns step by step; before = {args.before}, after = the working tree; "
              f"{time.strftime('%Y-%m-%d %H:%M UTC', time.gmtime())}")
        print("| backend | evaluated | before: median / p99 / max (ms) | after: median / p99 / max (ms) | before / after (median) | same move |")
        print("|---|---|---|---|---|---|")
        for backend in args.backends:
            workers = {"before": Worker(before, args.barrier, backend, args.objects), "after": Worker(ROOT, args.barrier, backend, args.objects)}
            for _ in range(args.repeats):
                for worker in workers.values():
                    worker.step()
            b, a = workers["before"], workers["after"]
            same = np.allclose(b.last["u"], a.last["u"], atol=1e-9)
            fmt = lambda s: " / ".join(f"{v:.3f}" for v in s)  # noqa: E731
            print(f"| {backend} | {a.last['evaluated']} | {fmt(b.stats())} | {fmt(a.stats())} | {b.stats()[0] / a.stats()[0]:.2f}x | {same} |")
            for worker in workers.values():
                worker.close()


if __name__ == "__main__":
    main()
