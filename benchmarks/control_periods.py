"""Do Nothing behind the filter at several control periods, with and without the period adaptation.

    python benchmarks/control_periods.py [--periods 0.01 0.02 0.04 0.06] [--episodes 50] [--objects 40]

The same seeded tasks (benchmark seeds 10000+) at each period. "adapted" is the filter told the
scene's period (what `dcbf benchmark --control-period P` runs); "unadapted" is the filter told
40 ms whatever the scene's, so that its history is the last T states and each move is judged as
it is: the filter as it was before it knew its period. Safe-and-reach and safe rates with 95%
Wilson intervals; the episode budget is the same for both (`default_max_steps`).
"""

from __future__ import annotations

import argparse

from dcbf_zoo.evaluation.benchmark import wilson
from dcbf_zoo.evaluation.closed_loop import filtered_nominal, published_barrier, scene_for
from dcbf_zoo.jobs import run_jobs
from dcbf_zoo.rollout.episode import run_episode
from dcbf_zoo.runtime.filter import SafetyFilter

BARRIER = "bottles4-hold10-refined-s0.01"


def episode(job: tuple[str, float, int, int]) -> tuple[str, float, bool, bool]:
    import warnings

    from dcbf_zoo.runtime.envelope import EnvelopeWarning

    mode, period, n, seed = job
    config = scene_for(n, period)
    told = period if mode == "adapted" else 0.04
    controller = filtered_nominal(SafetyFilter(published_barrier(BARRIER), control_period=told), config)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvelopeWarning)
        result, _ = run_episode(config, seed, controller, record_states=False)
    return mode, period, bool(result.safe), bool(result.reached)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--periods", type=float, nargs="+", default=[0.01, 0.02, 0.04, 0.06])
    parser.add_argument("--episodes", type=int, default=50)
    parser.add_argument("--objects", type=int, default=40)
    parser.add_argument("--modes", nargs="+", default=["adapted", "unadapted"])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    jobs = [(m, p, args.objects, 10_000 + k) for p in args.periods for k in range(args.episodes) for m in args.modes]
    tally: dict[tuple[str, float], list[int]] = {}
    for mode, period, safe, reached in run_jobs(episode, jobs, args.workers, desc="control periods"):
        cell = tally.setdefault((mode, period), [0, 0, 0])
        cell[0] += safe and reached
        cell[1] += safe
        cell[2] += 1
    print(f"\nDo Nothing behind {BARRIER}, {args.objects} bottles, {args.episodes} seeded tasks per period\n")
    print("| control period | filter | safe & reach | safe |")
    print("|---|---|---|---|")
    for period in args.periods:
        for mode in args.modes:
            sr, safe, n = tally[(mode, period)]
            lo, hi = wilson(sr, n)
            slo, shi = wilson(safe, n)
            print(f"| {period * 1e3:g} ms | {mode} | {100 * sr / n:.0f}% [{100 * lo:.0f}–{100 * hi:.0f}] | {100 * safe / n:.0f}% [{100 * slo:.0f}–{100 * shi:.0f}] |")


if __name__ == "__main__":
    main()
