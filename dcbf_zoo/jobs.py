"""Many seeded rollouts: the one way the package runs them.

Collection, relabelling, refinement rounds, calibration and the benchmark are each a list of
independent jobs (a picklable function of one picklable argument, seeded by that argument).
`run_jobs` runs them in this process or in worker processes, shows a progress bar, and yields
results in completion order; the caller alone writes what they produce. A resumable run keeps
each finished job's output in a `Staging` folder whose `run.json` holds the run's settings, so
that a rerun with the same settings finishes the same run and one with other settings is
refused.
"""

from __future__ import annotations

import json
import multiprocessing
import signal
from collections.abc import Callable, Iterator, Sequence
from pathlib import Path
from typing import Any

from dcbf_zoo.files import atomic_write_text

RUN_FILE = "run.json"


def _ignore_interrupts() -> None:
    """Worker initializer: Ctrl-C reaches the whole process group, but only the driver should act
    on it. It stops the pool (killing the workers) and keeps what was finished; a worker that
    raised KeyboardInterrupt itself would die mid-write and break the pool's pipes instead."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def map_jobs(fn: Callable[[Any], Any], jobs: Sequence[Any], workers: int) -> Iterator[Any]:
    """fn over jobs, in this process or in `workers` worker processes (results in completion order)."""
    if workers <= 1 or len(jobs) <= 1:
        yield from map(fn, jobs)
        return
    context = multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn")
    with context.Pool(processes=workers, initializer=_ignore_interrupts) as pool:
        yield from pool.imap_unordered(fn, jobs, chunksize=1)


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def progress_bar(enabled: bool, total: int, initial: int, desc: str, unit: str = "episode"):
    """A tqdm bar (or one that shows nothing) counting `total` jobs, `initial` of them already done."""
    if not enabled:
        return _NoBar()
    from tqdm import tqdm  # only when a bar is shown

    return tqdm(total=total, initial=initial, desc=desc, unit=unit)


def run_jobs(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    workers: int = 1,
    progress: bool = True,
    desc: str = "",
    done: int = 0,
    unit: str = "episode",
) -> Iterator[Any]:
    """Yield fn(job) for every job, with a bar over `done + len(jobs)` (done: finished by an earlier run)."""
    bar = progress_bar(progress, done + len(jobs), done, desc, unit)
    try:
        for result in map_jobs(fn, jobs, workers):
            bar.update(1)
            yield result
    finally:
        bar.close()


class Staging:
    """The folder of one resumable run: its settings in `run.json`, one file per finished job.

    `pattern` names a finished job's file with its index k (e.g. "episode_{k:06d}.npz").
    """

    def __init__(self, folder: Path, settings: dict[str, Any], pattern: str, what: str = "run") -> None:
        self.folder = Path(folder)
        self.settings = json.loads(json.dumps(settings, sort_keys=True))  # as it reads back from disk
        self.pattern = pattern
        self.what = what

    def path(self, k: int) -> Path:
        return self.folder / self.pattern.format(k=k)

    def finished(self) -> set[int]:
        """Indices of the jobs whose files are staged."""
        head = self.pattern.split("{", 1)[0]
        return {int(p.stem[len(head) :]) for p in self.folder.glob(head + "*") if p.name != RUN_FILE}

    def open(self, resume: bool) -> set[int]:
        """Start the run, or (with `resume`) continue one with the same settings; the finished jobs.

        Refuses an interrupted run when not resuming, and one with other settings either way.
        """
        run_file = self.folder / RUN_FILE
        if not run_file.exists():
            self.folder.mkdir(parents=True, exist_ok=True)
            atomic_write_text(run_file, json.dumps(self.settings, sort_keys=True))
            return set()
        finished = self.finished()
        if not resume:
            raise StagingError(
                f"{self.folder}: an interrupted {self.what} with {len(finished)} finished jobs is staged here; "
                "rerun with --resume to finish it, or delete that folder to start over"
            )
        found = json.loads(run_file.read_text())
        if found != self.settings:
            differ = sorted(k for k in set(found) | set(self.settings) if found.get(k) != self.settings.get(k))
            raise StagingError(
                f"{self.folder}: the interrupted {self.what} staged here had other settings ({', '.join(differ)}); "
                "rerun it with the same settings to finish it, or delete that folder to start over"
            )
        return finished


class StagingError(ValueError):
    """A staged run that cannot be continued as asked."""
