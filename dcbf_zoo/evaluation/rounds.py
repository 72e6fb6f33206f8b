"""What a refinement loop measures of each round's barrier, and its per-round curves.

- On held-out boundary samples (validation episodes of the starting version whose |B| under
  the starting barrier is within the band): the false-safe rate (B >= 0 on unsafe samples)
  and the false-unsafe rate (B < 0 on safe samples), and their balanced accuracy.
- On a fixed set of seeded 40-bottle scenes: conservativeness, the fraction of free
  end-effector positions in the clutter (not touching any bottle, so safe by ground truth)
  that B_global rules out after 30 steps of Do Nothing pushing in, and the safe-and-reach rate
  of Do Nothing behind the filter (`closed_loop`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from dcbf_zoo.barriers.inference import transition_values
from dcbf_zoo.configs import at_least, check_fields
from dcbf_zoo.data.transitions import TransitionSet
from dcbf_zoo.evaluation.closed_loop import filtered_episodes, rates, scene_for
from dcbf_zoo.evaluation.value_map import PushedScene, free_ruled_out, pushed_scene
from dcbf_zoo.sim.config import SceneConfig
from dcbf_zoo.sim.families import Library
from dcbf_zoo.zoo.reference import BarrierReference


@dataclass(frozen=True)
class EvalConfig:
    """What every round of a refinement loop is measured on (`yardstick`): how many seeded scenes of
    which size and family, and the value-map lattice of the conservativeness measure."""

    objects: int = at_least(1, 40)
    """Bottles in the loop's own closed-loop scenes."""
    episodes: int = at_least(1, 10)
    """How many seeded scenes (their seeds lie apart from the benchmark's)."""
    seed: int = at_least(0, 1000)
    """Scene k is task seed + k."""
    grid: int = at_least(2, 41)
    """Value-map lattice (grid x grid) for the conservativeness measure."""
    push_steps: int = at_least(0, 30)
    """Conservativeness is measured after this many Do Nothing steps, so bottles are in contact."""
    family: str = "bottles"
    """The scene family of those scenes (`dcbf_zoo.sim.families`)."""
    objects_from: tuple[str, ...] = ()
    """Object models those scenes draw instead of the family's kinds (a loop on a dataset of your own
    objects measures on them: the folders or packages `dcbf collect --objects-from` took)."""
    object_names: tuple[str, ...] = ()
    """With objects_from: the models to draw from, by name (default: every object the sources hold)."""
    object_up: tuple[str, ...] = ()
    """With objects_from: up axes stated per model, NAME=x,y,z in the model's frame."""

    def __post_init__(self) -> None:
        check_fields(self)


@dataclass(frozen=True)
class Yardstick:
    """What every round of a loop is measured on, built once for the loop: the held-out boundary
    samples, and the seeded scenes with each seed's scene pushed once (the push is Do Nothing's
    alone, the same for every barrier)."""

    boundary: TransitionSet
    """The validation samples of the starting version with |B| <= band under the starting barrier."""
    config: SceneConfig
    """The seeded scenes' config (`closed_loop.scene_for`)."""
    seeds: list[int]
    scenes: list[PushedScene]
    """Each seed's scene after `EvalConfig.push_steps` Do Nothing steps; its spec and task, built
    here once, are also what that seed's closed-loop episodes run on."""
    grid: int
    """Value-map lattice for the conservativeness measure."""
    margin: float
    """The filter's acceptance margin in the closed-loop measurements."""


def yardstick(dataset: str, version: str, start: str, band: float, evaluation: EvalConfig, margin: float = 0.0) -> Yardstick:
    """The loop's yardstick: the boundary samples of `dataset@version` (|B| <= band under the
    barrier `start`) and its seeded scenes, each pushed once."""
    from dcbf_zoo.training.datamodule import BarrierDataModule  # lightning: loaded when the loop runs

    barrier = BarrierReference(start).barrier()
    dm = BarrierDataModule(dataset=dataset, version=version, history=barrier.config.history, free_space_keep=1.0)
    dm.setup("validate")
    t = dm.transitions
    which = dm.val_idx[np.abs(transition_values(barrier, t)[dm.val_idx]) <= band]
    # the samples alone, scored in batches of their own (as every loop before scored them)
    boundary = TransitionSet(t.tracks, t.robot, t.index.take(which), t.config, {}, sizes=t.sizes, push=t.push)
    library = Library(tuple(evaluation.objects_from), tuple(evaluation.object_names), tuple(evaluation.object_up))
    config = scene_for(evaluation.objects, family_name=evaluation.family, library=library)
    seeds = [evaluation.seed + k for k in range(evaluation.episodes)]
    scenes = [pushed_scene(config, seed, evaluation.push_steps) for seed in seeds]
    return Yardstick(boundary, config, seeds, scenes, evaluation.grid, margin)


def sign_errors(barrier, boundary: TransitionSet) -> dict[str, float]:
    """False-safe (B >= 0 on unsafe) and false-unsafe (B < 0 on safe) rates on the boundary samples."""
    b = transition_values(barrier, boundary)
    unsafe = boundary.index.label == 1
    return {
        "boundary_samples": len(boundary),
        "false_safe": float(np.mean(b[unsafe] >= 0)) if unsafe.any() else float("nan"),
        "false_unsafe": float(np.mean(b[~unsafe] < 0)) if (~unsafe).any() else float("nan"),
    }


def measure(reference: str, on: Yardstick) -> dict[str, float]:
    """Every measurement of the barrier `reference` (a published name or folder, or a .ckpt): its
    sign errors on the boundary samples, its conservativeness (`free_ruled_out`: the paper's Fig. 2
    is drawn under contact) and Do Nothing behind its filter, on the loop's seeded scenes."""
    barrier = BarrierReference(str(reference)).barrier()
    metrics = sign_errors(barrier, on.boundary)
    metrics["conservativeness"] = free_ruled_out(barrier, on.scenes, on.config, on.grid)
    metrics.update(rates(filtered_episodes(barrier, on.config, on.seeds, [(s.spec, s.task) for s in on.scenes], margin=on.margin)))
    errors = [metrics[k] for k in ("false_safe", "false_unsafe") if not math.isnan(metrics[k])]
    metrics["boundary_balanced_acc"] = 1.0 - float(np.mean(errors)) if errors else 0.0
    return metrics


def plot_rounds(state: dict[str, Any], out: Path) -> Path:
    """Per-round curves of a loop's state: sign errors on boundary samples, conservativeness,
    safe-and-reach at 40 bottles."""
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
