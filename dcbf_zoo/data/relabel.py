"""Hold labels: "safe" means the robot could stop after this move and nothing would tip.

The paper's label of a sample (t, i) looks one control step ahead: unsafe iff object i's tilt
at t + 1 reaches 15 deg. At a 0.04 s control period that step barely depends on the robot's
move: a bottle pushed past its tipping point keeps falling for several steps after the push
stops, so the last one-step-safe sample of a fall is already lost whatever the robot does
(`benchmarks/physics.py labels` measures it). A barrier fitted to one-step labels learns
the bottle's own tilt and little of the robot's position, and vetoes too late.

A hold label looks further: it restores the full MuJoCo state saved at step t + 1 (after the
sample's move), lets the robot stand still for `hold` control steps, and calls the sample
unsafe iff the object's tilt reaches 15 deg at t + 1 or at any step of the hold. Its safe set
is the set of states from which stopping is a safe fallback, a control-invariant set by
construction (standing still is always an available action), and the robot's move now decides
the label: pushing a leaning bottle one more centimetre makes it fall, stopping does not.

Relabelling writes a labels-only delta: an override for every sample whose hold label differs
from its label at that version, keyed (part, step, object) as every override is. The episodes
and their bytes are untouched, and an earlier version still reads its own labels.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dcbf_zoo.data.dataset import open_dataset
from dcbf_zoo.data.format import DatasetError
from dcbf_zoo.data.store import label_overrides, labels_only, run_id, transaction, transition_rows
from dcbf_zoo.data.transitions import label_grid
from dcbf_zoo.jobs import Executor, run_jobs
from dcbf_zoo.rollout.hold import hold_labels


@dataclass(frozen=True)
class HoldLabelConfig:
    hold: int = 10
    """Control steps of standing still after the sample's move (10 = 0.4 s at the default period)."""

    def __post_init__(self) -> None:
        if not (isinstance(self.hold, int) and 1 <= self.hold <= 250):
            raise ValueError(f"hold={self.hold!r}: expected an integer number of control steps in [1, 250]")


def episode_hold_labels(part, episode: int, hold: int) -> tuple[np.ndarray, np.ndarray]:
    """Hold labels of one episode: (steps (K,), labels (K, N) int8) for its transition steps."""
    rows = part.episode_rows(episode)
    context = part.context_rows(episode)
    steps = transition_rows(np.array([rows.stop - rows.start]), np.array([context])) + rows.start
    return steps, hold_labels(part.scene_spec(episode), part.scene_config, part.sim_states(steps + 1), hold)


def _job(args: tuple[str, str, int, int, int]) -> tuple[int, int, np.ndarray, np.ndarray]:
    root, version, part_index, episode, hold = args
    part = open_dataset(root, version, verify=False).parts[part_index]  # the driver verified this version
    steps, labels = episode_hold_labels(part, episode, hold)
    return part_index, episode, steps, labels


def current_labels(version) -> dict[int, np.ndarray]:
    """Each episode part's label grid (steps, objects) at `version`: one-step truth, then overrides."""
    overrides = version.overrides()
    return {p.index: label_grid(p.read("steps/objects"), p.index, overrides) for p in version.parts if p.n_steps > 0}


def _newest_by_this_rule(manifest: dict[str, Any], config: HoldLabelConfig, version: str | None) -> dict[str, Any] | None:
    """The newest part when it is this rule's own labels delta of the version below it: relabelling
    the newest version again then changes nothing, so the rollouts are not run again."""
    newest = manifest["parts"][-1]
    p = newest["producer"]
    if version not in (None, newest["id"]) or p.get("type") != "relabel" or p.get("settings") != asdict(config):
        return None
    return newest if p.get("source_version") == newest["parent"] else None


def _check_newest(root: Path, manifest: dict[str, Any], version: str) -> None:
    newest = manifest["parts"][-1]["id"]
    if newest != version:
        raise DatasetError(
            f"{root}: cannot relabel version {version!r}: a labels delta is appended after the newest "
            f"part ({newest!r}), so only the newest version can be relabelled"
        )


def relabel(
    root: str | Path,
    config: HoldLabelConfig,
    version: str | None = None,
    workers: int = 1,
    progress: bool = True,
    command: str | None = None,
    executor: Executor | None = None,
) -> dict[str, Any] | None:
    """Hold-label every transition of `root` at `version` and commit the changes as a labels-only
    delta. Returns its manifest entry (with `already_committed` when this very run committed it
    before), or None when no label changes (nothing is written). `executor` runs the episodes'
    look-aheads (default: local worker processes); its workers read the dataset at `root`, so on
    a cluster that folder must be at the same path on every node."""
    root = Path(root)
    ds_version = open_dataset(root, version)
    ds_version.require_states("relabelling by hold")
    run = run_id("relabel", {"settings": asdict(config), "version": ds_version.version, "checksum": ds_version.checksum})
    if executor is not None:
        executor.connect(workers)  # before the transaction: waiting for a cluster must not hold the lock
    with transaction(root, run, recognise=lambda manifest: _newest_by_this_rule(manifest, config, version)) as tx:
        if tx.committed:
            return tx.committed
        _check_newest(root, tx.manifest, ds_version.version)
        changed, unsafe, total = _changed_labels(root, ds_version, config, workers, progress, executor)
        if len(changed["label"]) == 0:
            return None
        label = changed["label"]
        producer = {
            "type": "relabel",
            "rule": "hold",
            "settings": asdict(config),
            "source_version": ds_version.version,
            "hold_unsafe": unsafe,
            "labelled": total,
            "to_unsafe": int(label.sum()),
            "to_safe": int(len(label) - label.sum()),
        }
        base = ds_version.parts[0]
        return tx.commit(labels_only(_as_overrides(changed)), kind="labels", producer=producer, config=base.scene_config, command=command)


def _changed_labels(root: Path, ds_version, config: HoldLabelConfig, workers: int, progress: bool, executor: Executor | None):
    """The samples whose hold label differs from their label at `ds_version`, sorted by key
    ({part, step, object, label}: (M,) each), and the numbers of hold-unsafe and labelled samples."""
    grids = current_labels(ds_version)
    jobs = [
        (str(root.absolute()), ds_version.version, part.index, episode, config.hold)
        for part in ds_version.parts
        if part.n_steps > 0
        for episode in range(part.n_episodes)
    ]
    if not jobs:
        raise DatasetError(f"{root}@{ds_version.version}: no episodes to relabel")
    changed: list[tuple[np.ndarray, ...]] = []
    unsafe = total = 0
    for part_index, _, steps, labels in run_jobs(_job, jobs, workers, progress, desc=f"hold labels ({config.hold} steps)", executor=executor):
        old = grids[part_index][steps]
        diff = np.argwhere(labels != old)
        step_ids, obj_ids = steps[diff[:, 0]], diff[:, 1]
        changed.append((np.full(len(diff), part_index), step_ids, obj_ids, labels[diff[:, 0], diff[:, 1]]))
        unsafe += int(labels.sum())
        total += labels.size
    part, step, obj, label = (np.concatenate(c) for c in zip(*changed))
    # episodes finish in any order (workers, executors): the delta lists its overrides by key
    order = np.lexsort((obj, step, part))
    return {"part": part[order], "step": step[order], "object": obj[order], "label": label[order]}, unsafe, total


def _as_overrides(changed: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    return label_overrides(changed["part"], changed["step"], changed["object"], changed["label"])
