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
    steps/sim_state    (S, K)     float64  MuJoCo integration state (mjSTATE_INTEGRATION); K = 0 in a
                                           part imported from elsewhere (`restorable` false)
    steps/push_height  (S,)       float64  the pusher's height above the table, m; NaN where the source
                                           did not record it (format 3)
    episodes/ends      (E,)       int64    exclusive end row of each episode in steps/*
    episodes/seed      (E,)       int64    seed of `make_episode` that built the scene and task
    episodes/n_objects (E,)       int64
    episodes/start, episodes/goal          (E, 2)    float64
    episodes/positions                     (E, N, 2) float64  initial bottle positions
    episodes/{mass,friction,static_friction,dynamic_friction,radius,height,yaw}  (E, N) float64
    episodes/model     (E, N)     int64    each object's model: an index into the part's scene config's
                                           object_names (the library objects its objects_from holds when
                                           none are named, sorted by name); -1 for a generated cylinder
                                           (format 4; yaw: its turn about its up, rad)
    episodes/origin_part, episodes/origin_step  (E,) int64  where a re-simulated episode's first
                                                state came from (-1 for episodes started at reset)
    episodes/context   (E,)       int64    leading rows that only give history: no transition
                                           starts there (a re-simulated episode carries the
                                           states before its restored step; format 2)
    overrides/{part,step,object}  (M,) int64  sample keyed by part index in the manifest,
                                              step row in that part, object index
    overrides/label               (M,) int8   1 unsafe, 0 safe

A part *imported* from a steps table (`dcbf dataset import`, `dcbf_zoo.data.importing`) has no
state of our scene: its attribute `restorable` is false, `steps/sim_state` has no columns, its
`scene_config` is empty, `episodes/seed` is -1 and the unseen properties (mass, friction) are
NaN. Its `control_period` and `source` (provenance and licence) are attributes. Everything a
transition needs (robot, objects, labels from tilt) it has; what needs re-simulation (hold
labels, refinement, replays) refuses it.

The steps table (`STEPS_COLUMNS`), the exchange format of `import` and `export-hf --steps`:
one row per control step, an episode's rows together and in step order, Parquet or a Hugging
Face `datasets` folder (`save_to_disk`)::

    episode_index   int       episode id (any integers; each episode's rows together)
    step            int       0, 1, 2, ... within the episode
    robot           2 floats  end-effector x, y, m
    action          2 floats  the move applied at this step, m (ignored at an episode's last step)
    objects         N x 4     x, y, z (m), tilt (rad) of each object; N fixed within an episode
    object_sizes    N x 2     radius, height of each object, m (fixed within an episode)
    push_height     float     optional: the pusher's height above the table, m
    control_period  float     optional (default 0.04): seconds per step, one value for the dataset
    labels          N ints    optional: 1 where the sample at this step is unsafe (default: from tilt)
    history_only    bool      optional: leading rows that only give history (no transition starts there)
"""

from __future__ import annotations

import re

FORMAT_NAME = "dcbf_zoo.dataset"
FORMAT_VERSION = 4
READABLE_VERSIONS = (1, 2, 3, 4)
"""Version 2 added `episodes/context` (a version-1 part reads as if every context were 0);
version 3 added `steps/push_height` and imported parts (an older part reads its scene's
end-effector height there); version 4 added `episodes/model` and `episodes/yaw`, the library
model and turn of each object (an older part's objects are all generated cylinders: -1 and 0)."""
STATE_SPEC = "mjSTATE_INTEGRATION"
MANIFEST = "manifest.json"
CARD = "README.md"
PARTS_DIR = "parts"
LOCK_FILE = ".lock"
STAGING_DIR = ".staging"
TMP_DIR = ".tmp"
BASE_ID = "base"

EPISODE_PARAMS = ("mass", "friction", "static_friction", "dynamic_friction", "radius", "height", "yaw", "model")

# name -> (dtype, shape as symbols); symbols: S steps, E episodes, N objects, K state, M overrides
SCHEMA: dict[str, tuple[str, tuple[str | int, ...]]] = {
    "steps/robot": ("float64", ("S", 2)),
    "steps/action": ("float64", ("S", 2)),
    "steps/objects": ("float64", ("S", "N", 4)),
    "steps/sim_state": ("float64", ("S", "K")),
    "steps/push_height": ("float64", ("S",)),
    "episodes/ends": ("int64", ("E",)),
    "episodes/seed": ("int64", ("E",)),
    "episodes/n_objects": ("int64", ("E",)),
    "episodes/start": ("float64", ("E", 2)),
    "episodes/goal": ("float64", ("E", 2)),
    "episodes/positions": ("float64", ("E", "N", 2)),
    **{f"episodes/{name}": ("int64" if name == "model" else "float64", ("E", "N")) for name in EPISODE_PARAMS},
    "episodes/origin_part": ("int64", ("E",)),
    "episodes/origin_step": ("int64", ("E",)),
    "episodes/context": ("int64", ("E",)),
    "overrides/part": ("int64", ("M",)),
    "overrides/step": ("int64", ("M",)),
    "overrides/object": ("int64", ("M",)),
    "overrides/label": ("int8", ("M",)),
}

ADDED_IN = {"episodes/context": 2, "steps/push_height": 3, "episodes/yaw": 4, "episodes/model": 4}
LIBRARY_DEFAULTS = {"episodes/model": -1, "episodes/yaw": 0.0}
"""What a part older than version 4 holds in the library arrays: every object generated, unturned."""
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


UNRECORDED = ("episodes/mass", "episodes/friction", "episodes/static_friction", "episodes/dynamic_friction", "steps/push_height")
"""Arrays whose NaN means "not recorded": an imported part may not know its objects' unseen
properties, nor the push height; a part we collected records all of them."""

STEPS_COLUMNS: dict[str, tuple[str, str]] = {
    "episode_index": ("int", "required"),
    "step": ("int", "required"),
    "robot": ("2 floats", "required"),
    "action": ("2 floats", "required"),
    "objects": ("N x 4 floats", "required"),
    "object_sizes": ("N x 2 floats", "required"),
    "push_height": ("float", "optional"),
    "control_period": ("float", "optional"),
    "labels": ("N ints", "optional"),
    "history_only": ("bool", "optional"),
}
"""The steps table's columns: (what each row holds, required or optional)."""
DEFAULT_CONTROL_PERIOD = 0.04
"""The control period of a steps table without that column, s (the package's scenes' period)."""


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


class ManifestError(DatasetError):
    """A manifest not shaped as one: `problems` lists every way, one line each (`dcbf dataset validate`
    prints them all; a reader says the first)."""

    def __init__(self, problems: list[str]) -> None:
        more = f" (and {len(problems) - 1} more; run `dcbf dataset validate`)" if len(problems) > 1 else ""
        super().__init__(problems[0] + more)
        self.problems = list(problems)


DATASET_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9._-]{0,80}")
"""A dataset name: a folder name in a datasets search path (`dcbf_zoo.places`) and the card's title,
so no path separator, no leading dot, no space or newline (the zoo's names, `zoo.record.NAME`, are
the lower-case kind of these)."""
DATASET_NAME_RULE = "1 to 81 letters, digits, '.', '-' or '_', starting with a letter or digit"


def check_dataset_name(name: object) -> str:
    """`name` if it is a plain dataset name (DATASET_NAME), else DatasetError saying the rule."""
    if not (isinstance(name, str) and DATASET_NAME.fullmatch(name)):
        raise DatasetError(f"dataset name {name!r}: expected {DATASET_NAME_RULE}")
    return name
