"""Collecting episodes into a dataset with worker processes, resumably.

Each finished episode is staged at once as `.staging/<run>/episode_<k>.npz` (written to a
temporary name, then renamed), so a run killed at any moment keeps every episode it finished.
`resume=True` reruns only the missing ones; when all are staged, they are assembled into one
part and committed (see `store.transaction`). Episode k of a run with seed S is built from
`episode_seed(S, k)`, so a resumed run collects exactly the episodes an uninterrupted one would.
A local worker stages its own episode; a Ray task returns it and the driver stages it (see
`jobs.run_jobs`), so the part's bytes do not depend on the executor.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from dcbf_zoo.control import make_controller
from dcbf_zoo.data.format import DatasetError
from dcbf_zoo.data.staging import load_staged, stage_record
from dcbf_zoo.data.store import episodes_to_arrays, open_staging, run_id, transaction
from dcbf_zoo.jobs import RUN_FILE, Executor, Staging, run_jobs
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
        object.__setattr__(self, "scene", named_models(self.scene))

    @property
    def config(self) -> SceneConfig:
        return SceneConfig.from_dict(self.scene)


def named_models(scene: dict[str, Any]) -> dict[str, Any]:
    """`scene` (a SceneConfig's dict) with the models of its library named: a scene of
    `objects_from` without `object_names` gets the names of every object the library holds, so the
    dataset records which model each object is (`episodes/model` indexes these names) and a
    rebuild finds the same models even if the library gains some."""
    if not scene.get("objects_from") or scene.get("object_names"):
        return scene
    config = SceneConfig.from_dict(scene)
    return {**scene, "object_names": tuple(o.name for o in config.library_objects())}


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


def _legacy_collection(request: CollectRequest) -> Callable[[dict[str, Any]], dict[str, Any] | None]:
    """Recognises the part this collection committed before runs were recorded, by the settings
    its producer kept."""
    run = collection_run(request)

    def recognise(manifest: dict[str, Any]) -> dict[str, Any] | None:
        for entry in manifest["parts"]:
            p = entry["producer"]
            if "run" in p or p.get("type") != "policy":
                continue
            if _run_of(p.get("scene_config"), p.get("episodes"), p.get("name"), p.get("seed")) == run:
                return entry
        return None

    return recognise


def _open_staging(staging: Staging, resume: bool) -> set[int]:
    if resume and not staging.folder.exists():
        _refuse_resume_of_another(staging)
    return open_staging(staging, resume)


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
    if executor is not None:
        executor.connect(workers)  # before the transaction: waiting for a cluster must not hold the lock
    with transaction(root, collection_run(request), recognise=_legacy_collection(request)) as tx:
        if tx.committed:  # a rerun, or a resume of a run killed after its commit
            return tx.committed
        staging = tx.staging(request.__dict__, EPISODE_FILE, what="collection")
        done = _open_staging(staging, resume)
        jobs = [
            (request.scene, request.policy, episode_seed(request.seed, k), k, str(staging.path(k)))
            for k in range(request.episodes)
            if k not in done
        ]
        episodes = run_jobs(_run_one, jobs, workers, progress, desc=f"collect {tx.part_id}", done=len(done), executor=executor, stage=_stage_one)
        for k in episodes:
            if on_episode is not None:
                on_episode(k)
        records = [load_staged(staging.path(k))[0] for k in range(request.episodes)]
        producer = {"type": "policy", "name": request.policy, "seed": request.seed, "episodes": request.episodes, "scene_config": request.scene}
        return tx.commit(
            episodes_to_arrays(records),
            kind="base" if tx.begins_dataset else "episodes",
            producer=producer,
            config=request.config,
            command=command,
            info=info,
        )
