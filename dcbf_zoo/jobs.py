"""Many seeded rollouts: the one way the package runs them.

Collection, relabelling, refinement rounds, calibration and the benchmark are each a list of
independent jobs (a picklable function of one picklable argument, seeded by that argument).
`run_jobs` runs them in this process, in local worker processes or as Ray tasks (`Executor`),
shows a progress bar, and yields results in completion order; the caller alone writes what they
produce. A resumable run keeps each finished job's output in a `Staging` folder whose `run.json`
holds the run's settings, so that a rerun with the same settings finishes the same run and one
with other settings is refused.

Where a job's output is staged depends on who has the driver's disk: a local worker stages it
itself (`stage` runs in the worker), a Ray task, which may run on another node, returns it and
the driver stages it. Either way the same function writes the same bytes, so a run's output does
not depend on the executor. Ray is optional and imported only when a run asks for it.
"""

from __future__ import annotations

import importlib
import json
import logging
import math
import multiprocessing
import os
import re
import signal
import socket
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

from dcbf_zoo.files import atomic_write_text

RUN_FILE = "run.json"
EXECUTORS = ("local", "ray")
RAY_MISSING = 'the ray executor needs Ray, which is not installed: pip install "dcbf_zoo[ray]"'


class ExecutorError(ValueError):
    """The executor cannot run the jobs: Ray is missing or unreachable, or a worker died for good."""


class WorkerLost(ExecutorError):
    """A job's worker (or its node) died more often than it may be retried: the run stopped part-way,
    keeping what finished, as an interrupted one does."""


@dataclass(frozen=True)
class Executor:
    """Where a command's rollouts run. Any choice gives the same results (DESIGN §5b)."""

    kind: str = "local"
    """local (worker processes on this machine) or ray (Ray tasks, on this machine or a cluster)."""
    address: str | None = None
    """Ray's cluster: none starts a local Ray instance with --workers CPUs; auto or host:port (on a node of it), or ray://host:port, joins a running one."""
    retries: int = 3
    """Ray: how often a job is rerun when its worker process or node dies (a job's own error is never retried)."""
    connect_timeout: float = 10.0
    """Ray: seconds to wait for the cluster at --address to answer before giving up."""

    def __post_init__(self) -> None:
        if self.kind not in EXECUTORS:
            raise ValueError(f"executor {self.kind!r}: expected one of {', '.join(EXECUTORS)}")
        if self.address is not None and self.kind != "ray":
            raise ValueError(f"address {self.address!r} is for the ray executor; add --executor ray or drop the address")
        if self.address is not None and not (self.address == "auto" or re.fullmatch(r"(ray://)?[\w.\-\[\]:]+:\d+", self.address)):
            raise ValueError(f"address {self.address!r}: expected auto, ray://host:port or host:port (a running Ray cluster)")
        if not (isinstance(self.retries, int) and self.retries >= 0):
            raise ValueError(f"retries={self.retries!r}: expected a whole number >= 0")
        timeout = self.connect_timeout
        if not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
            raise ValueError(f"connect_timeout={timeout!r}: expected a positive number of seconds")

    def check(self) -> None:
        """Refuse, before any work, an executor that cannot run here (Ray asked for, not installed)."""
        if self.kind == "ray":
            _import_ray()

    def connect(self, workers: int) -> None:
        """Connect to Ray now, if this executor is Ray's: a command does so before it takes any
        lock, since a dataset's writer lock held while waiting for a cluster blocks every other
        writer of it. The jobs later find the session open (`ray_session`)."""
        if self.kind == "ray":
            ray_session(self, workers)


def _import_ray():
    try:
        import ray  # optional: the `ray` extra
    except ImportError:
        raise ExecutorError(RAY_MISSING) from None
    return ray


def _ignore_interrupts() -> None:
    """Worker initializer: Ctrl-C reaches the whole process group, but only the driver should act
    on it. It stops the pool (killing the workers) and keeps what was finished; a worker that
    raised KeyboardInterrupt itself would die mid-write and break the pool's pipes instead."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # and a terminated worker just ends: a handler inherited from the driver (Ray's, when this
    # process also runs Ray tasks) would print a stack dump for the pool's routine SIGTERM
    signal.signal(signal.SIGTERM, signal.SIG_DFL)


def _run_and_stage(fn: Callable[[Any], Any], stage: Callable[[Any, Any], Any], job: Any) -> Any:
    return stage(job, fn(job))


def map_jobs(
    fn: Callable[[Any], Any],
    jobs: Sequence[Any],
    workers: int,
    executor: Executor | None = None,
    stage: Callable[[Any, Any], Any] | None = None,
) -> Iterator[Any]:
    """fn over jobs (results in completion order): in this process, in `workers` local worker
    processes, or as Ray tasks, at most `workers` at a time. With `stage`, each result is
    stage(job, fn(job)), run by a local worker, or by this process for a Ray task."""
    if executor is not None and executor.kind == "ray":
        yield from _ray_map(fn, jobs, workers, executor, stage)
        return
    work = fn if stage is None else partial(_run_and_stage, fn, stage)
    if workers <= 1 or len(jobs) <= 1:
        yield from map(work, jobs)
        return
    with _pool_context().Pool(processes=workers, initializer=_ignore_interrupts) as pool:
        yield from pool.imap_unordered(work, jobs, chunksize=1)


def _pool_context():
    """fork (workers start at once with the driver's modules), unless this process has used Ray:
    its threads would be forked mid-lock and a worker could hang; then a fork server's clean
    workers (each imports what its jobs need)."""
    methods = multiprocessing.get_all_start_methods()
    if sys.modules.get("ray") is not None:
        return multiprocessing.get_context("forkserver" if "forkserver" in methods else "spawn")
    return multiprocessing.get_context("fork" if "fork" in methods else "spawn")


# -- Ray -------------------------------------------------------------------------------


TASK_SECONDS = 0.5
"""A Ray task runs consecutive jobs for about this long once their cost is known: Ray's cost per
task then vanishes even beside 20 ms episodes, and a slow job still runs alone."""


def _call(fn: Callable[[Any], Any], jobs: list[Any]) -> tuple[list[Any], float]:
    """A Ray task: some jobs, one after another (module-level, so every worker imports the same
    function); their results and the seconds they took."""
    started = time.perf_counter()
    results = [fn(job) for job in jobs]
    return results, time.perf_counter() - started


PRELOADED = ("torch", "mujoco")
"""Heavy libraries a new Ray worker imports at start when the driver has them (besides the
driver's own dcbf_zoo modules)."""


def _preload(modules: list[str]) -> Callable[[], None]:
    """Ray's worker set-up hook: import `modules` when a worker starts, so that a Ray worker
    begins as a forked local one does, with what the driver had loaded (a barrier's torch, the
    job's modules), and that cost is start-up rather than its first job's. A module that will
    not import is left for the job itself to report."""

    def import_the_drivers_modules() -> None:
        for name in modules:
            try:
                importlib.import_module(name)
            except ImportError:
                pass

    return import_the_drivers_modules


def ray_session(executor: Executor, workers: int):
    """The `ray` module, connected: to the instance this process already has, else to
    `executor.address`, else to a new local instance with `workers` CPUs (kept for the process;
    Ray shuts it down at exit). Workers of the instance or job started here first import what
    this process has loaded of dcbf_zoo and of PRELOADED."""
    ray = _import_ray()
    if not ray.is_initialized():
        # An instance started here reports nothing to anyone: Ray's hourly usage report is on by
        # default, so it is turned off unless the user has said otherwise (RAY_USAGE_STATS_ENABLED=1).
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        loaded = sorted(m for m in list(sys.modules) if m in PRELOADED or m.startswith("dcbf_zoo."))
        quiet = {"logging_level": logging.WARNING, "log_to_driver": True, "runtime_env": {"worker_process_setup_hook": _preload(loaded)}}
        _check_listening(executor)
        try:
            if executor.address is None:  # "local": always a new instance, never a cluster found by chance
                ray.init(address="local", num_cpus=workers, include_dashboard=False, **quiet)
            else:
                ray.init(address=executor.address, **quiet)
        except (ConnectionError, RuntimeError, ValueError) as error:
            where = executor.address or "a new local instance"
            raise ExecutorError(f"could not start Ray ({where}): {' '.join(str(error).split())[:300]}") from None
    return ray


def _check_listening(executor: Executor, retry_every: float = 0.25) -> None:
    """Refuse, within `connect_timeout`, a cluster address where nothing answers: `ray.init`
    itself retries such an address for minutes. A refused connection is tried again until the
    timeout (a head started a moment ago may not listen yet); a listener that is not Ray is left
    to Ray."""
    if executor.address in (None, "auto"):
        return
    host, _, port = executor.address.removeprefix("ray://").rpartition(":")
    deadline = time.monotonic() + executor.connect_timeout
    while True:
        try:
            left = max(deadline - time.monotonic(), 0.01)
            socket.create_connection((host.strip("[]"), int(port)), timeout=left).close()
            return
        except OSError as error:  # refused, unreachable, unknown host, or no answer in time
            if time.monotonic() + retry_every >= deadline or isinstance(error, (TimeoutError, socket.gaierror)):
                reason = "no answer" if isinstance(error, TimeoutError) else " ".join(str(error).split()) or type(error).__name__
                raise ExecutorError(
                    f"could not reach Ray at {executor.address} within {executor.connect_timeout:g} s ({reason}); "
                    "expected a running Ray cluster there (start one with `ray start --head`, or raise --connect-timeout)"
                ) from None
            time.sleep(retry_every)


def _ray_map(fn, jobs: Sequence[Any], workers: int, executor: Executor, stage) -> Iterator[Any]:
    """Ray tasks over jobs, `workers` tasks in flight, the driver staging every result. The first
    tasks hold one job each; later ones as many as take about TASK_SECONDS at the mean cost so
    far, leaving at least two tasks per worker for what remains (so that none ends long after
    the others). A task whose worker dies is rerun whole: its results come back once or never."""
    if not jobs:
        return
    ray = ray_session(executor, workers)
    task = ray.remote(_call).options(num_cpus=1, max_retries=executor.retries, retry_exceptions=False)
    todo, taken = list(jobs), 0
    running: dict[Any, list[Any]] = {}
    cost = {"seconds": 0.0, "jobs": 0}

    def submit() -> None:
        nonlocal taken
        left = len(todo) - taken
        if left == 0:
            return
        size = 1
        if cost["jobs"]:
            per_job = max(cost["seconds"] / cost["jobs"], 1e-6)
            size = max(1, min(int(TASK_SECONDS / per_job), left // (2 * workers)))
        chunk = todo[taken : taken + size]
        taken += size
        running[task.remote(fn, chunk)] = chunk

    try:
        for _ in range(max(1, workers)):
            submit()
        while running:
            (ref,), _ = ray.wait(list(running), num_returns=1)
            chunk = running.pop(ref)
            results, seconds = _ray_result(ray, ref, executor)
            cost["seconds"] += seconds
            cost["jobs"] += len(chunk)
            submit()  # keep the workers busy while these results are staged
            for job, result in zip(chunk, results):
                yield result if stage is None else stage(job, result)
    finally:
        for ref in running:  # a failure, Ctrl-C or a consumer that stopped: nothing left running
            ray.cancel(ref, force=True)


def _first_line(error: BaseException) -> str:
    text = next((line.strip() for line in str(error).splitlines() if line.strip()), "")
    return f"{type(error).__name__}: {text[:200]}"


def _ray_result(ray, ref, executor: Executor) -> Any:
    """A task's result; the job's own exception as itself, a worker that could not run it or
    died as one line (ExecutorError, WorkerLost)."""
    try:
        return ray.get(ref)
    except ray.exceptions.RayTaskError as error:
        cause = error.cause if isinstance(error.cause, BaseException) else error
        if isinstance(cause, ray.exceptions.RayError):  # e.g. the job's function would not unpickle there
            raise ExecutorError(
                f"a Ray worker could not run a job ({_first_line(cause)}); every node needs dcbf_zoo installed as on this machine"
            ) from None
        raise cause from None
    except ray.exceptions.RayError as error:
        raise WorkerLost(
            f"a Ray worker died running a job, which did not finish in {executor.retries + 1} tries "
            f"({_first_line(error)}); the run stopped"
        ) from None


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
    executor: Executor | None = None,
    stage: Callable[[Any, Any], Any] | None = None,
) -> Iterator[Any]:
    """Yield fn(job) (or, with `stage`, stage(job, fn(job))) for every job, on `executor` (default
    local worker processes), with a bar over `done + len(jobs)` (done: finished by an earlier run).

    `stage` keeps a result on the driver's disk: a local worker runs it, a Ray task's result is
    returned and staged by this process (a cluster's nodes need not share the driver's disk)."""
    executor = executor or Executor()
    executor.check()
    bar = progress_bar(progress, done + len(jobs), done, desc, unit)
    try:
        for result in map_jobs(fn, jobs, workers, executor, stage):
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
