"""Small builders shared by tests (importable: `tests/` is on pytest's pythonpath)."""

from __future__ import annotations

import sys
from pathlib import Path

from dcbf_zoo.data.collect import CollectRequest
from dcbf_zoo.sim import SceneConfig

REPO = Path(__file__).resolve().parents[1]
TINY_SCENE = SceneConfig(n_objects=4, area=(0.4, 0.4)).to_dict()


def tiny_request(episodes: int = 8, seed: int = 0, policy: str = "backstep") -> CollectRequest:
    return CollectRequest(scene=TINY_SCENE, policy=policy, episodes=episodes, seed=seed)


def interrupt_after(count: int):
    """An `on_episode` callback that raises KeyboardInterrupt once `count` episodes have finished, as Ctrl-C would."""
    seen: list[int] = []

    def on_episode(k: int) -> None:
        seen.append(k)
        if len(seen) == count:
            raise KeyboardInterrupt

    return on_episode


def recipe_args(tmp_path, dataset, *extra) -> list[str]:
    config = REPO / "recipes" / "configs" / "bottles4_initial.yaml"
    return [
        sys.executable, str(REPO / "recipes" / "train.py"), "fit", "--config", str(config),
        f"--data.dataset={dataset}", "--data.batch_size=256", "--model.barrier.lstm_hidden=8",
        f"--trainer.default_root_dir={tmp_path}", f"--trainer.logger.init_args.save_dir={tmp_path / 'runs'}",
        "--trainer.enable_progress_bar=false", *extra,
    ]
