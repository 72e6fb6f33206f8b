"""The refinement loop: R rounds of refine -> fine-tune -> measure, resumable, best kept.

Each round writes one delta (`refinement.round`), fine-tunes the previous round's checkpoint on
the new version (`training.finetune`: input statistics frozen, so the barrier's frame never
shifts) and measures it (`evaluation.rounds`: sign errors on held-out boundary samples,
conservativeness and closed-loop rates on seeded 40-bottle scenes); `selection_key` picks the
best round. State lives in `out_dir/state.json`, rewritten after each round; a rerun skips
finished rounds.
"""

from __future__ import annotations

import json
import resource
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

from dcbf_zoo.barriers.inference import torch_threads
from dcbf_zoo.data.dataset import open_dataset
from dcbf_zoo.evaluation.rounds import EvalConfig, Yardstick, measure, plot_rounds, yardstick
from dcbf_zoo.files import atomic_write_text
from dcbf_zoo.jobs import Executor
from dcbf_zoo.refinement.round import RefineConfig, refine
from dcbf_zoo.training.finetune import FinetuneConfig, fit_further
from dcbf_zoo.zoo.reference import BarrierReference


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


def finetune(previous: str, dataset, version, settings: FinetuneConfig, out: Path) -> str:
    """Fit the barrier `previous` (a published name or folder, or a .ckpt) further on `version`;
    returns the new checkpoint."""
    module, data_hparams = BarrierReference(previous).trainable()
    with torch_threads(1):  # as every loop before: the same weights on any machine, whatever its cores
        return fit_further(module, data_hparams, dataset, version, settings, out)


def selection_key(record: dict[str, Any]) -> tuple[float, float, int]:
    """The best round: highest closed-loop safe-and-reach on the loop's own seeded 40-bottle scenes
    (seeds apart from the benchmark's), then highest balanced accuracy on the held-out boundary
    samples (1 - (false-safe + false-unsafe) / 2), then the later round. Boundary accuracy alone
    picked rounds that did worse in closed loop: the samples it scores are the ones refinement
    keeps moving."""
    return (record["safe_and_reach"], record["boundary_balanced_acc"], record["round"])


def _cpu_seconds() -> float:
    """CPU time of this process and of its finished worker processes."""
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def _settings(config: dict[str, Any]) -> dict[str, Any]:
    """What makes two loops the same loop: every setting but where the rollouts run."""
    return {k: v for k, v in config.items() if k != "executor"}


def _open_state(config: LoopConfig, state_path: Path, newest: str) -> dict[str, Any]:
    """The loop's state as a rerun finds it, or a fresh one that records `newest`, the dataset's
    newest version as the loop begins (what its first round refines); refused when other settings
    ran here."""
    state = json.loads(state_path.read_text()) if state_path.exists() else {}
    if state and _settings(state.get("config") or {}) != _settings(json.loads(json.dumps(asdict(config)))):
        raise ValueError(f"{state_path}: a loop with other settings ran here; use another name or out_dir")
    state = state or {"config": asdict(config), "start_version": BarrierReference(config.start).dataset_version(), "rounds": []}
    state.setdefault("source_version", newest)  # a state from before it was recorded: the newest now
    return state


def _round_source(state: dict[str, Any], r: int) -> str:
    """The version round r refines: the one the round before it wrote, and for the first round the
    dataset's newest as the loop began (`source_version`). It follows from the state alone, so a
    loop killed after a round's delta was committed resumes into a no-op (`refine` recognises its
    own run) instead of refining that delta again. A source that an older loop pinned (`pending`)
    is honoured."""
    pending = state.get("pending")
    if pending is not None and pending["round"] == r:
        return pending["source_version"]
    return state["rounds"][-1]["version"] if state["rounds"] else state["source_version"]


def _run_round(config: LoopConfig, r: int, previous: str, source: str, on: Yardstick, out: Path) -> dict[str, Any]:
    """Round r: refine `source` with `previous`, fine-tune on the new version, measure; its record."""
    started_wall, started_cpu = time.perf_counter(), _cpu_seconds()
    settings = RefineConfig(**{**asdict(config.refine), "seed": config.refine.seed + r})
    entry = refine(config.dataset, previous, settings, version=source, workers=config.workers, progress=True, executor=config.executor)
    checkpoint = finetune(previous, config.dataset, entry["id"], config.finetune, out / f"round{r:02d}")
    metrics = measure(checkpoint, on)
    return {
        "round": r,
        "version": entry["id"],
        "resimulated": entry["producer"]["selected"],
        **{f"delta_{k}": entry["counts"][k] for k in ("steps", "transitions", "unsafe")},
        "checkpoint": checkpoint,
        **metrics,
        "wall_s": round(time.perf_counter() - started_wall, 1),
        "cpu_s": round(_cpu_seconds() - started_cpu, 1),
    }


def run_loop(config: LoopConfig, log=print) -> dict[str, Any]:
    config.executor.check()  # before any work: Ray asked for and not installed is refused now
    newest = open_dataset(config.dataset)
    newest.require_states("the refinement loop")  # it re-simulates every round
    out = Path(config.out_dir) / config.name
    out.mkdir(parents=True, exist_ok=True)
    state_path = out / "state.json"
    state = _open_state(config, state_path, newest.version)
    on = yardstick(config.dataset, state["start_version"], config.start, config.refine.band, config.evaluation, config.margin)
    if "round0" not in state:
        state["round0"] = measure(config.start, on)
        atomic_write_text(state_path, json.dumps(state, indent=2))
        log(f"round 0 (start): {state['round0']}")
    previous = state["rounds"][-1]["checkpoint"] if state["rounds"] else config.start
    for r in range(len(state["rounds"]) + 1, config.rounds + 1):
        source = _round_source(state, r)
        record = _run_round(config, r, previous, source, on, out)
        state["rounds"].append(record)
        state.pop("pending", None)
        atomic_write_text(state_path, json.dumps(state, indent=2))
        log(f"round {r}: {record}")
        previous = record["checkpoint"]
    best = max(state["rounds"], key=selection_key) if state["rounds"] else None
    state["best_round"] = best["round"] if best else 0
    atomic_write_text(state_path, json.dumps(state, indent=2))
    plot_rounds(state, out / "rounds.png")
    return state
