import pytest

from dcbf_zoo.sim import SceneConfig, SceneConfigError, friction_coefficient


def test_defaults_match_the_paper():
    cfg = SceneConfig()
    assert cfg.bottle_radius == 0.05 and cfg.bottle_height == 0.20
    assert cfg.mass_range == (1.3, 2.0)
    assert cfg.static_friction_range == (0.5, 0.7) and cfg.dynamic_friction_range == (0.3, 0.49)
    assert cfg.max_step == 0.01
    assert cfg.timestep == 0.002


@pytest.mark.parametrize(
    "field, value, fragment",
    [
        ("n_objects", 0, "n_objects=0 is out of range"),
        ("n_objects", 47, "holds 1 to 46 bottles"),
        ("n_objects", 2.5, "expected an integer"),
        ("max_step", 0.02, "max_step=0.02 is out of range: expected a number in [0.0001, 0.01]"),
        ("timestep", float("nan"), "timestep=nan"),
        ("substeps", 0, "substeps=0"),
        ("mass_range", (2.0, 1.0), "mass_range=(2.0, 1.0)"),
        ("ee_height", 0.001, "ee_height"),
        ("table_margin", 0.01, "table_margin=0.01 is too small"),
    ],
)
def test_out_of_range_settings_are_named(field, value, fragment):
    with pytest.raises(SceneConfigError) as error:
        SceneConfig(**{field: value})
    assert fragment in str(error.value)


def test_too_many_objects_suggests_an_area():
    with pytest.raises(SceneConfigError, match=r"use an area of at least 1\.86 x 1\.86 m"):
        SceneConfig(n_objects=160)
    assert SceneConfig(n_objects=160, area=(1.9, 1.9)).n_objects == 160


def test_round_trip_through_dict():
    cfg = SceneConfig(n_objects=10, area=(0.9, 0.7), sleep=True)
    assert SceneConfig.from_dict(cfg.to_dict()) == cfg
    with pytest.raises(SceneConfigError, match="unknown SceneConfig field"):
        SceneConfig.from_dict({"bottles": 3})


def test_friction_mapping_is_the_midpoint_of_the_paper_ranges():
    assert friction_coefficient(0.5, 0.3) == pytest.approx(0.40)
    assert friction_coefficient(0.7, 0.49) == pytest.approx(0.595)
