"""Committed benchmark rates against a rerun: the check that guards the shipped numbers across
MuJoCo, torch and NumPy versions.

On the pinned stack a rerun of the benchmark's seeds gives the committed rows exactly; on
another, episodes come out differently one by one (contacts resolve in another float order) but
the rates must not move. So each committed rate (safe-and-reach and safe, per method and
object count, over all its committed tasks) must lie inside the Wilson interval of the same
rate rerun here on the first `episodes` of those tasks. With 99% intervals over a few dozen
cells a pass is the expected outcome of an unchanged method; a fail names the rate that moved.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

from dcbf_zoo.evaluation.benchmark import ORACLE, BenchmarkConfig, run_benchmark, wilson

Z_99 = 2.576
"""Two-sided 99% normal quantile: one interval per cell, tens of cells per check."""

METRICS = {
    "safe_and_reach": lambda row: row["reached"] and row["safe"],
    "safe": lambda row: row["safe"],
}


@dataclass(frozen=True)
class RateCheck:
    method: str
    objects: int
    metric: str
    """safe_and_reach or safe."""
    committed: float
    """The committed rate, over every committed task of the cell."""
    committed_tasks: int
    rerun: float
    """The rate rerun here on `tasks` of the same tasks."""
    tasks: int
    interval: tuple[float, float]
    """The rerun rate's Wilson interval."""

    @property
    def inside(self) -> bool:
        return self.interval[0] - 1e-12 <= self.committed <= self.interval[1] + 1e-12

    def describe(self) -> str:
        lo, hi = self.interval
        verdict = "inside" if self.inside else "OUTSIDE"
        return (
            f"{self.method} at {self.objects}: {self.metric} committed {self.committed:.0%} ({self.committed_tasks} tasks), "
            f"rerun {self.rerun:.0%} ({self.tasks} tasks, interval {lo:.0%}-{hi:.0%}): {verdict}"
        )


def committed_rows(results: Path) -> list[dict[str, Any]]:
    """The rows of a committed benchmark folder's results.jsonl."""
    path = Path(results) / "results.jsonl"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no committed benchmark rows to check against")
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def rate(rows: list[dict[str, Any]], metric: str) -> float:
    return sum(bool(METRICS[metric](r)) for r in rows) / len(rows)


def check_rates(
    results: Path,
    out: Path,
    counts: tuple[int, ...],
    episodes: int,
    methods: tuple[str, ...] | None = None,
    workers: int = 2,
    z: float = Z_99,
    progress: bool = False,
) -> list[RateCheck]:
    """Rerun `methods` (default: every committed one but the oracle, which is slow) at `counts`
    on the first `episodes` committed tasks into `out`, and check every committed rate against it."""
    committed = committed_rows(results)
    found = tuple(dict.fromkeys(r["method"] for r in committed))
    methods = methods or tuple(m for m in found if m != ORACLE)
    if missing := sorted(set(methods) - set(found)):
        raise ValueError(f"{results}: no committed rows of {', '.join(missing)}; it has {', '.join(found)}")
    initial = next((r["barrier"] for r in committed if r.get("barrier")), None)
    config = BenchmarkConfig(methods=methods, counts=counts, episodes=episodes, oracle_episodes=0)
    config = replace(config, initial=initial) if initial else config
    seeds = {config.seed + k for k in range(episodes)}
    rerun = [r for r in run_benchmark(config, Path(out), workers=workers, progress=progress) if r["seed"] in seeds]
    checks = []
    for method in methods:
        for n in counts:
            mine = [r for r in committed if r["method"] == method and r["objects"] == n]
            again = [r for r in rerun if r["method"] == method and r["objects"] == n]
            if not mine:
                raise ValueError(f"{results}: no committed rows of {method} at {n} objects")
            for metric in METRICS:
                hits = sum(bool(METRICS[metric](r)) for r in again)
                checks.append(RateCheck(method, n, metric, rate(mine, metric), len(mine), hits / len(again), len(again), wilson(hits, len(again), z)))
    return checks
