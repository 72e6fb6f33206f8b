"""The refinement loop: R rounds of refine -> fine-tune -> measure, resumable, best kept.

Each round writes one delta (see `round.py`), fine-tunes the previous round's checkpoint on
the new version (input statistics frozen, so the barrier's frame never shifts), and measures:

- on held-out boundary samples (validation episodes of the starting version whose |B| under
  the starting barrier is within the band): the false-safe rate (B >= 0 on unsafe samples)
  and the false-unsafe rate (B < 0 on safe samples);
- on a fixed set of seeded 40-bottle scenes: conservativeness, the fraction of free
  end-effector positions in the clutter (not touching any bottle, so safe by ground truth)
  that B_global rules out after 30 steps of Do Nothing pushing in, and the safe-and-reach rate
  of Do Nothing behind the filter.

The best round is the one with the highest safe-and-reach on those seeded scenes (their seeds
lie apart from the benchmark's), ties broken by balanced accuracy on the held-out boundary
samples (1 - (false-safe + false-unsafe) / 2), then by the later round.
State lives in `out_dir/state.json`, rewritten after each round; a rerun skips finished rounds.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from dcbf_zoo.data.dataset import open_dataset
from dcbf_zoo.data.transitions import TransitionSet
from dcbf_zoo.evaluation.closed_loop import filtered_episodes, rates, scene_for
from dcbf_zoo.evaluation.value_map import scene_objects_geometry, scene_window, value_map
from dcbf_zoo.files import atomic_write_text
from dcbf_zoo.jobs import Executor
from dcbf_zoo.runtime.filter import torch_threads
from dcbf_zoo.refinement.round import RefineConfig, barrier_values, load_refining_barrier, refine
from dcbf_zoo.zoo.reference import BarrierReference


@dataclass(frozen=True)
class FinetuneConfig:
    epochs: int = 3
    """Fine-tuning epochs per round; the epoch with the best validation balanced accuracy is kept."""
    lr: float = 5e-4
    """Learning rate of the fine-tuning."""
    sigma: float = 0.01
    """Robustness margin of the decrease loss L_d (paper Sec. V-B)."""
    batch_size: int = 1024
    """Samples per batch."""


@dataclass(frozen=True)
class EvalConfig:
    objects: int = 40
    """Bottles in the loop's own closed-loop scenes."""
    episodes: int = 10
    """How many seeded scenes (their seeds lie apart from the benchmark's)."""
    seed: int = 1000
    """Scene k is task seed + k."""
    grid: int = 41
    """Value-map lattice (grid x grid) for the conservativeness measure."""
    push_steps: int = 30
    """Conservativeness is measured after this many Do Nothing steps, so bottles are in contact."""
    family: str = "bottles"
    """The scene family of those scenes (`dcbf_zoo.sim.families`)."""


@dataclass(frozen=True)
class LoopConfig:
    name: str
    """The refined barrier's name (its runs go to out_dir/name, its card to cards/name)."""
    dataset: str
    """The dataset folder every round appends its delta to."""
    start: str
    """The barrier the first round starts from: a published name or folder, or a training .ckpt."""
    rounds: int = 3
    """Rounds of refine -> fine-tune -> measure."""
    out_dir: str = "runs/refine"
    """Where each loop keeps its state.json, checkpoints and curves."""
    refine: RefineConfig = field(default_factory=RefineConfig)
    """Each round's re-simulation settings (`dcbf refine`)."""
    finetune: FinetuneConfig = field(default_factory=FinetuneConfig)
    """Each round's fine-tuning settings."""
    evaluation: EvalConfig = field(default_factory=EvalConfig)
    """Each round's measurements."""
    workers: int = 2
    """Worker processes for the re-simulations (with Ray: how many run at once)."""
    margin: float = 0.0
    """The filter's acceptance margin (B_global >= margin) in the closed-loop measurements, and
    in the published card's filter defaults."""
    executor: Executor = field(default_factory=Executor)
    """Where the re-simulations run (`--executor.kind=ray --executor.address=auto`); it changes no
    result, so a loop may resume on another executor."""



# -- measurements ----------------------------------------------------------------------


def boundary_set(dataset: str, version: str, checkpoint: str, band: float):
    """Held-out samples near the starting barrier's boundary: the TransitionSet and their indices."""
    from dcbf_zoo.training.datamodule import BarrierDataModule  # lightning: loaded when the loop runs

    barrier, _ = load_refining_barrier(checkpoint)
    dm = BarrierDataModule(dataset=dataset, version=version, history=barrier.config.history, free_space_keep=1.0)
    dm.setup("validate")
    b = barrier_values(barrier, dm.transitions)
    near = dm.val_idx[np.abs(b[dm.val_idx]) <= band]
    return dm.transitions, near


def sign_errors(barrier, transitions, which: np.ndarray) -> dict[str, float]:
    sub = TransitionSet(transitions.tracks, transitions.robot, transitions.index.take(which), transitions.config, {})
    b = barrier_values(barrier, sub)
    unsafe = sub.index.label == 1
    return {
        "boundary_samples": int(len(which)),
        "false_safe": float(np.mean(b[unsafe] >= 0)) if unsafe.any() else float("nan"),
        "false_unsafe": float(np.mean(b[~unsafe] < 0)) if (~unsafe).any() else float("nan"),
    }


def conservativeness(barrier, evaluation: EvalConfig) -> float:
    """Fraction of free end-effector positions in the bottle area (not touching any bottle, so the
    robot standing there tips nothing: safe by ground truth) that B_global rules out, in scenes
    where Do Nothing has pushed for `push_steps` steps (the paper's Fig. 2 is drawn under contact)."""
    config = scene_for(evaluation.objects, family_name=evaluation.family)
    ruled_out = []
    for k in range(evaluation.episodes):
        window, _, _ = scene_window(config, evaluation.seed + k, barrier.config.history, push_steps=evaluation.push_steps)
        geometry = scene_objects_geometry(barrier, config, evaluation.seed + k)
        xs, ys, values = value_map(barrier, window, config.area, grid=evaluation.grid, geometry=geometry)
        points = np.stack(np.meshgrid(xs, ys), -1).reshape(-1, 2)
        clearance = np.min(np.linalg.norm(points[:, None] - window[-1, None, :, :2], axis=2), axis=1)
        free = clearance > config.largest_radius + config.ee_radius
        ruled_out.append(float(np.mean(values.reshape(-1)[free] < 0)))
    return float(np.mean(ruled_out))


def closed_loop(barrier, evaluation: EvalConfig, margin: float = 0.0) -> dict[str, float]:
    """Do Nothing behind the filter on the fixed seeded scenes."""
    seeds = [evaluation.seed + k for k in range(evaluation.episodes)]
    return rates(filtered_episodes(barrier, scene_for(evaluation.objects, family_name=evaluation.family), seeds, margin=margin))


def measure(checkpoint: str, transitions, boundary: np.ndarray, evaluation: EvalConfig, margin: float = 0.0) -> dict[str, float]:
    barrier, _ = load_refining_barrier(checkpoint)
    metrics = sign_errors(barrier, transitions, boundary)
    metrics["conservativeness"] = conservativeness(barrier, evaluation)
    metrics.update(closed_loop(barrier, evaluation, margin))
    rates = [metrics[k] for k in ("false_safe", "false_unsafe") if not math.isnan(metrics[k])]
    metrics["boundary_balanced_acc"] = 1.0 - float(np.mean(rates)) if rates else 0.0
    return metrics


# -- fine-tuning -----------------------------------------------------------------------


def finetune(previous: str, dataset: str, version: str, settings: FinetuneConfig, out: Path) -> str:
    """Fit the previous round's barrier further on `version`; returns the new checkpoint."""
    import lightning as L

    from dcbf_zoo.training import BarrierDataModule, BarrierModule  # lightning: loaded when fine-tuning

    module, data_hp = BarrierReference(previous).trainable()
    hp = {k: v for k, v in module.hparams.items() if not k.startswith("_")}
    hp.update(lr=settings.lr, sigma=settings.sigma, fit_normalisation=False)
    tuned = BarrierModule(**hp)
    tuned.load_state_dict(module.state_dict())
    data_hp.update(dataset=dataset, version=version, batch_size=settings.batch_size)
    datamodule = BarrierDataModule(**data_hp)
    L.seed_everything(0)
    best = L.pytorch.callbacks.ModelCheckpoint(dirpath=str(out), filename="finetuned", monitor="val/balanced_acc", mode="max")
    trainer = L.Trainer(
        max_epochs=settings.epochs,
        accelerator="cpu",
        devices=1,
        default_root_dir=str(out),
        logger=L.pytorch.loggers.CSVLogger(str(out), name="finetune"),
        callbacks=[best],
        enable_progress_bar=False,
        enable_model_summary=False,
    )
    with torch_threads(1):  # as every loop before: the same weights on any machine, whatever its cores
        trainer.fit(tuned, datamodule=datamodule)
    return best.best_model_path  # the epoch with the best validation balanced accuracy


# -- the loop --------------------------------------------------------------------------


def _cpu_seconds() -> float:
    """CPU time of this process and of its finished worker processes."""
    import resource

    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def selection_key(record: dict[str, Any]) -> tuple[float, float, int]:
    """The best round: highest closed-loop safe-and-reach on the loop's own seeded 40-bottle scenes
    (seeds apart from the benchmark's), then highest balanced accuracy on the held-out boundary
    samples, then the later round. Boundary accuracy alone picked rounds that did worse in closed
    loop: the samples it scores are the ones refinement keeps moving."""
    return (record["safe_and_reach"], record["boundary_balanced_acc"], record["round"])


def _round_source(state: dict[str, Any], state_path: Path, r: int, dataset: str) -> str:
    """The version round r refines: the dataset's newest when the round first starts, kept in the
    state so that a loop killed after the round's delta was committed resumes into a no-op
    (`refine` recognises its own run) instead of refining that delta again."""
    pending = state.get("pending")
    if pending is None or pending["round"] != r:
        state["pending"] = {"round": r, "source_version": open_dataset(dataset).version}
        atomic_write_text(state_path, json.dumps(state, indent=2))
    return state["pending"]["source_version"]


def _settings(config: dict[str, Any]) -> dict[str, Any]:
    """What makes two loops the same loop: every setting but where the rollouts run."""
    return {k: v for k, v in config.items() if k != "executor"}


def run_loop(config: LoopConfig, log=print) -> dict[str, Any]:
    config.executor.check()  # before any work: Ray asked for and not installed is refused now
    open_dataset(config.dataset).require_states("the refinement loop")  # it re-simulates every round
    out = Path(config.out_dir) / config.name
    out.mkdir(parents=True, exist_ok=True)
    state_path = out / "state.json"
    state = json.loads(state_path.read_text()) if state_path.exists() else {}
    if state and _settings(state.get("config") or {}) != _settings(json.loads(json.dumps(asdict(config)))):
        raise ValueError(f"{state_path}: a loop with other settings ran here; use another name or out_dir")
    if not state:
        state = {"config": asdict(config), "start_version": BarrierReference(config.start).dataset_version(), "rounds": []}
    transitions, boundary = boundary_set(config.dataset, state["start_version"], config.start, config.refine.band)
    if "round0" not in state:
        state["round0"] = measure(config.start, transitions, boundary, config.evaluation, config.margin)
        atomic_write_text(state_path, json.dumps(state, indent=2))
        log(f"round 0 (start): {state['round0']}")
    previous = state["rounds"][-1]["checkpoint"] if state["rounds"] else config.start
    for r in range(len(state["rounds"]) + 1, config.rounds + 1):
        started_wall, started_cpu = time.perf_counter(), _cpu_seconds()
        round_dir = out / f"round{r:02d}"
        settings = RefineConfig(**{**asdict(config.refine), "seed": config.refine.seed + r})
        source = _round_source(state, state_path, r, config.dataset)
        entry = refine(config.dataset, previous, settings, version=source, workers=config.workers, progress=True, executor=config.executor)
        checkpoint = finetune(previous, config.dataset, entry["id"], config.finetune, round_dir)
        metrics = measure(checkpoint, transitions, boundary, config.evaluation, config.margin)
        record = {
            "round": r,
            "version": entry["id"],
            "resimulated": entry["producer"]["selected"],
            "delta_steps": entry["counts"]["steps"],
            "delta_transitions": entry["counts"]["transitions"],
            "delta_unsafe": entry["counts"]["unsafe"],
            "checkpoint": checkpoint,
            **metrics,
            "wall_s": round(time.perf_counter() - started_wall, 1),
            "cpu_s": round(_cpu_seconds() - started_cpu, 1),
        }
        state["rounds"].append(record)
        state.pop("pending", None)
        atomic_write_text(state_path, json.dumps(state, indent=2))
        log(f"round {r}: {record}")
        previous = checkpoint
    best = max(state["rounds"], key=selection_key) if state["rounds"] else None
    state["best_round"] = best["round"] if best else 0
    atomic_write_text(state_path, json.dumps(state, indent=2))
    plot_rounds(state, out / "rounds.png")
    return state


def plot_rounds(state: dict[str, Any], out: Path) -> Path:
    """Per-round curves: sign errors on boundary samples, conservativeness, safe-and-reach at 40 bottles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [{"round": 0, **state["round0"]}] + state["rounds"]
    rounds = [r["round"] for r in rows]
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.4))
    axes[0].plot(rounds, [r["false_safe"] for r in rows], "o-", label="false-safe")
    axes[0].plot(rounds, [r["false_unsafe"] for r in rows], "s-", label="false-unsafe")
    axes[0].set_title("held-out boundary samples")
    axes[0].set_ylabel("rate")
    axes[0].legend()
    axes[1].plot(rounds, [r["conservativeness"] for r in rows], "o-", color="#9467bd")
    axes[1].set_title("free positions ruled out (40 bottles)")
    axes[2].plot(rounds, [r["safe_and_reach"] for r in rows], "o-", color="#2ca02c", label="safe & reach")
    axes[2].plot(rounds, [r["safe"] for r in rows], "s--", color="#1f77b4", label="safe")
    axes[2].set_title("Do Nothing + filter, 40 bottles")
    axes[2].legend()
    for ax in axes:
        ax.set_xlabel("refinement round")
        ax.set_ylim(-0.02, 1.02)
        ax.set_xticks(rounds)
        ax.grid(alpha=0.3)
    fig.suptitle(state["config"]["name"])
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out
