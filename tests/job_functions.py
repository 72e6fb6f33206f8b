"""Job functions for the executor's tests, importable by local worker processes (`tests/` is on
pytest's pythonpath) and by Ray workers (tests/test_jobs.py puts it on their PYTHONPATH)."""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path


def square(job: int) -> int:
    return job * job


def stage_with_pid(job: int, result: int) -> tuple[int, int, int]:
    """A stage step that says which process ran it."""
    return job, result, os.getpid()


def refuse_three(job: int) -> int:
    if job == 3:
        raise ValueError(f"job {job}: refused")
    return job


def die_once(job: tuple[str, int]) -> int:
    """Job k: the first time job 1 runs, its worker process is killed (SIGKILL) mid-job."""
    folder, k = job
    marker = Path(folder) / f"died-{k}"
    if k == 1 and not marker.exists():
        marker.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return k


def die_always(job: tuple[str, int]) -> int:
    """Job 1 kills its worker process every time it runs."""
    folder, k = job
    if k == 1:
        (Path(folder) / f"died-{k}-{os.getpid()}").touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return k


def loaded(names: tuple[str, ...]) -> list[str]:
    """Which of `names` this process has imported (this module imports none of them)."""
    return sorted(name for name in names if name in sys.modules)
