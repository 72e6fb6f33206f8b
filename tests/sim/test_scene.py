import numpy as np
import pytest

from dcbf_zoo.sim import SceneConfig, SceneConfigError, SceneSpec, place_discs, sample_scene


def pairwise_min_distance(points: np.ndarray) -> float:
    d = np.linalg.norm(points[:, None] - points[None], axis=2)
    d[np.diag_indices(len(points))] = np.inf
    return float(d.min())


@pytest.mark.parametrize("n, area", [(1, (1.0, 1.0)), (4, (1.0, 1.0)), (40, (1.0, 1.0)), (160, (1.9, 1.9))])
def test_bottles_do_not_overlap_and_stay_in_the_area(n, area):
    cfg = SceneConfig(n_objects=n, area=area)
    spec = sample_scene(cfg, np.random.default_rng(n))
    assert spec.positions.shape == (n, 2)
    if n > 1:
        assert pairwise_min_distance(spec.positions) >= 2 * cfg.bottle_radius + cfg.placement_gap
    half = np.array(area) / 2 - cfg.bottle_radius
    assert np.all(np.abs(spec.positions) <= half + 1e-12)


def test_properties_are_drawn_per_bottle_within_the_paper_ranges():
    cfg = SceneConfig(n_objects=40)
    spec = sample_scene(cfg, np.random.default_rng(0))
    assert np.all((spec.mass >= 1.3) & (spec.mass <= 2.0))
    assert np.all((spec.static_friction >= 0.5) & (spec.static_friction <= 0.7))
    assert np.all((spec.dynamic_friction >= 0.3) & (spec.dynamic_friction <= 0.49))
    assert np.all((spec.friction >= 0.40) & (spec.friction <= 0.595))
    assert len(np.unique(spec.mass)) == 40  # drawn per bottle, not shared
    np.testing.assert_array_equal(spec.radius, np.full(40, 0.05))
    np.testing.assert_array_equal(spec.height, np.full(40, 0.20))


def test_same_seed_same_scene_other_seed_other_scene():
    cfg = SceneConfig(n_objects=10)
    a = sample_scene(cfg, np.random.default_rng(7))
    b = sample_scene(cfg, np.random.default_rng(7))
    c = sample_scene(cfg, np.random.default_rng(8))
    np.testing.assert_array_equal(a.positions, b.positions)
    np.testing.assert_array_equal(a.mass, b.mass)
    assert not np.array_equal(a.positions, c.positions)


def test_placement_that_cannot_finish_raises_a_clear_error():
    with pytest.raises(SceneConfigError, match="could not place 30 bottles"):
        place_discs(30, 0.05, 0.005, (0.5, 0.5), np.random.default_rng(0))


def test_spec_checks_shapes():
    cfg = SceneConfig()
    with pytest.raises(ValueError, match=r"SceneSpec.mass has shape \(3,\), expected \(2,\)"):
        SceneSpec(np.zeros((2, 2)), np.full(2, 0.05), np.full(2, 0.2), np.ones(3), np.ones(2), np.ones(2))
    assert SceneSpec.uniform(np.zeros((1, 2)), cfg).n_objects == 1
