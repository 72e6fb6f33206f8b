"""Bring your own objects, end to end, as a user types it (issue 33.4): a folder of MJCF object models
written here becomes a scene family; `dcbf collect` records a dataset of it, `recipes/train.py`
trains a barrier on it, `dcbf publish` names it, `recipes/refine.py` refines it (a delta re-simulated
in scenes rebuilt from the dataset, fine-tuned, measured on the user's own objects, published), and
`dcbf benchmark --objects-from` measures it on other models, held out from training. Tiny sizes,
real MuJoCo, Zarr, Lightning and safetensors; every command through its own command line's main."""

from __future__ import annotations

import json
import runpy
from pathlib import Path

import yaml

from dcbf_zoo.cli import main as dcbf
from dcbf_zoo.data import open_dataset
from dcbf_zoo.refinement.recipe import main as refine_recipe
from dcbf_zoo.sim.object_library import load_library
from dcbf_zoo.zoo import load_barrier

REPO = Path(__file__).resolve().parents[1]
TRAINING = {
    "crate_lying": """<mujoco><worldbody><body><body name="object">
  <geom type="box" size="0.09 0.035 0.03" mass="0.6" friction="0.8 0.005 0.0001"/>
  <geom type="box" size="0.1 0.05 0.05" contype="0" conaffinity="0" group="1" mass="0.001"/>
</body></body></worldbody></mujoco>""",
    "thin_carton": """<mujoco><worldbody><body>
  <geom type="box" size="0.035 0.012 0.07" mass="0.25" friction="0.6 0.005 0.0001"/>
</body></worldbody></mujoco>""",
    "mug": """<mujoco><worldbody><body>
  <geom type="cylinder" size="0.04 0.05" pos="0 0 0.05" mass="0.3"/>
  <geom type="box" size="0.012 0.005 0.03" pos="0.05 0 0.055" mass="0.02"/>
</body></worldbody></mujoco>""",
}
"""The user's objects: an 18 cm crate modelled lying along its x (stood up by --object-up), inside a
wrapper body and beside a visual-only box; a 2.4 cm thin carton; a mug of two geoms."""
HELD_OUT = {
    "soup_can": """<mujoco><worldbody><body>
  <geom type="cylinder" size="0.033 0.06" mass="0.35"/>
</body></worldbody></mujoco>""",
    "tall_bottle": """<mujoco><worldbody><body>
  <geom type="cylinder" size="0.035 0.08" pos="0 0 0.08" mass="0.8"/>
  <geom type="capsule" size="0.015 0.04" pos="0 0 0.2" mass="0.05"/>
</body></worldbody></mujoco>""",
}
"""Other shapes and masses, never trained on: the benchmark's objects."""
TINY_MODEL = ("--model.barrier.lstm_hidden=8", "--model.barrier.robot_hidden=[16]", "--model.barrier.head_hidden=[16]")


def write_models(folder: Path, models: dict[str, str]) -> str:
    folder.mkdir(parents=True)
    for name, text in models.items():
        (folder / f"{name}.xml").write_text(text)
    return str(folder)


def train(dataset: Path, runs: Path) -> Path:
    """recipes/train.py fit on the mixed recipe's geometry-reading barrier, tiny, one epoch; its best checkpoint."""
    recipe = runpy.run_path(str(REPO / "recipes" / "train.py"))
    recipe["main"]([
        "fit", "--config", str(REPO / "recipes" / "configs" / "mixed_initial.yaml"), f"--data.dataset={dataset}", "--data.version=base",
        "--data.batch_size=256", *TINY_MODEL, "--trainer.max_epochs=1", f"--trainer.default_root_dir={runs}",
        f"--trainer.logger.init_args.save_dir={runs}", "--trainer.logger.init_args.name=mine", "--trainer.enable_progress_bar=false",
    ])
    return next((runs / "mine").glob("version_*/checkpoints/best-*.ckpt"))


def refine_config(tmp_path: Path, dataset: Path, objects: str) -> Path:
    """The refinement loop's YAML: one round from mine-initial, measured on the user's own objects."""
    config = tmp_path / "mine_refine.yaml"
    config.write_text(yaml.safe_dump({
        "name": "mine-refined", "dataset": str(dataset), "start": "mine-initial", "rounds": 1, "out_dir": str(tmp_path / "refine"),
        "workers": 1, "refine": {"band": 1.0, "steps": 1, "samples": 3, "seed": 0}, "finetune": {"epochs": 1, "batch_size": 256},
        "evaluation": {"objects": 3, "episodes": 1, "grid": 5, "push_steps": 5, "objects_from": [objects], "object_up": ["crate_lying=1,0,0"]},
    }))
    return config


def test_a_user_collects_trains_publishes_refines_and_benchmarks_on_held_out_objects(tmp_path, capsys):
    mine, held = write_models(tmp_path / "my_objects", TRAINING), write_models(tmp_path / "held_out", HELD_OUT)
    assert set(load_library(mine).names).isdisjoint(load_library(held).names)
    dataset = tmp_path / "datasets" / "my-objects"
    assert dcbf([
        "collect", "--out", str(dataset), "--objects-from", mine, "--object-up", "crate_lying=1,0,0",
        "--objects", "3", "--area", "0.4", "0.4", "--episodes", "8", "--workers", "2", "--quiet",
    ]) == 0
    assert dcbf(["dataset", "validate", "--dataset", str(dataset)]) == 0 and "valid" in capsys.readouterr().out
    part = open_dataset(dataset).parts[0]
    assert part.scene_config.objects_from == (mine,) and part.scene_config.object_names == ("crate_lying", "mug", "thin_carton")

    checkpoint = train(dataset, tmp_path / "runs")
    assert dcbf(["publish", "--checkpoint", str(checkpoint), "--barrier", "mine-initial"]) == 0
    initial = load_barrier("mine-initial")
    assert initial.record.dataset["version"] == "base" and "radius" in initial.config.object_features

    refine_recipe(["--config", str(refine_config(tmp_path, dataset, mine)), "--publish"])
    assert open_dataset(dataset).versions == ["base", "r001"], "the round re-simulated library scenes rebuilt from the dataset"
    state = json.loads((tmp_path / "refine" / "mine-refined" / "state.json").read_text())
    assert state["config"]["evaluation"]["objects_from"] == [mine] and state["rounds"][0]["resimulated"] == 3
    refined = load_barrier("mine-refined")
    assert refined.record.dataset["version"] == "r001"

    out = tmp_path / "bench"
    assert dcbf([
        "benchmark", "--methods", "do_nothing", "ours:mine-refined", "--objects-from", held, "--objects", "3",
        "--episodes", "2", "--oracle-episodes", "0", "--workers", "2", "--quiet", "--out", str(out),
    ]) == 0
    rows = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert len(rows) == 4 and {r["method"] for r in rows} == {"do_nothing", "ours:mine-refined"}
    assert all(r["objects_from"] == [held] for r in rows)
    assert f"Objects drawn from the models of {held}" in (out / "results.md").read_text()
