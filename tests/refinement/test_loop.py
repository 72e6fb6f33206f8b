import json
from dataclasses import replace
from pathlib import Path

import pytest
import yaml
from huggingface_hub import ModelCard

from dcbf_zoo.data import open_dataset
from dcbf_zoo.jobs import Executor
from dcbf_zoo.refinement.loop import run_loop
from dcbf_zoo.refinement.publishing import publish_best
from dcbf_zoo.refinement.recipe import parse
from dcbf_zoo.zoo import load_barrier


def tiny_loop(dataset, tmp_path, rounds=1):
    """The loop's config as the recipe reads it: a YAML file, then flags on top."""
    config = tmp_path / "tiny.yaml"
    config.write_text(
        yaml.safe_dump(
            {
                "name": "tiny-refined",
                "dataset": str(dataset),
                "start": "bottles4-initial",
                "rounds": 99,
                "out_dir": str(tmp_path / "runs"),
                "workers": 1,
                "refine": {"band": 0.5, "steps": 2, "samples": 3, "seed": 0},
                "finetune": {"epochs": 1, "batch_size": 256},
                "evaluation": {"objects": 4, "episodes": 1, "seed": 5, "grid": 9},
            }
        )
    )
    loop, publish, _ = parse(["--config", str(config), f"--rounds={rounds}"])
    assert not publish and loop.refine.samples == 3 and loop.refine.steps == 2 and loop.refine.branches == 1
    return loop


def test_the_loop_refines_finetunes_measures_resumes_and_publishes(dataset, tmp_path):
    state = run_loop(tiny_loop(dataset, tmp_path), log=lambda *_: None)
    assert [r["round"] for r in state["rounds"]] == [1] and state["best_round"] == 1
    first = state["rounds"][0]
    for key in ("false_safe", "false_unsafe", "conservativeness", "safe_and_reach", "boundary_balanced_acc"):
        assert key in first and key in state["round0"]
    assert first["resimulated"] == 3 and first["delta_steps"] > 0
    assert open_dataset(dataset).versions == ["base", "r001"] and first["version"] == "r001"
    assert (tmp_path / "runs" / "tiny-refined" / "rounds.png").stat().st_size > 10_000

    # a second run with one more round keeps round 1 and adds round 2
    with pytest.raises(ValueError, match="a loop with other settings ran here"):
        run_loop(tiny_loop(dataset, tmp_path, rounds=2), log=lambda *_: None)
    # where the rollouts run is no part of a loop's identity: it resumes on another executor
    again = run_loop(replace(tiny_loop(dataset, tmp_path), executor=Executor(retries=0)), log=lambda *_: None)
    assert json.dumps(again["rounds"]) == json.dumps(state["rounds"]) and open_dataset(dataset).versions == ["base", "r001"]

    folder = publish_best(tiny_loop(dataset, tmp_path), again, cards_dir=tmp_path / "cards", command="python recipes/refine.py --config x.yaml")
    barrier = load_barrier(folder)
    assert barrier.record.dataset["version"] == "r001"
    assert barrier.record.training["refinement_rounds"] == 1
    card = ModelCard.load(folder / "README.md")
    assert "false-safe" in card.text and "value-map.png" in card.text
    assert (folder / "value-map.png").is_file() and (folder / "rounds.png").is_file()


def test_the_recipe_takes_the_executor_like_any_other_setting():
    config = str(Path(__file__).resolve().parents[2] / "recipes" / "configs" / "bottles4_hold10_refine_s0.01.yaml")
    assert parse(["--config", config])[0].executor == Executor()
    loop, _, _ = parse(["--config", config, "--executor.kind=ray", "--executor.address=auto", "--executor.retries=1"])
    assert loop.executor == Executor("ray", "auto", 1)
    with pytest.raises(ValueError, match="is for the ray executor"):
        parse(["--config", config, "--executor.address=auto"])


def test_the_best_round_is_the_best_in_closed_loop_then_on_the_boundary_then_the_later():
    from dcbf_zoo.refinement.loop import selection_key

    rounds = [
        {"round": 1, "safe_and_reach": 0.5, "boundary_balanced_acc": 0.97},
        {"round": 2, "safe_and_reach": 0.6, "boundary_balanced_acc": 0.92},
        {"round": 3, "safe_and_reach": 0.6, "boundary_balanced_acc": 0.92},
    ]
    assert max(rounds, key=selection_key)["round"] == 3
    rounds[2]["boundary_balanced_acc"] = 0.90
    assert max(rounds, key=selection_key)["round"] == 2


def test_the_loop_keeps_its_state_and_leaves_training_and_measuring_to_their_homes():
    """Fine-tuning lives in `training.finetune`, the measurements in `evaluation.rounds`: the loop
    imports neither Lightning nor zarr nor the value map."""
    import ast

    import dcbf_zoo.refinement.loop as loop

    tree = ast.parse(Path(loop.__file__).read_text())
    imported = {a.name for n in ast.walk(tree) if isinstance(n, ast.Import) for a in n.names}
    imported |= {n.module for n in ast.walk(tree) if isinstance(n, ast.ImportFrom)}
    assert not {m for m in imported if m.split(".")[0] in ("lightning", "zarr") or m == "dcbf_zoo.evaluation.value_map"}
    assert loop.FinetuneConfig.__module__ == "dcbf_zoo.training.finetune" and loop.EvalConfig.__module__ == "dcbf_zoo.evaluation.rounds"


def test_each_round_refines_the_version_the_round_before_it_wrote_read_from_the_state(tmp_path):
    from dcbf_zoo.refinement.loop import LoopConfig, _open_state, _round_source

    config = LoopConfig(name="x", dataset="unused", start="bottles4-initial")
    fresh = _open_state(config, tmp_path / "state.json", "r004")
    assert fresh["source_version"] == "r004" and fresh["rounds"] == []
    assert _round_source(fresh, 1) == "r004"  # the first round: the dataset's newest as the loop began
    fresh["rounds"].append({"round": 1, "version": "r005"})
    assert _round_source(fresh, 2) == "r005"  # then the delta the round before wrote, whatever came after it
    # a state an older loop left: its pinned source is honoured, and the newest now stands in for the rest
    older = {"config": fresh["config"], "start_version": "base", "rounds": [], "pending": {"round": 1, "source_version": "r002"}}
    (tmp_path / "state.json").write_text(json.dumps(older))
    resumed = _open_state(config, tmp_path / "state.json", "r009")
    assert _round_source(resumed, 1) == "r002" and resumed["source_version"] == "r009"
