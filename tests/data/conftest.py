"""Factory fixtures: tiny real datasets, collected once per session and copied per test."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from dcbf_zoo.data.collect import CollectRequest, collect
from dcbf_zoo.sim import SceneConfig

TINY_SCENE = SceneConfig(n_objects=3, area=(0.4, 0.4)).to_dict()


def tiny_request(episodes: int = 4, seed: int = 0, policy: str = "backstep") -> CollectRequest:
    return CollectRequest(scene=TINY_SCENE, policy=policy, episodes=episodes, seed=seed)


@pytest.fixture(scope="session")
def template_dataset(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("template") / "tiny"
    collect(root, tiny_request(), progress=False)
    return root


@pytest.fixture
def dataset(template_dataset, tmp_path) -> Path:
    """A fresh copy of a 4-episode, 3-bottle dataset with only its base part."""
    root = tmp_path / "tiny"
    shutil.copytree(template_dataset, root)
    return root
