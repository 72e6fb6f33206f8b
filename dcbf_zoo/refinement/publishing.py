"""Publishing the best round of a refinement loop, with its per-round curve and value maps."""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

from dcbf_zoo.evaluation.value_map import plot_value_maps
from dcbf_zoo.refinement.loop import LoopConfig
from dcbf_zoo.zoo.load import user_cards_dir
from dcbf_zoo.zoo.publish import publish

ROUND_COLUMNS = (
    ("round", "round"),
    ("version", "dataset version"),
    ("resimulated", "states re-simulated"),
    ("delta_steps", "delta steps"),
    ("false_safe", "false-safe"),
    ("false_unsafe", "false-unsafe"),
    ("conservativeness", "free positions ruled out"),
    ("safe_and_reach", "safe & reach (40)"),
)


def round_rows(state: dict[str, Any]) -> list[dict[str, Any]]:
    rows = [{"round": 0, "version": state["start_version"], "resimulated": 0, "delta_steps": 0, **state["round0"]}] + state["rounds"]
    fmt = lambda v: f"{v:.3f}" if isinstance(v, float) else str(v)
    return [{label: fmt(row.get(key, "")) for key, label in ROUND_COLUMNS} for row in rows]


def loop_summary(config: LoopConfig, state: dict[str, Any], best: dict[str, Any]) -> str:
    """The card's opening paragraph for the best round of a loop."""
    r = config.refine
    text = (
        f"{config.start} refined for {len(state['rounds'])} rounds (paper Sec. V-C) with sigma {config.finetune.sigma}: "
        f"each round re-simulated {r.samples} near-boundary states (|B| <= {r.band}, mode {r.mode}) with the safest "
        f"control for {r.steps} step{'s' if r.steps != 1 else ''}"
    )
    if r.branches > 1:
        text += f", in {r.branches} branches (the others first move a full step at spread headings)"
    if r.hold:
        text += f", new steps labelled by {r.hold} steps of standing still"
    text += ", and fine-tuned on the new version"
    if config.margin:
        text += f"; the loop measured closed loop at filter margin {config.margin}"
    return text + (
        f". Published: round {best['round']} (best closed-loop safe-and-reach on the loop's {config.evaluation.episodes} "
        f"seeded {config.evaluation.objects}-bottle scenes, then balanced accuracy on held-out boundary samples), "
        f"trained on {config.dataset}@{best['version']}."
    )


def publish_best(config: LoopConfig, state: dict[str, Any], cards_dir: str | Path | None = None, command: str = "") -> Path:
    """Publish the loop's best round as `<cards_dir>/<name>`; by default into the user's own zoo,
    where `dcbf publish` writes (`dcbf_zoo.places`)."""
    cards_dir = Path(cards_dir) if cards_dir is not None else user_cards_dir()
    best = next(r for r in state["rounds"] if r["round"] == state["best_round"])
    folder = Path(cards_dir) / config.name
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(Path(config.out_dir) / config.name / "rounds.png", folder / "rounds.png")
    figures = [
        {"file": "rounds.png", "caption": "Per round: sign errors on held-out boundary samples, free positions ruled out, closed-loop rates at 40 bottles"},
        {"file": "value-map.png", "caption": f"B_global over end-effector positions, one 40-bottle scene after 30 Do Nothing steps: {config.start} (left) and this barrier (right)"},
    ]
    folder = publish(
        best["checkpoint"],
        config.name,
        cards_dir=cards_dir,
        command=command,
        summary=loop_summary(config, state, best),
        limitations=[
            "Trained on 4-bottle scenes only; the 40-bottle figures come from a small fixed set of seeded scenes "
            f"({config.evaluation.episodes}), not the full benchmark.",
            "Few, short refinement rounds on a CPU budget (the paper ran 47 batches).",
        ],
        extra_training={"refinement_rounds": len(state["rounds"]), "best_round": best["round"], "dataset_version": best["version"]},
        results=round_rows(state),
        figures=figures,
        margin=config.margin,
    )
    plot_value_maps([config.start, str(folder)], n_objects=40, seed=config.evaluation.seed, out=folder / "value-map.png", push_steps=30)
    return folder
