"""Shared fixtures: tiny scenes that run in milliseconds on the real simulator."""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from factories import tiny_request

from dcbf_zoo.data.collect import collect
from dcbf_zoo.sim import SceneConfig


@pytest.fixture(scope="session", autouse=True)
def verification_cache(tmp_path_factory):
    """Readers remember verified parts; the tests keep that memory out of the user's cache."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("DCBF_ZOO_CACHE", str(tmp_path_factory.mktemp("cache")))
        yield


@pytest.fixture(scope="session", autouse=True)
def user_zoo(tmp_path_factory):
    """The user's own zoo and datasets folders (`dcbf_zoo.places`) live in a temporary folder, so
    that no test publishes into, or reads from, the home directory of whoever runs them."""
    with pytest.MonkeyPatch.context() as patch:
        patch.setenv("XDG_DATA_HOME", str(tmp_path_factory.mktemp("xdg-data")))
        patch.delenv("DCBF_ZOO_CARDS", raising=False)
        patch.delenv("DCBF_ZOO_DATASETS", raising=False)
        yield


@pytest.fixture
def small_config() -> SceneConfig:
    """Four bottles on a 0.6 m square with the paper's properties."""
    return SceneConfig(n_objects=4, area=(0.6, 0.6))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def template_dataset(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("template") / "tiny"
    collect(root, tiny_request(), progress=False)
    return root


@pytest.fixture
def dataset(template_dataset, tmp_path) -> Path:
    """A fresh copy of an 8-episode, 4-bottle dataset with only its base part."""
    root = tmp_path / "tiny"
    shutil.copytree(template_dataset, root)
    return root


def pytest_collection_modifyitems(config, items):
    """The tests that start Ray run in two groups, each one test after another on one worker
    (`xdist_group`, `make test`'s --dist loadgroup): run them first, so that their chains of a
    minute or two run beside the rest of the suite rather than after it."""
    def in_ray_group(item) -> bool:
        return any(str(mark.args[0]).startswith("ray") for mark in item.iter_markers("xdist_group") if mark.args)

    items.sort(key=lambda item: not in_ray_group(item))  # stable: the order within each side is kept
