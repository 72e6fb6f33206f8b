"""How often each baseline tips a bottle, reaches, or freezes, per bottle count.

    python benchmarks/baseline_rates.py [--seeds 20] [--objects 4 10 20 40] [--controllers do_nothing ...]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from dcbf_zoo.control import make_controller
from dcbf_zoo.control.baselines import CONTROLLERS
from dcbf_zoo.sim import SceneConfig
from dcbf_zoo.rollout import run_episode


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--objects", type=int, nargs="+", default=[4, 10, 20, 40])
    parser.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS)
    args = parser.parse_args()
    print("| controller | bottles | unsafe rate | reach rate | safe & reach | mean final dist (m) | mean max tilt of unsafe (deg) | stall rate | s/episode |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.controllers:
        for n in args.objects:
            cfg = SceneConfig(n_objects=n)
            started = time.perf_counter()
            results = [run_episode(cfg, s, make_controller(name, cfg), record_states=False)[0] for s in range(args.seeds)]
            per_episode = (time.perf_counter() - started) / args.seeds
            unsafe = [r for r in results if not r.safe]
            tilt = f"{np.mean([r.max_tilt_deg.max() for r in unsafe]):.1f}" if unsafe else "-"
            print(
                f"| {name} | {n} | {len(unsafe) / len(results):.2f} | {np.mean([r.reached for r in results]):.2f} | "
                f"{np.mean([r.reached and r.safe for r in results]):.2f} | {np.mean([r.final_distance for r in results]):.3f} | "
                f"{tilt} | {np.mean([r.stalled for r in results]):.2f} | {per_episode:.2f} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
