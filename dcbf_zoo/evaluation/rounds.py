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
from dcbf_zoo.data.transitions import TransitionSet
from dcbf_zoo.evaluation.closed_loop import filtered_episodes, rates, scene_for
from dcbf_zoo.evaluation.value_map import free_ruled_out
from dcbf_zoo.zoo.reference import BarrierReference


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
class BoundarySamples:
    """Held-out samples near the starting barrier's boundary."""

    transitions: TransitionSet
    """Every sample of the starting version."""
    which: np.ndarray
    """(K,) indices into `transitions` of the validation samples with |B| <= band."""


def boundary_samples(dataset: str, version: str, start: str, band: float) -> BoundarySamples:
    """The validation samples of `dataset@version` with |B| <= band under the barrier `start`."""
    from dcbf_zoo.training.datamodule import BarrierDataModule  # lightning: loaded when the loop runs

    barrier = BarrierReference(start).barrier()
    dm = BarrierDataModule(dataset=dataset, version=version, history=barrier.config.history, free_space_keep=1.0)
    dm.setup("validate")
    b = transition_values(barrier, dm.transitions)
    return BoundarySamples(dm.transitions, dm.val_idx[np.abs(b[dm.val_idx]) <= band])


def sign_errors(barrier, boundary: BoundarySamples) -> dict[str, float]:
    """False-safe (B >= 0 on unsafe) and false-unsafe (B < 0 on safe) rates on the boundary samples."""
    t = boundary.transitions
    # the samples alone, scored in batches of their own (as every loop before scored them)
    sub = TransitionSet(t.tracks, t.robot, t.index.take(boundary.which), t.config, {}, sizes=t.sizes, push=t.push)
    b = transition_values(barrier, sub)
    unsafe = sub.index.label == 1
    return {
        "boundary_samples": int(len(boundary.which)),
        "false_safe": float(np.mean(b[unsafe] >= 0)) if unsafe.any() else float("nan"),
        "false_unsafe": float(np.mean(b[~unsafe] < 0)) if (~unsafe).any() else float("nan"),
    }


def measure(reference: str, boundary: BoundarySamples, evaluation: EvalConfig, margin: float = 0.0) -> dict[str, float]:
    """Every measurement of the barrier `reference` (a published name or folder, or a .ckpt): its
    sign errors on the boundary samples, its conservativeness (`free_ruled_out`: the paper's Fig. 2
    is drawn under contact) and Do Nothing behind its filter, on the loop's seeded scenes."""
    barrier = BarrierReference(str(reference)).barrier()
    config = scene_for(evaluation.objects, family_name=evaluation.family)
    seeds = [evaluation.seed + k for k in range(evaluation.episodes)]
    metrics = sign_errors(barrier, boundary)
    metrics["conservativeness"] = free_ruled_out(barrier, config, seeds, evaluation.grid, evaluation.push_steps)
    metrics.update(rates(filtered_episodes(barrier, config, seeds, margin=margin)))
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
