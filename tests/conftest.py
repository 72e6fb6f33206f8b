"""Shared fixtures: tiny scenes that run in milliseconds on the real simulator."""

from __future__ import annotations

import numpy as np
import pytest

from dcbf_zoo.sim import SceneConfig


@pytest.fixture
def small_config() -> SceneConfig:
    """Four bottles on a 0.6 m square, the paper's properties, fewer substeps to keep tests quick."""
    return SceneConfig(n_objects=4, area=(0.6, 0.6))


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)
