"""The on-disk dataset format: names, schema, version and the errors readers raise.

A dataset folder::

    <name>/README.md          dataset card (YAML front matter + prose), regenerated on each write
    <name>/manifest.json      ordered parts: base, then deltas; a version is a prefix of this list
    <name>/parts/<id>.zarr    one Zarr v3 group per part, written once, never modified

Each part's group carries its metadata in its attributes and holds these arrays
(S steps, E episodes, N objects per scene, K state length, M label overrides):

    steps/robot        (S, 2)     float64  end-effector x, y at each step
    steps/action       (S, 2)     float64  action applied at that step (0 at an episode's last step)
    steps/objects      (S, N, 4)  float64  x, y, z, tilt (rad) of each object
    steps/sim_state    (S, K)     float64  MuJoCo integration state (mjSTATE_INTEGRATION)
    episodes/ends      (E,)       int64    exclusive end row of each episode in steps/*
    episodes/seed      (E,)       int64    seed of `make_episode` that built the scene and task
    episodes/n_objects (E,)       int64
    episodes/start, episodes/goal          (E, 2)    float64
    episodes/positions                     (E, N, 2) float64  initial bottle positions
    episodes/{mass,friction,static_friction,dynamic_friction,radius,height}  (E, N) float64
    episodes/origin_part, episodes/origin_step  (E,) int64  where a re-simulated episode's first
                                                state came from (-1 for episodes started at reset)
    episodes/context   (E,)       int64    leading rows that only give history: no transition
                                           starts there (a re-simulated episode carries the
                                           states before its restored step; format 2)
    overrides/{part,step,object}  (M,) int64  sample keyed by part index in the manifest,
                                              step row in that part, object index
    overrides/label               (M,) int8   1 unsafe, 0 safe
"""

from __future__ import annotations

FORMAT_NAME = "dcbf_zoo.dataset"
FORMAT_VERSION = 2
READABLE_VERSIONS = (1, 2)
"""Version 2 added `episodes/context`; a version-1 part reads as if every context were 0."""
STATE_SPEC = "mjSTATE_INTEGRATION"
MANIFEST = "manifest.json"
CARD = "README.md"
PARTS_DIR = "parts"
LOCK_FILE = ".lock"
STAGING_DIR = ".staging"
TMP_DIR = ".tmp"
BASE_ID = "base"

EPISODE_PARAMS = ("mass", "friction", "static_friction", "dynamic_friction", "radius", "height")

# name -> (dtype, shape as symbols); symbols: S steps, E episodes, N objects, K state, M overrides
SCHEMA: dict[str, tuple[str, tuple[str | int, ...]]] = {
    "steps/robot": ("float64", ("S", 2)),
    "steps/action": ("float64", ("S", 2)),
    "steps/objects": ("float64", ("S", "N", 4)),
    "steps/sim_state": ("float64", ("S", "K")),
    "episodes/ends": ("int64", ("E",)),
    "episodes/seed": ("int64", ("E",)),
    "episodes/n_objects": ("int64", ("E",)),
    "episodes/start": ("float64", ("E", 2)),
    "episodes/goal": ("float64", ("E", 2)),
    "episodes/positions": ("float64", ("E", "N", 2)),
    **{f"episodes/{name}": ("float64", ("E", "N")) for name in EPISODE_PARAMS},
    "episodes/origin_part": ("int64", ("E",)),
    "episodes/origin_step": ("int64", ("E",)),
    "episodes/context": ("int64", ("E",)),
    "overrides/part": ("int64", ("M",)),
    "overrides/step": ("int64", ("M",)),
    "overrides/object": ("int64", ("M",)),
    "overrides/label": ("int8", ("M",)),
}

ADDED_IN = {"episodes/context": 2}
"""Arrays a part of an older format version does not have."""


def schema_for(version: int) -> dict[str, tuple[str, tuple[str | int, ...]]]:
    """The arrays a part of format `version` holds."""
    return {name: spec for name, spec in SCHEMA.items() if ADDED_IN.get(name, 1) <= version}


REQUIRED_PART_ATTRS = ("format", "format_version", "part_id", "kind", "parent", "producer", "scene_config", "n_objects")
REQUIRED_CARD_FIELDS = (
    "name",
    "version",
    "license",
    "format_version",
    "scene",
    "object_counts",
    "counts",
    "collection_policy",
    "lineage",
)


class DatasetError(Exception):
    """A dataset cannot be opened, read or written as asked."""


class FormatVersionError(DatasetError):
    """The store was written in a format version this code does not read."""

    def __init__(self, where: str, found: object, supported: tuple[int, ...] = READABLE_VERSIONS) -> None:
        readable = ", ".join(str(v) for v in supported)
        super().__init__(f"{where} has format_version {found!r}; this dcbf_zoo reads format_version {readable}")
        self.found = found
        self.supported = supported


class VersionNotFoundError(DatasetError):
    """A version name that is not a part of the manifest."""


class DatasetLockedError(DatasetError):
    """Another process is writing to the dataset."""
