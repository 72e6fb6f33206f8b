"""`dcbf calibrate`: choose a published barrier's filter margin on validation tasks.

The filter accepts a move when B_global(f(r, u)) >= margin. The paper's test is margin 0, but
a learned barrier is least trustworthy just above its zero level (the robustness margin sigma
of training, Sec. IV-A, exists for that reason), so the margin is a per-barrier setting that
travels in the card's `filter_defaults`. Calibration runs Do Nothing behind the filter at each
candidate margin on seeded tasks whose seeds lie apart from the benchmark's (20000+ against
10000+), counts safe-and-reach episodes over every bottle count, and picks the best margin
(ties: the smallest, the least conservative). Choosing writes nothing: the shipped cards change
only through the separate, explicit `write_calibration` (`dcbf calibrate --write`), which records
the margin and the whole sweep in the card; the weights are unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

from dcbf_zoo.evaluation.closed_loop import filtered_nominal, published_barrier, scene_for, scene_filter
from dcbf_zoo.jobs import Executor, run_jobs
from dcbf_zoo.rollout.episode import run_episode
from dcbf_zoo.zoo.load import load_barrier
from dcbf_zoo.zoo.publish import rewrite_record

CALIBRATION_SEED = 20_000
"""Validation tasks start here; the benchmark's start at 10 000 and use at most 10 000 per cell."""


@dataclass(frozen=True)
class CalibrationConfig:
    margins: tuple[float, ...] = (0.0, 0.02, 0.04, 0.06, 0.08, 0.1)
    """Filter margins to try (B_global >= margin accepts a move)."""
    counts: tuple[int, ...] = (4, 10, 20, 40)
    """Bottle counts of the validation tasks."""
    episodes: int = 30
    """Validation tasks per bottle count."""
    seed: int = CALIBRATION_SEED
    """Validation task k is seed + k (the benchmark's start at 10000)."""

    def __post_init__(self) -> None:
        if not self.margins or any(not (m >= 0) for m in self.margins):
            raise ValueError(f"margins={self.margins}: expected non-negative numbers")
        if self.episodes < 1:
            raise ValueError(f"episodes={self.episodes}: expected at least 1")
        if not self.counts or any(n < 1 for n in self.counts):
            raise ValueError(f"counts={self.counts}: expected positive bottle counts")


class CalibrationJob(NamedTuple):
    """One validation episode: Do Nothing behind the barrier at one margin."""

    barrier: str
    """The published barrier's name or folder."""
    cards_dir: str | None
    """Where it is published (None: the zoo's search path)."""
    margin: float
    """The filter margin tried."""
    objects: int
    """Bottles in the scene."""
    seed: int
    """The task's seed."""


def _job(job: CalibrationJob) -> tuple[float, int, bool, bool]:
    config = scene_for(job.objects)
    controller = filtered_nominal(scene_filter(published_barrier(job.barrier, job.cards_dir), config, margin=job.margin), config)
    result, _ = run_episode(config, job.seed, controller, record_states=False)
    return job.margin, job.objects, bool(result.safe), bool(result.reached)


def sweep(
    name: str, config: CalibrationConfig, cards_dir: Path | None = None, workers: int = 2, progress: bool = True, executor: Executor | None = None
) -> list[dict[str, Any]]:
    """One row per margin: safe-and-reach and safe counts per bottle count, and the total."""
    where = str(cards_dir) if cards_dir is not None else None
    jobs = [CalibrationJob(name, where, m, n, config.seed + k) for m in config.margins for n in config.counts for k in range(config.episodes)]
    tally: dict[tuple[float, int], list[int]] = {}
    for margin, n, safe, reached in run_jobs(_job, jobs, workers, progress, desc=f"calibrate {name}", executor=executor):
        cell = tally.setdefault((margin, n), [0, 0])
        cell[0] += safe and reached
        cell[1] += safe
    rows = []
    for m in config.margins:
        row: dict[str, Any] = {"margin": m}
        for n in config.counts:
            row[f"safe & reach @{n}"] = f"{tally[(m, n)][0]}/{config.episodes}"
        row["total"] = sum(tally[(m, n)][0] for n in config.counts)
        rows.append(row)
    return rows


def best_margin(rows: list[dict[str, Any]]) -> float:
    """The margin with the most safe-and-reach episodes; the smallest among equals."""
    return min(rows, key=lambda r: (-r["total"], r["margin"]))["margin"]


@dataclass(frozen=True)
class Calibration:
    """The outcome of a margin sweep: the chosen margin, one row per margin, the settings used."""

    margin: float
    rows: list[dict[str, Any]]
    config: CalibrationConfig

    def as_record(self) -> dict[str, Any]:
        """The card's `calibration` field."""
        settings = {"counts": list(self.config.counts), "episodes": self.config.episodes, "seed": self.config.seed}
        return {"settings": settings, "rows": self.rows, "margin": self.margin}


def calibrate(
    name: str, config: CalibrationConfig, cards_dir: Path | None = None, workers: int = 2, progress: bool = True, executor: Executor | None = None
) -> Calibration:
    """Sweep the margins and choose the best; writes nothing (`write_calibration` records it).
    `executor` runs the episodes (default: local worker processes)."""
    rows = sweep(name, config, cards_dir, workers, progress, executor)
    return Calibration(margin=best_margin(rows), rows=rows, config=config)


def write_calibration(name: str, result: Calibration, cards_dir: Path | None = None) -> Path:
    """Make `result.margin` the barrier's filter margin and keep the sweep in its card; returns its folder."""
    filter_defaults = {**load_barrier(name, cards_dir).record.filter_defaults, "margin": result.margin}
    return rewrite_record(name, cards_dir, filter_defaults=filter_defaults, calibration=result.as_record())
