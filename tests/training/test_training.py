import csv
import os
import socket
import subprocess
from pathlib import Path

import lightning as L
import numpy as np
import pytest
import torch

from factories import recipe_args

from dcbf_zoo.barriers import BarrierConfig
from dcbf_zoo.data import open_dataset
from dcbf_zoo.training import BarrierDataModule, BarrierModule
from dcbf_zoo.training.datamodule import balanced_order, episode_keys, split_by_episode

REPO = Path(__file__).resolve().parents[2]
TINY_MODEL = {"lstm_hidden": 16, "robot_hidden": (16,), "head_hidden": (32,)}


def test_balanced_order_keeps_every_sample_of_the_larger_class_and_matches_the_smaller():
    labels = np.array([0] * 50 + [1] * 7)
    order = balanced_order(labels, np.random.default_rng(0))
    assert len(order) == 100
    assert sorted(order[labels[order] == 0]) == list(range(50))
    counts = np.bincount(order[labels[order] == 1], minlength=57)[50:]
    assert counts.min() >= 7 and counts.max() <= 8  # cycled, not drawn at random


def test_split_is_by_episode(dataset):
    dm = BarrierDataModule(dataset=str(dataset), val_fraction=0.25, batch_size=64)
    dm.setup("fit")
    keys = episode_keys(dm.transitions, open_dataset(dataset))
    assert not set(keys[dm.train_idx]) & set(keys[dm.val_idx])
    assert len(set(keys[dm.val_idx])) >= 1 and len(set(keys[dm.train_idx])) >= 4
    with pytest.raises(ValueError, match="leaves no training episode"):
        split_by_episode(keys, 1.0, 0)


def test_the_split_of_an_episode_never_changes_when_episodes_are_added():
    keys = np.repeat(np.arange(200), 3)
    _, val = split_by_episode(keys, 0.2, seed=4)
    more = np.concatenate([keys, np.repeat(np.arange(200, 260), 3)])
    _, val_more = split_by_episode(more, 0.2, seed=4)
    assert set(keys[val]) == set(more[val_more]) & set(range(200))
    assert 25 <= len(set(keys[val])) <= 55


def test_balanced_epochs_hold_as_many_unsafe_as_safe_samples(dataset):
    dm = BarrierDataModule(dataset=str(dataset), batch_size=128)
    dm.setup("fit")
    labels = torch.cat([b["label"] for b in dm.train_dataloader()])
    assert abs(int(labels.sum()) - int((labels == 0).sum())) <= 1
    assert int((labels == 0).sum()) == int((dm.transitions.index.label[dm.train_idx] == 0).sum())


def test_a_tiny_training_run_lowers_the_loss_and_beats_chance(dataset):
    L.seed_everything(0)
    dm = BarrierDataModule(dataset=str(dataset), history=6, batch_size=256, val_fraction=0.25)
    module = BarrierModule(BarrierConfig(history=6, **TINY_MODEL), lr=3e-3)
    trainer = L.Trainer(max_epochs=8, accelerator="cpu", logger=False, enable_checkpointing=False, enable_progress_bar=False, enable_model_summary=False)
    dm.setup("fit")
    first = trainer.validate(module, datamodule=dm, verbose=False)[0]
    trainer.fit(module, datamodule=dm)
    last = trainer.validate(module, datamodule=dm, verbose=False)[0]
    assert last["val/loss"] < 0.5 * first["val/loss"]
    assert last["val/balanced_acc"] > 0.75
    assert module.throughput["train_samples"] > 0 and module.throughput["train_seconds"] > 0


def run_recipe(tmp_path, dataset, *extra):
    return subprocess.run(recipe_args(tmp_path, dataset, *extra), capture_output=True, text=True, cwd=tmp_path, timeout=300)


def test_recipe_runs_end_to_end_with_fast_dev_run(tmp_path, dataset):
    result = run_recipe(tmp_path, dataset, "--trainer.fast_dev_run=true")
    assert result.returncode == 0, result.stderr[-2000:]


def test_recipe_saves_its_resolved_config_and_takes_overrides(tmp_path, dataset):
    result = run_recipe(tmp_path, dataset, "--trainer.max_epochs=1", "--data.history=4", "--model.sigma=0.02")
    assert result.returncode == 0, result.stderr[-2000:]
    run = next((tmp_path / "runs" / "bottles4-initial").glob("version_*"))
    saved = (run / "config.yaml").read_text()
    assert "sigma: 0.02" in saved and "history: 4" in saved
    assert (run / "checkpoints" / "last.ckpt").is_file()
    rows = list(csv.DictReader(open(run / "metrics.csv")))
    logged = {k for r in rows for k, v in r.items() if v}
    assert {"val/loss_s", "val/loss_u", "val/loss_d", "val/acc_safe", "val/acc_unsafe", "val/cbf_violation_rate"} <= logged
    ckpt = torch.load(run / "checkpoints" / "last.ckpt", weights_only=True)
    assert ckpt["hyper_parameters"]["barrier"]["history"] == 4  # linked from data.history into the config
    assert ckpt["dcbf"]["data"]["transitions"]["free_space_keep"] == 0.1


def test_two_process_data_parallel_training_on_the_cpu(tmp_path, dataset):
    result = run_recipe(
        tmp_path, dataset, "--trainer.strategy=ddp", "--trainer.devices=2", "--trainer.accelerator=cpu",
        "--trainer.max_epochs=1", "--trainer.limit_train_batches=4", "--trainer.limit_val_batches=2",
    )
    assert result.returncode == 0, result.stderr[-3000:]
    assert "Initializing distributed: GLOBAL_RANK: 1, MEMBER: 2/2" in result.stderr
    assert "Starting with 2 processes" in result.stderr


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_two_node_data_parallel_training_as_the_readme_runs_it(tmp_path, dataset):
    """Two "nodes" on this machine, one CPU process each: the README's multi-node command with the
    environment Lightning reads (MASTER_ADDR, MASTER_PORT, NODE_RANK), each node in its own folder."""
    port, nodes = free_port(), []
    for rank in (0, 1):
        folder = tmp_path / f"node{rank}"
        folder.mkdir()
        env = {**os.environ, "MASTER_ADDR": "127.0.0.1", "MASTER_PORT": str(port), "NODE_RANK": str(rank)}
        args = recipe_args(
            folder, dataset, "--trainer.num_nodes=2", "--trainer.devices=1", "--trainer.strategy=ddp", "--trainer.accelerator=cpu",
            "--trainer.max_epochs=1", "--trainer.limit_train_batches=4", "--trainer.limit_val_batches=2",
        )
        nodes.append(subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=folder, env=env))
    try:
        outputs = [node.communicate(timeout=300) for node in nodes]
    finally:
        for node in nodes:
            if node.poll() is None:
                node.kill()
    for node, (_, err) in zip(nodes, outputs):
        assert node.returncode == 0, err[-3000:]
    assert "Initializing distributed: GLOBAL_RANK: 0, MEMBER: 1/2" in outputs[0][1]
    assert "Initializing distributed: GLOBAL_RANK: 1, MEMBER: 2/2" in outputs[1][1]
    assert "Starting with 2 processes" in outputs[0][1]
    assert (tmp_path / "node0" / "runs" / "bottles4-initial").is_dir()  # rank 0 logs; the other node does not
    assert not (tmp_path / "node1" / "runs").exists()


def test_the_module_takes_the_barrier_config_and_still_reads_the_flat_settings_of_older_cards():
    config = BarrierConfig(history=6, **TINY_MODEL)
    module = BarrierModule(config, sigma=0.02)
    assert module.barrier_config == config and module.hparams["barrier"] == config.to_dict() and module.hparams["sigma"] == 0.02
    assert "history" not in module.hparams  # one place for the barrier's settings
    again = BarrierModule(**{k: v for k, v in module.hparams.items() if not k.startswith("_")})  # as a checkpoint rebuilds it
    assert again.barrier_config == config and dict(again.hparams) == dict(module.hparams)
    flat = BarrierModule(history=6, sigma=0.02, **TINY_MODEL)  # the hyperparameters of cards published before
    assert flat.barrier_config == config and dict(flat.hparams) == dict(module.hparams)
    with pytest.raises(TypeError, match="beside `barrier`"):
        BarrierModule(config, history=6)
    with pytest.raises(TypeError, match=r"unexpected arguments \['widths'\]"):
        BarrierModule(widths=3)
