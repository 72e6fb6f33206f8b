"""Collecting episodes into a dataset with worker processes, resumably.

Each finished episode is staged at once as `.staging/<part>/episode_<k>.npz` (written to a
temporary name, then renamed), so a run killed at any moment keeps every episode it finished.
`resume=True` reruns only the missing ones; when all are staged, they are assembled into one
part and committed (see `store.commit_part`). Episode k of a run with seed S is built from
`episode_seed(S, k)`, so a resumed run collects exactly the episodes an uninterrupted one would.
"""

from __future__ import annotations

import json
import multiprocessing
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from dcbf_zoo.data.atomic import atomic_write_bytes, atomic_write_text
from dcbf_zoo.data.format import BASE_ID, MANIFEST, STAGING_DIR, DatasetError
from dcbf_zoo.data.store import commit_part, episodes_to_arrays, new_manifest, next_part_id, read_manifest, writer_lock
from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.episode import EpisodeRecord
from dcbf_zoo.sim.scene import SceneSpec
from dcbf_zoo.sim.tasks import Task

RUN_FILE = "run.json"


def episode_seed(seed: int, k: int) -> int:
    """The scene/task seed of episode `k` of a collection run seeded `seed`."""
    return int(np.random.SeedSequence([seed, k]).generate_state(1, dtype=np.uint32)[0])


@dataclass(frozen=True)
class CollectRequest:
    """What a collection run makes; a resumed run must ask for the same."""

    scene: dict[str, Any]
    policy: str
    episodes: int
    seed: int

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"episodes={self.episodes}: expected at least 1")

    @property
    def config(self) -> SceneConfig:
        return SceneConfig.from_dict(self.scene)


def _staged_path(staging: Path, k: int) -> Path:
    return staging / f"episode_{k:06d}.npz"


SPEC_FIELDS = ("positions", "radius", "height", "mass", "static_friction", "dynamic_friction")


def stage_record(path: Path, record: EpisodeRecord, **extra: np.ndarray) -> None:
    """Write an episode (and any extra arrays) as npz: numbers only, loadable without pickles.

    Not fsync'd: staging guards against a killed process; a rerun redoes what a power cut lost."""
    import io

    buffer = io.BytesIO()
    np.savez(
        buffer,
        seed=np.int64(record.seed),
        robot=record.robot,
        actions=record.actions,
        objects=record.objects,
        states=record.states,
        start=record.task.start,
        goal=record.task.goal,
        **{f"spec_{name}": getattr(record.spec, name) for name in SPEC_FIELDS},
        **extra,
    )
    atomic_write_bytes(path, buffer.getvalue(), durable=False)


def load_staged(path: Path) -> tuple[EpisodeRecord, dict[str, np.ndarray]]:
    """A staged episode and its extra arrays."""
    with np.load(path, allow_pickle=False) as data:
        spec = SceneSpec(**{name: data[f"spec_{name}"] for name in SPEC_FIELDS})
        record = EpisodeRecord(
            seed=int(data["seed"]),
            spec=spec,
            task=Task(start=data["start"], goal=data["goal"]),
            robot=data["robot"],
            actions=data["actions"],
            objects=data["objects"],
            states=data["states"],
        )
        known = {"seed", "robot", "actions", "objects", "states", "start", "goal", *(f"spec_{n}" for n in SPEC_FIELDS)}
        return record, {k: data[k] for k in data.files if k not in known}


def _run_one(job: tuple[dict[str, Any], str, int, int, str]) -> int:
    """Worker: run episode `k` and stage it; returns k when it is on disk."""
    from dcbf_zoo.control import make_controller
    from dcbf_zoo.sim.episode import run_episode

    scene, policy, seed, k, staging = job
    config = SceneConfig.from_dict(scene)
    _, record = run_episode(config, seed, make_controller(policy, config))
    stage_record(_staged_path(Path(staging), k), record)
    return k


def _staged_episodes(staging: Path) -> set[int]:
    return {int(p.stem.split("_")[1]) for p in staging.glob("episode_*.npz")}


def _prepare_staging(staging: Path, request: CollectRequest, resume: bool) -> set[int]:
    run_file = staging / RUN_FILE
    wanted = json.dumps(request.__dict__, sort_keys=True)
    if run_file.exists():
        staged = _staged_episodes(staging)
        if not resume:
            raise DatasetError(
                f"{staging}: an interrupted collection with {len(staged)} finished episodes is staged here; "
                "rerun with --resume to finish it, or delete that folder to start over"
            )
        found, asked = json.loads(run_file.read_text()), json.loads(wanted)
        if found != asked:
            differ = sorted(k for k in set(found) | set(asked) if found.get(k) != asked.get(k))
            raise DatasetError(f"{staging}: --resume with different settings ({', '.join(differ)}) than the interrupted run")
        return staged
    staging.mkdir(parents=True, exist_ok=True)
    atomic_write_text(run_file, wanted)
    return set()


def collect(
    root: str | Path,
    request: CollectRequest,
    workers: int = 1,
    resume: bool = False,
    progress: bool = True,
    on_episode: Callable[[int], None] | None = None,
    command: str | None = None,
    info: dict[str, Any] | None = None,
) -> dict[str, Any]:
    """Collect `request.episodes` episodes into dataset `root` as its next part; returns its manifest entry.

    The first collection into a folder makes the `base` part; a later one adds an episode delta.
    `command` (the command line that asked for it) is recorded with the producer; `info`
    updates the dataset-level facts of the card.
    """
    root = Path(root)
    with writer_lock(root):
        manifest = read_manifest(root) if (root / MANIFEST).exists() else new_manifest(root.name)
        part_id = next_part_id(manifest)
        staging = root / STAGING_DIR / part_id
        done = _prepare_staging(staging, request, resume)
        todo = [k for k in range(request.episodes) if k not in done]
        jobs = [(request.scene, request.policy, episode_seed(request.seed, k), k, str(staging)) for k in todo]
        bar = _progress(progress, request.episodes, len(done), f"collect {part_id}")
        try:
            for k in map_jobs(_run_one, jobs, workers):
                bar.update(1)
                if on_episode is not None:
                    on_episode(k)
        finally:
            bar.close()
        records = [load_staged(_staged_path(staging, k))[0] for k in range(request.episodes)]
        producer = {
            "type": "policy",
            "name": request.policy,
            "seed": request.seed,
            "episodes": request.episodes,
            "scene_config": request.scene,
        }
        if command:
            producer["command"] = command
        entry = commit_part(
            root,
            episodes_to_arrays(records),
            kind="base" if part_id == BASE_ID else "episodes",
            producer=producer,
            config=request.config,
            info=info,
        )
        shutil.rmtree(staging)
        return entry


def map_jobs(fn: Callable, jobs: list, workers: int):
    """fn over jobs, in this process or in `workers` worker processes (results in completion order)."""
    if workers <= 1 or len(jobs) <= 1:
        yield from map(fn, jobs)
        return
    context = multiprocessing.get_context("fork" if "fork" in multiprocessing.get_all_start_methods() else "spawn")
    with context.Pool(processes=workers) as pool:
        yield from pool.imap_unordered(fn, jobs, chunksize=1)


class _NoBar:
    def update(self, n: int) -> None:
        pass

    def close(self) -> None:
        pass


def _progress(enabled: bool, total: int, initial: int, desc: str):
    if not enabled:
        return _NoBar()
    from tqdm import tqdm

    return tqdm(total=total, initial=initial, desc=desc, unit="episode")
