"""Collecting episodes into a dataset with worker processes, resumably.

Each finished episode is staged at once as `.staging/<run>/episode_<k>.npz` (written to a
temporary name, then renamed), so a run killed at any moment keeps every episode it finished.
`resume=True` reruns only the missing ones; when all are staged, they are assembled into one
part and committed (see `store.commit_part`). Episode k of a run with seed S is built from
`episode_seed(S, k)`, so a resumed run collects exactly the episodes an uninterrupted one would.
A local worker stages its own episode; a Ray task returns it and the driver stages it (see
`jobs.run_jobs`), so the part's bytes do not depend on the executor.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from dcbf_zoo.control import make_controller
from dcbf_zoo.data.format import BASE_ID, MANIFEST, STAGING_DIR, DatasetError
from dcbf_zoo.data.staging import load_staged, stage_record
from dcbf_zoo.data.store import (
    finish_interrupted_commit,
    commit_part,
    episodes_to_arrays,
    new_manifest,
    next_part_id,
    read_manifest,
    run_id,
    staging_folder,
    writer_lock,
)
from dcbf_zoo.jobs import RUN_FILE, Executor, Staging, StagingError, run_jobs
from dcbf_zoo.rollout.episode import EpisodeRecord, run_episode
from dcbf_zoo.sim.config import SceneConfig

EPISODE_FILE = "episode_{k:06d}.npz"


def episode_seed(seed: int, k: int) -> int:
    """The scene/task seed of episode `k` of a collection run seeded `seed`."""
    return int(np.random.SeedSequence([seed, k]).generate_state(1, dtype=np.uint32)[0])


@dataclass(frozen=True)
class CollectRequest:
    """What a collection run makes; a resumed run must ask for the same."""

    scene: dict[str, Any]
    """SceneConfig as a dict."""
    episodes: int
    """Number of episodes."""
    policy: str = "backstep"
    """Collection policy: a baseline controller's name (the paper's is back-stepping)."""
    seed: int = 0
    """Seed of the run; episode k uses a seed derived from it."""

    def __post_init__(self) -> None:
        if self.episodes < 1:
            raise ValueError(f"episodes={self.episodes}: expected at least 1")

    @property
    def config(self) -> SceneConfig:
        return SceneConfig.from_dict(self.scene)


def _run_one(job: tuple[dict[str, Any], str, int, int, str]) -> EpisodeRecord:
    """Worker: run episode `k`."""
    scene, policy, seed, _, _ = job
    config = SceneConfig.from_dict(scene)
    _, record = run_episode(config, seed, make_controller(policy, config))
    return record


def _stage_one(job: tuple[dict[str, Any], str, int, int, str], record: EpisodeRecord) -> int:
    """Stage episode `k` (in a local worker, or in the driver for a Ray task); returns k when it is on disk."""
    _, _, _, k, staged_path = job
    stage_record(Path(staged_path), record)
    return k


def collection_run(request: CollectRequest) -> str:
    """The run id of a collection: the same scene, episodes, policy and seed are the same run."""
    return _run_of(request.scene, request.episodes, request.policy, request.seed)


def _run_of(scene: Any, episodes: Any, policy: Any, seed: Any) -> str:
    try:  # the full scene, so that a field added to SceneConfig later (at its default) is the same scene
        scene = SceneConfig.from_dict(scene).to_dict()
    except (TypeError, ValueError):
        pass
    return run_id("collect", {"scene": scene, "episodes": episodes, "policy": policy, "seed": seed})


def _already_collected(manifest: dict[str, Any], request: CollectRequest) -> dict[str, Any] | None:
    """The part this collection already committed. Parts written before runs were recorded are
    recognised by the settings their producer kept."""
    run = collection_run(request)
    for entry in manifest["parts"]:
        p = entry["producer"]
        legacy = _run_of(p.get("scene_config"), p.get("episodes"), p.get("name"), p.get("seed")) if p.get("type") == "policy" else None
        if p.get("run", legacy) == run:
            return entry
    return None


def _open_staging(staging: Staging, resume: bool) -> set[int]:
    if resume and not staging.folder.exists():
        _refuse_resume_of_another(staging)
    try:
        return staging.open(resume)
    except StagingError as error:
        raise DatasetError(str(error)) from None


def _refuse_resume_of_another(staging: Staging) -> None:
    """`--resume` of settings no interrupted collection had, while one with other settings is staged:
    say which settings differ rather than start a new run beside it."""
    for run_file in sorted(staging.folder.parent.glob(f"*/{RUN_FILE}")):
        try:
            found = json.loads(run_file.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(found, dict) and "policy" in found:  # a collection's settings
            differ = sorted(k for k in set(found) | set(staging.settings) if found.get(k) != staging.settings.get(k))
            raise DatasetError(
                f"{run_file.parent}: the interrupted collection staged here had other settings ({', '.join(differ)}); "
                "rerun it with the same settings to finish it, or delete that folder to start over"
            )


def collect(
    root: str | Path,
    request: CollectRequest,
    workers: int = 1,
    resume: bool = False,
    progress: bool = True,
    on_episode: Callable[[int], None] | None = None,
    command: str | None = None,
    info: dict[str, Any] | None = None,
    executor: Executor | None = None,
) -> dict[str, Any]:
    """Collect `request.episodes` episodes into dataset `root` as its next part; returns its manifest entry.

    The first collection into a folder makes the `base` part; a later one adds an episode delta.
    `command` (the command line that asked for it) is recorded with the producer; `info`
    updates the dataset-level facts of the card. `executor` runs the episodes (default: local
    worker processes); the part is the same whichever runs them.
    """
    root = Path(root)
    with writer_lock(root):
        manifest = read_manifest(root) if (root / MANIFEST).exists() else new_manifest(root.name)
        finish_interrupted_commit(root, manifest)
        done_before = _already_collected(manifest, request)
        if done_before is not None:  # a rerun, or a resume of a run killed after its commit
            return {**done_before, "already_committed": True}
        part_id = next_part_id(manifest)
        staging = Staging(staging_folder(root, collection_run(request)), request.__dict__, EPISODE_FILE, what="collection")
        done = _open_staging(staging, resume)
        jobs = [
            (request.scene, request.policy, episode_seed(request.seed, k), k, str(staging.path(k)))
            for k in range(request.episodes)
            if k not in done
        ]
        episodes = run_jobs(_run_one, jobs, workers, progress, desc=f"collect {part_id}", done=len(done), executor=executor, stage=_stage_one)
        for k in episodes:
            if on_episode is not None:
                on_episode(k)
        records = [load_staged(staging.path(k))[0] for k in range(request.episodes)]
        producer = {
            "type": "policy",
            "name": request.policy,
            "seed": request.seed,
            "episodes": request.episodes,
            "scene_config": request.scene,
            "run": collection_run(request),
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
        shutil.rmtree(staging.folder)
        return entry
