"""The words every `dcbf` command uses, each defined once, as dataclass fields the commands are
made of (`options.add_fields` turns a field's type, default and docstring into its option).

- `--barrier NAME`: the published barrier a command reads, `recommended` unless told (a zoo name,
  an alias, or a published folder; the zoo resolves it, `dcbf_zoo.zoo.load`). `dcbf publish`
  names the barrier it writes with the same word, since that is the name every other command
  will then take. `dcbf benchmark --methods ours:NAME` is a method, not a barrier, and
  `--initial` is the barrier its method Initial runs, so the benchmark keeps both.
- `--dataset`: a dataset a command reads (a folder, or a name from the dataset search path);
  `--out`: what a command writes (a dataset, a folder, a picture). `--steps`: a steps table or
  recorded states, read. A command that adds a delta to a dataset (refine, relabel) reads it.
- `--objects N [N ...]`: object counts, a list in every command; a command that runs one task
  runs it once per count (`counted` names each count's files).
- `--seed S`: where a command's seeds start, chosen by what its tasks are for (episode k of a
  run uses S + k):

  | tasks for | seed | commands |
  |---|---|---|
  | training data | `TRAINING_SEED` (0) | collect |
  | evaluation | `EVALUATION_SEED` (10000, the benchmark's) | benchmark |
  | validation | `VALIDATION_SEED` (20000) | calibrate |
  | looking at one task | `DEMO_SEED` (3, the demo's) | demo, render, explain, value-map |
  | drawing samples, not tasks | 0 (`RefineConfig.seed`) | refine |

  Margins are thus chosen on tasks the benchmark never runs, and the commands that show one task
  show the same one unless told: the demo's, 40 bottles where Do Nothing tips bottles and the
  filter none (the benchmark's first task, 10000, leaves Do Nothing upright: nothing to show).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from dcbf_zoo.cli.options import option, whole_number
from dcbf_zoo.data.collect import CollectRequest
from dcbf_zoo.evaluation.benchmark import BenchmarkConfig
from dcbf_zoo.evaluation.calibrate import CALIBRATION_SEED
from dcbf_zoo.sim.robots import ROBOTS

RECOMMENDED = "recommended"
"""The zoo's alias for its recommended barrier: what `--barrier` reads unless told."""
TRAINING_SEED = CollectRequest.seed
"""Datasets' episodes start here (`dcbf collect`)."""
EVALUATION_SEED = BenchmarkConfig.seed
"""The benchmark's tasks start here, and so does every task a command shows."""
VALIDATION_SEED = CALIBRATION_SEED
"""Calibration's tasks start here, clear of the benchmark's."""
DEMO_SEED = 3
"""The task every command that shows one task shows unless told (`make demo`'s)."""
COUNT = whole_number(1)
"""How many of something (objects, episodes, workers): at least one."""


@dataclass(frozen=True, kw_only=True)
class Barrier:
    barrier: str = RECOMMENDED
    """The published barrier: a zoo name, an alias such as recommended, or a published folder's path."""


@dataclass(frozen=True, kw_only=True)
class Margin:
    margin: float | None = None
    """The filter's margin, B_global >= margin accepting a move (default: the barrier card's)."""


@dataclass(frozen=True, kw_only=True)
class Task:
    objects: tuple[int, ...] = option((40,), parse=COUNT)
    """Object counts of the task, one run each."""
    seed: int = DEMO_SEED
    """The task's seed (the demo's task unless told)."""


@dataclass(frozen=True, kw_only=True)
class Robot:
    robot: str = option("sphere", choices=tuple(ROBOTS))
    """What pushes: sphere (the kinematic ball of the zoo's data) or panda (a Franka Panda's tool tip)."""


@dataclass(frozen=True, kw_only=True)
class Fan:
    fan: bool = False
    """Draw the filter's candidate fan in the video, coloured by B (red below its margin, green
    above), and outline the object that bound its choice (a dataset episode is then replayed
    through --barrier, asked at each step)."""


@dataclass(frozen=True, kw_only=True)
class Version:
    version: str | None = None
    """The dataset's version (default: the newest)."""


@dataclass(frozen=True, kw_only=True)
class Dataset(Version):
    dataset: str
    """The dataset: a folder, or a name from the dataset search path (e.g. bottles-4)."""


@dataclass(frozen=True, kw_only=True)
class Episode(Version):
    dataset: str | None = None
    """Instead of a task: a dataset (a folder, or a name such as bottles-4) whose episode to replay."""
    part: str = "base"
    """With --dataset: the part holding the episode."""
    episode: int = option(0, parse=whole_number(0))
    """The episode's index (in the --dataset part, or in a steps table)."""


@dataclass(frozen=True, kw_only=True)
class Zoo:
    cards_dir: str | None = None
    """The zoo folder to read the barrier from, or publish into (default: the search path,
    $DCBF_ZOO_CARDS, your own zoo, then the shipped zoo; what is written goes to your own)."""


@dataclass(frozen=True, kw_only=True)
class Workers:
    workers: int = option(1, parse=COUNT)
    """Worker processes; with Ray, jobs at once."""


@dataclass(frozen=True, kw_only=True)
class Progress:
    quiet: bool = False
    """No progress bar."""


def counted(path: Path, n: int, counts: tuple[int, ...]) -> Path:
    """`path` for the run at `n` objects: as given when there is one count; with several, each
    count's file is told apart by `-<n>objects` before its suffix (demo-40objects.png)."""
    return path if len(counts) == 1 else path.with_name(f"{path.stem}-{n}objects{path.suffix}")
