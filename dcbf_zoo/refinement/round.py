"""One refinement round (paper Sec. V-C; DESIGN §2 "Refinement"), written as one dataset delta.

1. Cut every sample of the version and score it with the barrier; keep those with |B| <= band
   (`both`), only B in [-band, 0] (`unsafe-only`, more conservative) or only [0, band]
   (`safe-only`, less conservative), leaving out objects already past 15° at the sample's step;
   draw `samples` of them with the seed.
2. For each: rebuild its episode's scene from the stored parameters, restore the full MuJoCo
   state saved at that step, and apply the safest control u = argmax_u B_global(r + u) over the
   candidate set, the barrier scoring every object of the full scene, for `steps` steps.
3. Every new step is recorded with its full state and labelled by the simulator (ground truth).
   Each re-simulated episode carries the stored states before the restored step as context
   rows (`episodes/context`), so its windows see the real history.

Finished re-simulations are staged like collection; rerunning the same round resumes it and
produces the same delta (selection and control are deterministic, torch runs on one thread).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dcbf_zoo.barriers.inference import global_barrier, transition_values
from dcbf_zoo.data.dataset import open_dataset
from dcbf_zoo.data.format import DatasetError
from dcbf_zoo.data.staging import load_staged, stage_record
from dcbf_zoo.data.store import episodes_to_arrays, label_overrides, open_staging, run_id, transaction, version_checksum
from dcbf_zoo.data.transitions import TransitionConfig, build_transitions
from dcbf_zoo.jobs import Executor, Staging, run_jobs
from dcbf_zoo.rollout.episode import EpisodeRecord
from dcbf_zoo.rollout.hold import hold_labels
from dcbf_zoo.runtime.candidates import candidate_actions
from dcbf_zoo.sim.scene import scene_geometry
from dcbf_zoo.sim.tasks import SAFETY_THRESHOLD_DEG
from dcbf_zoo.sim.world import ClutterWorld
from dcbf_zoo.zoo.reference import BarrierReference

MODES = ("both", "unsafe-only", "safe-only")
LENGTHS = 4
"""Step lengths of the safest control's candidate grid (the filter's default grid has 4 too)."""
RESIM_FILE = "resim_{k:06d}.npz"


@dataclass(frozen=True)
class RefineConfig:
    band: float = 0.05
    """delta: samples with |B| <= band are near the boundary."""
    steps: int = 4
    """s: control steps of the safest control from each restored state."""
    samples: int = 200
    """How many near-boundary samples to re-simulate."""
    mode: str = "both"
    """both (|B| <= band), unsafe-only (B in [-band, 0], more conservative) or safe-only (B in [0, band])."""
    seed: int = 0
    """Seed of the draw of `samples` among the near-boundary samples."""
    candidates: int = 64
    """Size of the safest control's candidate grid: candidates / 4 headings x 4 step lengths up to
    the scene's max step, plus the zero action (the filter's default grid, 64 = 16 x 4)."""
    branches: int = 1
    """Re-simulations per selected state. 1 is the paper's (safest control only); with B > 1,
    branches 1..B-1 first take a full step at headings spread evenly from "towards the sampled
    object", then the safest control: counterfactual robot moves from the same history."""
    hold: int = 0
    """0 labels the new steps by the one-step truth (the paper's); H > 0 by the hold rule of
    `dcbf relabel` (unsafe when H steps of standing still after the move let the object reach
    15 deg), written as the delta's own label overrides, for a dataset relabelled that way."""

    def __post_init__(self) -> None:
        if not self.band > 0:
            raise ValueError(f"band={self.band}: expected a positive number")
        if not (isinstance(self.steps, int) and 1 <= self.steps <= 100):
            raise ValueError(f"steps={self.steps}: expected an integer in [1, 100]")
        if not (isinstance(self.samples, int) and self.samples >= 1):
            raise ValueError(f"samples={self.samples}: expected a positive integer")
        if self.mode not in MODES:
            raise ValueError(f"mode={self.mode!r}: expected one of {MODES}")
        if not (isinstance(self.branches, int) and 1 <= self.branches <= 64):
            raise ValueError(f"branches={self.branches}: expected an integer in [1, 64]")
        if not (isinstance(self.hold, int) and 0 <= self.hold <= 250):
            raise ValueError(f"hold={self.hold}: expected an integer number of control steps in [0, 250]")


def load_refining_barrier(name_or_checkpoint: str | Path):
    """A barrier from a published name/folder or a training checkpoint, and its producer id."""
    reference = BarrierReference(str(name_or_checkpoint))
    barrier = reference.barrier()
    return barrier, reference.producer(barrier)


def select_samples(version, barrier, config: RefineConfig) -> list[tuple[int, int, int]]:
    """(part index, step row, object) of the near-boundary samples to re-simulate, in a fixed order."""
    transitions = build_transitions(version, TransitionConfig(history=barrier.config.history, free_space_keep=1.0))
    b = transition_values(barrier, transitions)
    ix = transitions.index
    tilt_now = transitions.tracks[ix.track_row, 3]
    if config.mode == "both":
        near = np.abs(b) <= config.band
    elif config.mode == "unsafe-only":
        near = (b <= 0) & (b >= -config.band)
    else:
        near = (b >= 0) & (b <= config.band)
    near &= tilt_now < math.radians(SAFETY_THRESHOLD_DEG)
    chosen = np.flatnonzero(near)
    if len(chosen) > config.samples:
        chosen = np.sort(np.random.default_rng(config.seed).choice(chosen, size=config.samples, replace=False))
    return [(int(ix.part[k]), int(ix.step[k]), int(ix.object[k])) for k in chosen]


def branch_action(robot: np.ndarray, target: np.ndarray, branch: int, branches: int, max_step: float) -> np.ndarray | None:
    """The first action of branch `branch`: None (safest control) for branch 0, else a full step
    at heading angle(target - robot) + 2 pi (branch - 1) / (branches - 1)."""
    if branch == 0:
        return None
    heading = math.atan2(target[1] - robot[1], target[0] - robot[0]) + 2 * math.pi * (branch - 1) / (branches - 1)
    return max_step * np.array([math.cos(heading), math.sin(heading)])


def resimulate(
    part, row: int, barrier, config: RefineConfig, first_action: np.ndarray | None = None
) -> tuple[EpisodeRecord, int]:
    """Restore step `row` of `part`, run the safest control (after `first_action`, if given) for
    `config.steps` steps; the record (context rows first) and its number of context rows."""
    episode = part.episode_of_row(row)
    rows = part.episode_rows(episode)
    history = barrier.config.history
    first = max(rows.start, row - (history - 1))
    robot = list(part.robot(slice(first, row + 1)))
    objects = list(part.objects(slice(first, row + 1)))
    states = list(part.sim_states(slice(first, row + 1)))
    actions = list(part.actions(slice(first, row)))
    spec = part.scene_spec(episode)
    world = ClutterWorld(spec, part.scene_config)
    world.set_state(states[-1])
    max_step = part.scene_config.max_step
    geometry = scene_geometry(spec, part.scene_config) if barrier.config.uses_geometry else None
    for step in range(config.steps):
        window = np.array(objects[-history:])
        if len(window) < history:  # padded as at an episode's start
            window = np.concatenate([np.repeat(window[:1], history - len(window), axis=0), window])
        candidates = candidate_actions(np.zeros(2), config.candidates // LENGTHS, LENGTHS, max_step)
        if step == 0 and first_action is not None:
            u = first_action
        else:
            u = candidates[int(np.argmax(global_barrier(barrier, window, world.robot_xy, candidates, geometry=geometry)))]
        actions.append(world.step(u))
        robot.append(world.robot_xy)
        objects.append(world.object_states())
        states.append(world.get_state())
    record = EpisodeRecord(
        seed=part.seed(episode),
        spec=part.scene_spec(episode),
        task=part.task(episode),
        robot=np.array(robot),
        actions=np.array(actions).reshape(-1, 2),
        objects=np.array(objects),
        states=np.array(states),
    )
    return record, row - first


# -- the round as jobs, staged and committed -------------------------------------------


def _job(args: tuple[str, str | None, str, dict, int, int, int, int, str]) -> tuple[EpisodeRecord, dict[str, np.ndarray]]:
    """Worker: re-simulation k; its record and the extra arrays staged with it."""
    root, version, barrier_ref, settings, k, part_index, row, obj, _ = args
    barrier, _ = load_refining_barrier(barrier_ref)
    part = open_dataset(root, version, verify=False).parts[part_index]  # the driver verified this version
    config = RefineConfig(**settings)
    branch = k % config.branches
    robot = part.robot(row)
    target = part.objects(row)[obj, :2]
    first = branch_action(robot, target, branch, config.branches, part.scene_config.max_step)
    record, context = resimulate(part, row, barrier, config, first_action=first)
    extra = {"context": np.int64(context), "origin": np.array([part_index, row], np.int64)}
    if config.hold:
        # the episode's transitions start at rows context .. end - 2; their moves end one row later
        extra["hold_labels"] = hold_labels(record.spec, part.scene_config, record.states[context + 1 :], config.hold)
    return record, extra


def _stage(args: tuple, result: tuple[EpisodeRecord, dict[str, np.ndarray]]) -> int:
    """Stage re-simulation k (in a local worker, or in the driver for a Ray task); returns k."""
    record, extra = result
    stage_record(Path(args[-1]), record, **extra)
    return args[4]


def own_overrides(part_index: int, lengths: list[int], contexts: list[int], labels: list[np.ndarray]) -> dict[str, np.ndarray]:
    """Label overrides of a new part's own transitions: episode k has lengths[k] rows, the first
    contexts[k] of them context, and labels[k] (lengths[k] - contexts[k] - 1, N)."""
    offsets = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    steps, objects, values = [], [], []
    for offset, context, grid in zip(offsets, contexts, labels):
        rows = offset + context + np.arange(grid.shape[0])
        steps.append(np.repeat(rows, grid.shape[1]))
        objects.append(np.tile(np.arange(grid.shape[1]), grid.shape[0]))
        values.append(grid.reshape(-1))
    steps_, objects_, values_ = (np.concatenate(v) for v in (steps, objects, values))
    return label_overrides(np.full(len(steps_), part_index), steps_, objects_, values_)


def round_run(barrier_id: dict[str, str], config: RefineConfig, version: str, checksum: str) -> dict[str, Any]:
    """What identifies a round (`store.run_id`): the barrier, the settings and the version refined."""
    return {"barrier": barrier_id, "settings": asdict(config), "version": version, "checksum": checksum}


def newest_is_this_round(manifest: dict[str, Any], barrier_id: dict[str, str], config: RefineConfig) -> dict[str, Any] | None:
    """The newest part, when this same round wrote it from the version before it; else None.

    Without --version a round refines the newest version, and once it has committed, the newest
    is its own delta: asked again, the same command would take its own output for new data and
    write r002, r003, ... Its rerun (a crash after the commit included) is the same run, so the
    same result: nothing written. A second round on purpose names the version it refines."""
    if not manifest["parts"]:
        return None
    newest, ids = manifest["parts"][-1], [p["id"] for p in manifest["parts"]]
    source = newest["producer"].get("source_version")
    if newest["kind"] != "refinement" or source not in ids:
        return None
    checksum = version_checksum(manifest["parts"][: ids.index(source) + 1])
    return newest if newest["producer"].get("run") == run_id("refine", round_run(barrier_id, config, source, checksum)) else None


def refine(
    root: str | Path,
    barrier_ref: str,
    config: RefineConfig,
    version: str | None = None,
    workers: int = 1,
    progress: bool = True,
    executor: Executor | None = None,
) -> dict[str, Any]:
    """Run one round on dataset `root` (at `version`, default newest) and commit it as a delta.

    `executor` runs the re-simulations (default: local worker processes); its workers read the
    dataset at `root`, so on a cluster that folder must be at the same path on every node."""
    root = Path(root)
    barrier, producer_id = load_refining_barrier(barrier_ref)
    ds_version = open_dataset(root, version)
    ds_version.require_states("a refinement round")
    if executor is not None:
        executor.connect(workers)  # before the transaction: waiting for a cluster must not block the dataset's other writers
    # the barrier by name and checksum: the same checkpoint under another path is the same run
    barrier_id = {k: producer_id[k] for k in ("name", "checksum")}
    run = round_run(barrier_id, config, ds_version.version, ds_version.checksum)
    recognise = None if version is not None else (lambda manifest: newest_is_this_round(manifest, barrier_id, config))
    with transaction(root, run_id("refine", run), recognise=recognise) as tx:
        if tx.committed:  # this round of this version is in the dataset already
            return tx.committed
        selected = select_samples(ds_version, barrier, config)
        if not selected:  # before any staging: a refused round leaves nothing behind
            raise DatasetError(f"{root}@{ds_version.version}: no sample within the band {config.band} (mode {config.mode})")
        staging = tx.staging(run, RESIM_FILE, what="refinement round")
        source = (str(root.absolute()), ds_version.version, str(barrier_ref), asdict(config))
        jobs, done = _round_jobs(staging, source, selected, config.branches)
        for _ in run_jobs(_job, jobs, workers, progress, desc=f"refine {tx.part_id}", done=done, executor=executor, stage=_stage):
            pass  # each finished re-simulation is staged as it arrives (`_stage`)
        records, contexts, origins, overrides = _staged_round(staging, len(selected) * config.branches, config, tx.part_index)
        producer = {
            "type": "barrier",
            "name": producer_id["name"],
            "checksum": producer_id["checksum"],
            "settings": asdict(config),
            "source_version": ds_version.version,
            "selected": len(selected),
        }
        return tx.commit(
            episodes_to_arrays(records, origins=origins, contexts=contexts, overrides=overrides),
            kind="refinement",
            producer=producer,
            config=ds_version.parts[0].scene_config,
        )


def _round_jobs(staging: Staging, source: tuple, selected: list[tuple[int, int, int]], branches: int) -> tuple[list[tuple], int]:
    """The round's re-simulations not staged yet, as jobs, and how many are staged already (a rerun
    of the same round finishes it). `source`: (dataset folder, version, barrier, settings) that every
    job reads; job k re-simulates selected state k // branches, branch k % branches."""
    done = open_staging(staging, resume=True)
    total = len(selected) * branches
    return [(*source, k, *selected[k // branches], str(staging.path(k))) for k in range(total) if k not in done], len(done)


def _staged_round(staging: Staging, total: int, config: RefineConfig, part_index: int):
    """The `total` staged re-simulations, in job order: their records, context rows, origins
    (part, step) and, for a hold round, the label overrides of the new part (`part_index`)."""
    records, contexts, origins, holds = [], [], [], []
    for k in range(total):
        record, extra = load_staged(staging.path(k))
        # Context rows never start a transition and are never restored: their windows need
        # the object states, not the MuJoCo state, which is most of a row's bytes.
        record.states[: int(extra["context"])] = 0.0
        records.append(record)
        contexts.append(int(extra["context"]))
        origins.append(tuple(int(v) for v in extra["origin"]))
        if config.hold:
            holds.append(extra["hold_labels"])
    overrides = own_overrides(part_index, [len(r.robot) for r in records], contexts, holds) if config.hold else None
    return records, contexts, origins, overrides
