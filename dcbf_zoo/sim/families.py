"""Named scene families: the objects and layouts the package's scenes come in.

Each is a `SceneConfig` template (`family(name, n_objects=..., area=...)` makes the scene): its
object kinds, layout and the end effector's height, chosen so that the pusher meets every
object between 0.3 and 0.8 of its height. `bottles` is the paper's scene; the others cover the
envelope that geometry-aware barriers are to be trained and tested on: radius 3-6 cm, height
12-30 cm, mass 0.5-2 kg. `household` and `household-dense` (rows 2 mm apart) draw LIBERO's object
models (`HOUSEHOLD`, `dcbf_zoo.sim.object_library`): 2-25 cm tall, 20-550 g, pushed at 5 cm.
`counter` is a table of its own size, 3 m x 2 m, for 150 to 400 objects and 2.5 m paths, and
`counter-hand` the same counter with a person's hand at work on its far side (`dcbf_zoo.sim.others`).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any, NamedTuple

from dcbf_zoo.sim.config import ObjectKind, SceneConfig, SceneConfigError

THIN_TALL = ObjectKind(radius=(0.03, 0.035), height=(0.25, 0.30), mass=(0.5, 1.0))
BOTTLE = ObjectKind(radius=(0.05, 0.05), height=(0.20, 0.20), mass=(1.3, 2.0))
SHORT_JAR = ObjectKind(radius=(0.04, 0.05), height=(0.12, 0.16), mass=(0.8, 1.5))
WIDE = ObjectKind(radius=(0.055, 0.06), height=(0.18, 0.24), mass=(1.5, 2.0))
MEDIUM = ObjectKind(radius=(0.038, 0.045), height=(0.16, 0.24), mass=(0.8, 1.6))
"""Held out: sizes inside the envelope of the others, between them; no shipped dataset collects it."""

HOUSEHOLD = ("libero:2", "libero:3")
"""The package's household library: LIBERO's object models, packs 2 and 3 (the `household` extra),
the only packs training and validation data are drawn from; packs 1, 4 and 5 are held out for tests."""

COUNTER_KINDS = (replace(THIN_TALL, share=3.0), SHORT_JAR, BOTTLE)
"""A kitchen counter's objects, inside the envelope of the mixed barriers' data: mostly thin bottles, so
that 400 stand on 3 m x 2 m (under 0.92 of the placement's limit, `SceneConfig.capacity`)."""
COUNTER = {
    "kinds": COUNTER_KINDS, "ee_height": 0.09, "area": (3.0, 2.0), "path_length": 2.5, "path_band": (-0.9, -0.45),
}
"""A long counter (issue 34): objects over 3 m x 2 m, a 2.5 m path along its length worked from the near
side (start and goal at y from -0.9 to -0.45 m), its ends inside the area, cleared of objects."""
HAND = {"others": "hand", "hand_lane": 0.8, "hand_speed": 0.075}
"""A person's hand sweeping the counter's far side (`dcbf_zoo.sim.others`) at 7.5 cm/s, its lane at
y = 0.8 m: 1.25 to 1.7 m from the robot's path."""

FAMILIES: dict[str, dict[str, Any]] = {
    "bottles": {},
    "thin-tall": {"kinds": (THIN_TALL,), "ee_height": 0.12},
    "short-jars": {"kinds": (SHORT_JAR,), "ee_height": 0.08},
    "mixed": {"kinds": (THIN_TALL, BOTTLE, SHORT_JAR, WIDE), "ee_height": 0.09},
    "shelf": {"kinds": (THIN_TALL, BOTTLE, SHORT_JAR, WIDE), "ee_height": 0.09, "layout": "rows"},
    "clusters": {"kinds": (THIN_TALL, BOTTLE, SHORT_JAR, WIDE), "ee_height": 0.09, "layout": "clusters"},
    "medium": {"kinds": (MEDIUM,), "ee_height": 0.10},
    "household": {"objects_from": HOUSEHOLD, "ee_height": 0.05},
    "household-dense": {
        "objects_from": HOUSEHOLD, "ee_height": 0.05, "layout": "rows", "placement_gap": 0.002,
        "row_gap": (0.002, 0.002), "row_spacing": (0.002, 0.002),
    },
    "counter": COUNTER,
    "counter-hand": {**COUNTER, **HAND},
}
"""Each family's fields that differ from `SceneConfig`'s defaults."""


class Library(NamedTuple):
    """Object models a family draws instead of its own kinds (`SceneConfig.objects_from`,
    `object_names`, `object_up`), as `dcbf collect`, `dcbf benchmark` and the refinement loop's
    measurements are told them by --objects-from and its companions. Empty: the family's own objects."""

    objects_from: tuple[str, ...] = ()
    object_names: tuple[str, ...] = ()
    object_up: tuple[str, ...] = ()

    def fields(self) -> dict[str, tuple]:
        """The SceneConfig fields it sets ({} without a library): the models in place of any kinds
        the family has (a shelf of your objects keeps the shelf's layout and push height)."""
        return {"kinds": (), **{k: tuple(v) for k, v in self._asdict().items()}} if self.objects_from else {}

    def base(self, name: str) -> str:
        """The family whose layout and push height the models take: the household family's for the
        default `bottles` (a pusher at a bottle's 10 cm passes over most household objects), else `name`'s."""
        return "household" if self.objects_from and name == "bottles" else name


def family(name: str, **overrides: Any) -> SceneConfig:
    """The scene config of family `name`, with `overrides` (e.g. n_objects, area) applied."""
    if name not in FAMILIES:
        raise SceneConfigError(f"scene family {name!r}: expected one of {', '.join(FAMILIES)}")
    return replace(SceneConfig(), **{**FAMILIES[name], **overrides})


def push_fraction(config: SceneConfig) -> tuple[float, float]:
    """The range of heights, as a fraction of an object's height, at which the pusher meets the
    objects of `config`: (ee_height / tallest, ee_height / shortest)."""
    return config.ee_height / config.tallest, config.ee_height / config.shortest


DENSITY = 40.0
"""Up to 40 objects stand in the default 1 m x 1 m area; beyond, the area grows to keep 40 per square metre."""


PLACEABLE = 0.9
"""A family whose largest objects cannot stand at 40 per square metre gets the area that holds
them at this share of the placement's limit (`SceneConfig.capacity`)."""


def scene_for(n_objects: int, control_period: float | None = None, family_name: str = "bottles", library: Library = Library()) -> SceneConfig:
    """The scene every closed-loop measurement uses for `n_objects` objects of a scene family
    (`dcbf_zoo.sim.families`; default the paper's bottles), its objects drawn from `library`'s
    models when it names some (`Library.base`: the family they take); at another control period
    (s, a multiple of the 2 ms timestep) than the default 40 ms, with as many fewer or more MuJoCo
    steps per control step."""
    family_name, fields = library.base(family_name), library.fields()
    if "area" in FAMILIES.get(family_name, {}):  # a family of its own size (a counter): every count on it
        return at_period(family(family_name, n_objects=n_objects, **fields), control_period)
    side = max(1.0, math.sqrt(n_objects / DENSITY))
    scene = family(family_name, n_objects=1, area=(side, side), **fields)
    footprint = scene.area[0] * scene.area[1] / max(scene.capacity(), 1)  # m^2 per object at the limit
    side = max(side, math.sqrt(n_objects * footprint / PLACEABLE))
    return at_period(family(family_name, n_objects=n_objects, area=(side, side), **fields), control_period)


def at_period(scene: SceneConfig, control_period: float | None) -> SceneConfig:
    """`scene` at `control_period` s (a multiple of its timestep) by its MuJoCo steps per control
    step; as it is for None."""
    if control_period is None:
        return scene
    substeps = round(control_period / scene.timestep)
    if substeps < 1 or abs(substeps * scene.timestep - control_period) > 1e-9:
        raise ValueError(f"control_period={control_period!r}: expected a positive multiple of the {scene.timestep} s timestep")
    return replace(scene, substeps=substeps)
