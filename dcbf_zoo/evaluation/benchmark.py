"""`dcbf benchmark`: the paper's evaluation (Sec. VI) over methods x object counts x episodes.

Every method sees the same seeded tasks (episode k of a cell is `make_episode(config, seed +
k)`). Episodes run in worker processes and each result is appended at once to
`results.jsonl`, so an interrupted benchmark resumes where it stopped. Then come the tables
(markdown and CSV) and the pictures: safe-and-reach rate against object count (the paper's
Fig. 3), safe rate and mean final distance (its Fig. 4), and tilt-over-time traces of the
touched bottles for Do Nothing and Ours on one task (its Fig. 1).

`robot` picks what pushes (`dcbf_zoo.sim.robots`): the kinematic sphere the zoo's data came from,
or the Franka Panda, whose rows also count the steps in which the arm (not its tool) touched a
bottle and the tracking error between its commanded and achieved tip.

`heading` turns every task, for every method, the oracle and the baselines included, about the
table's centre (`dcbf_zoo.sim.heading`): a fixed number of degrees, or "random", drawn per task
from its seed. `perception` makes the filtered methods see the objects through a perception model
(noise, delay, dropout; `dcbf_zoo.runtime.perception`) while the world stays exact.
`friction_cone` elliptic makes the friction the same at every heading (MuJoCo's default pyramid
is weaker along the diagonals: `benchmarks/physics.py headings`). All three are recorded in every
row, and a run folder holds rows of one setting of each only.
"""

from __future__ import annotations

import csv
import json
import math
import time
import warnings
from dataclasses import dataclass, replace
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from dcbf_zoo._version import describe as describe_versions
from dcbf_zoo._version import differences, stack_versions
from dcbf_zoo.control import make_controller
from dcbf_zoo.evaluation.closed_loop import filtered_nominal, make_perception, published_barrier, scene_for, scene_filter
from dcbf_zoo.evaluation.plots import draw_tilt_traces, draw_top_down
from dcbf_zoo.jobs import Executor, run_jobs
from dcbf_zoo.rollout.episode import run_episode
from dcbf_zoo.runtime.envelope import EnvelopeWarning
from dcbf_zoo.runtime.oracle import PhysicsOracleFilter
from dcbf_zoo.sim.config import FRICTION_CONES, SceneConfig
from dcbf_zoo.sim.families import Library
from dcbf_zoo.sim.heading import RANDOM, heading_setting, setting_range
from dcbf_zoo.sim.robots import check_robot
from dcbf_zoo.sim.tasks import REFERENCE_PERIOD
from dcbf_zoo.zoo.load import list_barriers
from dcbf_zoo.zoo.publish import rewrite_record

BASELINES = ("do_nothing", "backstep", "apf")
ORACLE = "oracle"
INITIAL = "initial"
DEFAULT_COUNTS = (4, 10, 20, 40)
DEFAULT_INITIAL = "bottles4-hold10-initial"
"""The barrier the benchmark calls Initial; Ours are the refined barriers grown from it."""
LABELS = {"do_nothing": "Do Nothing", "backstep": "Back-stepping", "apf": "APF", INITIAL: "Initial", ORACLE: "Oracle"}


def default_methods(initial: str = DEFAULT_INITIAL, cards_dir: Path | None = None) -> list[str]:
    """Baselines, the initial barrier, every published barrier refined from it (as `ours:<name>`:
    `bottles4-hold10-initial` -> `bottles4-hold10-refined-*`), the oracle."""
    family = initial.removesuffix("initial") + "refined"
    refined = [r.name for r in list_barriers(cards_dir) if r.name.startswith(family)]
    return [*BASELINES, INITIAL, *[f"ours:{name}" for name in refined], ORACLE]


def label(method: str) -> str:
    if method.startswith("ours:"):
        name = method.split(":", 1)[1]
        sigma = name.rsplit("-s", 1)[-1]
        return f"Ours (σ={sigma})" if "-s" in name and sigma.replace(".", "", 1).isdigit() else f"Ours: {name}"
    return LABELS.get(method, method)


def make_method(method: str, config: SceneConfig, initial: str, perception: str | None = None, seed: int = 0):
    """The controller a benchmark method names: a baseline, or Do Nothing behind a filter; a learned
    filter sees the objects through `perception` (a spec, `make_perception`), seeded by the task's
    `seed`. The baselines and the oracle see the world as it is."""
    if method in BASELINES:
        return make_controller(method, config)
    if method == ORACLE:
        return filtered_nominal(PhysicsOracleFilter(), config, name=ORACLE)
    name = initial if method == INITIAL else method.split(":", 1)[1]
    perceived = None if perception is None else make_perception(perception, seed)
    return filtered_nominal(scene_filter(published_barrier(name), config), config, name=method, perception=perceived)


def benchmark_scene(
    n_objects: int, control_period: float, family: str, heading: float | str = 0.0, friction_cone: str = "pyramidal", library: Library = Library()
) -> SceneConfig:
    """The scene of a benchmark cell (`scene_for`, its objects from `library` when it names models)
    at a heading setting (degrees or "random") and with a friction cone; at heading 0 and the
    pyramidal cone, `scene_for`'s scene unchanged."""
    scene = scene_for(n_objects, control_period, family, Library(*library))
    return replace(scene, heading=setting_range(heading), friction_cone=friction_cone)


class Timed:
    """Wraps a controller and times its `act` (the filter's latency, for filtered methods)."""

    def __init__(self, inner) -> None:
        self.inner, self.name, self.seconds, self.calls = inner, inner.name, 0.0, 0

    def reset(self) -> None:
        self.inner.reset()

    def bind(self, world) -> None:
        if hasattr(self.inner, "bind"):
            self.inner.bind(world)

    def act(self, observation):
        started = time.perf_counter()
        u = self.inner.act(observation)
        self.seconds += time.perf_counter() - started
        self.calls += 1
        return u


class Job(NamedTuple):
    """One episode of one method: what a worker process (or a Ray task) is sent."""

    method: str
    """do_nothing, backstep, apf, initial, ours:<published barrier> or oracle."""
    objects: int
    """Bottles in the scene."""
    seed: int
    """The task's seed (`make_episode`)."""
    initial: str
    """The barrier the benchmark calls Initial."""
    control_period: float
    """Seconds per control step."""
    family: str
    """The scene family (`dcbf_zoo.sim.families`)."""
    robot: str
    """What pushes (`dcbf_zoo.sim.robots`)."""
    heading: float | str = 0.0
    """The heading setting: degrees every task is turned by, or "random" (drawn per task)."""
    perception: str | None = None
    """The learned filters' perception spec, or None (they see the exact states)."""
    friction_cone: str = "pyramidal"
    """MuJoCo's friction cone of the scene (`SceneConfig.friction_cone`)."""
    library: Library = Library()
    """The object models the scene draws instead of the family's own (`BenchmarkConfig.objects_from`)."""


def run_job(job: Job) -> dict[str, Any]:
    """One episode of one method; a JSON-ready row."""
    config = benchmark_scene(job.objects, job.control_period, job.family, job.heading, job.friction_cone, job.library)
    controller = Timed(make_method(job.method, config, job.initial, job.perception, job.seed))
    started = time.perf_counter()
    with warnings.catch_warnings():  # a benchmark at another period is outside on purpose: say so once, in the README
        warnings.simplefilter("ignore", EnvelopeWarning)
        result, record = run_episode(config, job.seed, controller, record_states=False, robot=job.robot)
    return {
        "method": job.method,
        "objects": job.objects,
        "seed": job.seed,
        "reached": bool(result.reached),
        "safe": bool(result.safe),
        "final_distance": float(result.final_distance),
        "max_tilt_deg": float(np.max(result.max_tilt_deg)),
        "stalled": bool(result.stalled),
        "path_length": float(result.path_length),
        "steps": int(result.steps),
        "barrier": job.initial if job.method == INITIAL else None,
        "control_period": job.control_period,
        "family": job.family,
        "robot": job.robot,
        "heading": job.heading,
        "heading_deg": math.degrees(record.spec.heading),
        "perception": job.perception,
        "friction_cone": job.friction_cone,
        **({key: list(value) for key, value in Library(*job.library)._asdict().items()} if Library(*job.library).objects_from else {}),
        "arm_contact_steps": int(result.arm_contact_steps),
        "tracking_error_median": float(result.tracking_error_median),
        "tracking_error_max": float(result.tracking_error_max),
        "step_latency_ms": 1e3 * controller.seconds / max(controller.calls, 1),
        "wall_s": time.perf_counter() - started,
    }


@dataclass(frozen=True)
class BenchmarkConfig:
    methods: tuple[str, ...]
    """Methods to run: do_nothing, backstep, apf, initial, ours:<published barrier>, oracle."""
    counts: tuple[int, ...] = DEFAULT_COUNTS
    """Bottle counts, one cell each (beyond 40 the area grows to keep 40 per square metre)."""
    episodes: int = 100
    """Seeded tasks per method and bottle count."""
    oracle_episodes: int = 20
    """Tasks for the physics oracle, the first of the same ones (it is slow)."""
    seed: int = 10_000
    """Episode k of every cell is task seed + k."""
    initial: str = DEFAULT_INITIAL
    """The barrier called Initial; Ours are the published barriers refined from it."""
    control_period: float = REFERENCE_PERIOD
    """Seconds per control step of every scene (a multiple of the 2 ms timestep); the filters are
    told it, and adapt to it when it is not their barrier's."""
    family: str = "bottles"
    """The scene family of every task (`dcbf_zoo.sim.families`): its objects' kinds and layout."""
    robot: str = "sphere"
    """What pushes: sphere (the kinematic ball of the zoo's data) or panda (a Franka Panda's tool tip,
    its joints driven by mink's IK through the arm's own actuators)."""
    heading: float | str = 0.0
    """DEG|random: the heading every task is travelled at, for every method, degrees in [-360, 360]
    (the whole world turned about the table's centre), or random: drawn per task from its seed,
    uniform over the circle."""
    perception: str | None = None
    """What the learned filters see instead of the exact object states, e.g.
    noise=0.005,tilt=1.5,delay=1,dropout=0.02 (dcbf_zoo.runtime.perception); the world, the
    baselines and the oracle stay exact."""
    friction_cone: str = "pyramidal"
    """MuJoCo's friction cone of every scene: pyramidal (the zoo's data; its friction depends on the
    heading, weaker along the diagonals) or elliptic (the same at every heading)."""
    objects_from: tuple[str, ...] = ()
    """Object models every task's objects are drawn from instead of the family's kinds: folders of
    MJCF files or installed packages of them (e.g. libero:1), as `dcbf collect --objects-from` takes
    them; with the default family, the household family's push height and layout."""
    object_names: tuple[str, ...] = ()
    """With objects_from: the models to draw from, by name (default: every object the sources hold)."""
    object_up: tuple[str, ...] = ()
    """With objects_from: up axes stated per model, NAME=x,y,z in the model's frame."""

    def __post_init__(self) -> None:
        for name in ("objects_from", "object_names", "object_up"):
            object.__setattr__(self, name, tuple(getattr(self, name)))
        if (self.object_names or self.object_up) and not self.objects_from:
            raise ValueError("object_names and object_up name models of a library: give objects_from too")
        check_robot(self.robot)
        object.__setattr__(self, "heading", heading_setting(self.heading))
        if self.friction_cone not in FRICTION_CONES:
            raise ValueError(f"friction_cone={self.friction_cone!r}: expected one of {', '.join(FRICTION_CONES)}")
        if self.robot != "sphere" and self.heading != 0.0:
            raise ValueError(f"heading={self.heading!r} with robot={self.robot!r}: only the sphere pushes turned tasks (the Panda's gantry runs along x)")

    def jobs(self) -> list[Job]:
        # Interleave methods so that a partial run already covers every method.
        out = []
        for n in self.counts:
            for k in range(self.episodes):
                for method in self.methods:
                    if method == ORACLE and k >= self.oracle_episodes:
                        continue
                    out.append(
                        Job(
                            method, n, self.seed + k, self.initial, self.control_period, self.family, self.robot, self.heading,
                            self.perception, self.friction_cone, self.library,
                        )
                    )
        return out

    @property
    def library(self) -> Library:
        """The object models the tasks draw (`objects_from`, `object_names`, `object_up`)."""
        return Library(self.objects_from, self.object_names, self.object_up)


RUNS_DIR = Path("runs") / "benchmark"
"""Where a benchmark goes unless told: never the shipped docs/rates/paper, which only an explicit
`--out docs/rates/paper` rewrites."""


def fresh_run_folder(runs_dir: Path = RUNS_DIR, now: datetime | None = None) -> Path:
    """A new folder for one benchmark run, named by its UTC start time (to the second; a clash,
    two runs started within the same second, gets a numbered suffix rather than sharing results)."""
    stamp = (now or datetime.now(timezone.utc)).strftime("%Y%m%dT%H%M%SZ")
    folder, k = runs_dir / stamp, 1
    while folder.exists():
        folder, k = runs_dir / f"{stamp}-{k}", k + 1
    return folder


VERSIONS = "versions.json"
"""Beside a run's results.jsonl: the MuJoCo, torch and NumPy its rows were made with."""
SHIPPED_RESULTS = Path("docs") / "rates" / "paper"
"""The repository's committed benchmark (seen from a checkout's root), which a run is compared with."""


class VersionMismatch(ValueError):
    """A run folder's rows were made with another MuJoCo, torch or NumPy than this one."""


def recorded_versions(folder: Path) -> dict[str, str] | None:
    """The versions a results folder records, or None (a folder written before they were kept)."""
    path = Path(folder) / VERSIONS
    return json.loads(path.read_text()) if path.is_file() else None


def stamp_versions(out: Path, has_rows: bool) -> None:
    """Record this stack in out/versions.json; refuse to add rows to a folder whose rows another
    stack made (one table would mix two simulators). A folder of older rows without a record is
    left without one."""
    recorded = recorded_versions(out)
    if recorded is not None:
        moved = differences(recorded)
        if moved and has_rows:
            raise VersionMismatch(
                f"{out}: its results were made with {describe_versions(recorded)} ({'; '.join(moved)}); "
                "finish it with those versions installed (make setup) or give a new --out"
            )
        if not moved:
            return
    elif has_rows:
        return
    (out / VERSIONS).write_text(json.dumps(stack_versions(), indent=1) + "\n")


def version_notes(config: BenchmarkConfig, shipped: Path = SHIPPED_RESULTS, cards_dir: Path | None = None) -> list[str]:
    """One line for each recorded result this run would be compared with that another stack made:
    the shipped benchmark (when run from a checkout) and each measured barrier's card cells."""
    notes = []
    if moved := differences(recorded_versions(shipped)):
        notes.append(f"the shipped results in {shipped} were made with other versions ({'; '.join(moved)}): rows will differ from them")
    names = {config.initial if m == INITIAL else m.split(":", 1)[1] for m in config.methods if m == INITIAL or m.startswith("ours:")}
    for name in sorted(names):
        record = published_barrier(name, cards_dir).record
        if record is not None and (moved := differences(record.benchmark_versions or record.versions)):
            notes.append(f"{name}'s card was measured with other versions ({'; '.join(moved)})")
    return notes


def run_benchmark(
    config: BenchmarkConfig, out: Path, workers: int = 2, progress: bool = True, executor: Executor | None = None
) -> list[dict[str, Any]]:
    """Run every missing episode, appending to out/results.jsonl; return all rows. `executor` runs
    the episodes (default: local worker processes); only this process writes the file. The stack
    it runs on is recorded in out/versions.json; VersionMismatch for a folder another stack began,
    SettingsMismatch for one whose rows ran at another heading or perception."""
    out.mkdir(parents=True, exist_ok=True)
    results_path = out / "results.jsonl"
    rows = [json.loads(line) for line in results_path.read_text().splitlines() if line.strip()] if results_path.exists() else []
    check_settings(out, rows, config)
    stamp_versions(out, has_rows=bool(rows))
    done = {row_key(r) for r in rows}
    todo = [job for job in config.jobs() if job_key(job) not in done]
    with open(results_path, "a") as handle:
        for row in run_jobs(run_job, todo, workers, progress, desc="benchmark", done=len(config.jobs()) - len(todo), executor=executor):
            handle.write(json.dumps(row) + "\n")
            handle.flush()
            rows.append(row)
    wanted = {job_key(job) for job in config.jobs()}
    return [r for r in rows if row_key(r) in wanted]


def is_default_period(period: float) -> bool:
    return abs(period - REFERENCE_PERIOD) <= 1e-9


def job_key(job: Job) -> tuple:
    """What makes an episode's result reusable: the method (and, for Initial, which barrier it is),
    count, seed, control period, scene family, robot, heading and perception."""
    initial = job.initial if job.method == INITIAL else None
    return job.method, job.objects, job.seed, initial, round(job.control_period, 9), job.family, job.robot, *row_settings(job._asdict()), *library_key(Library(*job.library)._asdict())


def row_key(row: dict[str, Any]) -> tuple:
    # rows written before the barrier was recorded came from the one-step bottles4-initial, rows
    # without a period ran at the default 40 ms, without a family on the paper's bottles, and
    # without a robot with the sphere
    barrier = (row.get("barrier") or "bottles4-initial") if row["method"] == INITIAL else None
    period = round(row.get("control_period", REFERENCE_PERIOD), 9)
    return row["method"], row["objects"], row["seed"], barrier, period, row.get("family", "bottles"), row.get("robot", "sphere"), *row_settings(row), *library_key(row)


def library_key(fields: dict[str, Any]) -> tuple[tuple[str, ...], ...]:
    """The object models a row (or a job's library fields) drew, as a key: (objects_from, object_names,
    object_up), each () when not given (rows written before libraries drew the family's own objects)."""
    return tuple(tuple(fields.get(name, ())) for name in Library._fields)


def row_settings(row: dict[str, Any]) -> tuple[float | str, str | None, str]:
    """The heading, perception and friction cone a row (or a job's fields) ran under; rows written
    before they were recorded ran along +x (heading 0) on exact states, with the pyramidal cone."""
    return heading_setting(row.get("heading", 0.0)), row.get("perception"), row.get("friction_cone", "pyramidal")


class SettingsMismatch(ValueError):
    """A run folder's rows ran at another heading, perception or friction cone than this benchmark asks for."""


def _settings_text(heading: float | str, perception: str | None, cone: str) -> str:
    return f"heading {heading}, perception {perception or 'none (exact states)'}, the {cone} friction cone"


def check_settings(out: Path, rows: list[dict[str, Any]], config: BenchmarkConfig) -> None:
    """Refuse to add rows to a folder whose rows ran at another heading, perception or friction
    cone: one table would mix two kinds of task (as `stamp_versions` refuses two simulators)."""
    wanted = (config.heading, config.perception, config.friction_cone)
    found = sorted({row_settings(r) for r in rows} - {wanted}, key=str)
    if found:
        raise SettingsMismatch(
            f"{out}: its results ran at {_settings_text(*found[0])}; this run asks for {_settings_text(*wanted)}: "
            "give a new --out, or the same settings"
        )


# -- summaries ------------------------------------------------------------------------


def wilson(successes: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """95% Wilson score interval of a rate."""
    if n == 0:
        return float("nan"), float("nan")
    p = successes / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    return max(0.0, centre - half), min(1.0, centre + half)


STALL_DISTANCE = 0.1
"""A stall: the episode ended stalled farther than this from the goal, m."""


def summarise(rows: list[dict[str, Any]], methods: tuple[str, ...], counts: tuple[int, ...]) -> list[dict[str, Any]]:
    cells = []
    for method in methods:
        for n in counts:
            cell = [r for r in rows if r["method"] == method and r["objects"] == n]
            if not cell:
                continue
            k = len(cell)
            sr = sum(r["safe"] and r["reached"] for r in cell)
            safe = sum(r["safe"] for r in cell)
            stall = sum(r["stalled"] and r["final_distance"] > STALL_DISTANCE for r in cell)
            unsafe_tilts = [r["max_tilt_deg"] for r in cell if not r["safe"]]
            cells.append(
                {
                    "method": method,
                    "objects": n,
                    "episodes": k,
                    "safe_and_reach": sr / k,
                    "safe_and_reach_ci": wilson(sr, k),
                    "safe": safe / k,
                    "safe_ci": wilson(safe, k),
                    "final_distance": float(np.mean([r["final_distance"] for r in cell])),
                    "max_tilt_unsafe": float(np.mean(unsafe_tilts)) if unsafe_tilts else float("nan"),
                    "stall": stall / k,
                    "stall_ci": wilson(stall, k),
                    "path_length": float(np.mean([r["path_length"] for r in cell])),
                    "latency_ms": float(np.mean([r["step_latency_ms"] for r in cell])),
                    "robot": cell[0].get("robot", "sphere"),
                    "arm_contact_rate": sum(r.get("arm_contact_steps", 0) for r in cell) / max(sum(r["steps"] for r in cell), 1),
                    "tracking_error_median": float(np.median([r.get("tracking_error_median", 0.0) for r in cell])),
                }
            )
    return cells


def _rate(value: float, ci: tuple[float, float]) -> str:
    return f"{100 * value:.0f}% [{100 * ci[0]:.0f}–{100 * ci[1]:.0f}]"


def has_arm(cells: list[dict[str, Any]]) -> bool:
    """Whether the cells' robot is an arm (its tables add arm contacts and tracking error)."""
    return any(c.get("robot", "sphere") != "sphere" for c in cells)


def markdown_table(cells: list[dict[str, Any]]) -> str:
    arm = has_arm(cells)
    extra = " arm contacts (% of steps) | median tracking error (mm) |" if arm else ""
    lines = [
        "| method | bottles | episodes | safe & reach | safe | mean final distance (m) | mean max tilt, unsafe (°) | stall | mean path (m) | step latency (ms) |" + extra,
        "|---|---|---|---|---|---|---|---|---|---|" + ("---|---|" if arm else ""),
    ]
    for c in cells:
        tilt = "–" if math.isnan(c["max_tilt_unsafe"]) else f"{c['max_tilt_unsafe']:.1f}"
        lines.append(
            f"| {label(c['method'])} | {c['objects']} | {c['episodes']} | {_rate(c['safe_and_reach'], c['safe_and_reach_ci'])} | "
            f"{_rate(c['safe'], c['safe_ci'])} | {c['final_distance']:.3f} | {tilt} | {_rate(c['stall'], c['stall_ci'])} | "
            f"{c['path_length']:.2f} | {c['latency_ms']:.2f} |"
            + (f" {100 * c['arm_contact_rate']:.2f} | {1e3 * c['tracking_error_median']:.2f} |" if arm else "")
        )
    return "\n".join(lines)


def write_csv(cells: list[dict[str, Any]], path: Path) -> None:
    keys = ["method", "objects", "episodes", "safe_and_reach", "safe", "final_distance", "max_tilt_unsafe", "stall", "path_length", "latency_ms"]
    if has_arm(cells):
        keys += ["robot", "arm_contact_rate", "tracking_error_median"]
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(keys + ["safe_and_reach_lo", "safe_and_reach_hi", "safe_lo", "safe_hi"])
        for c in cells:
            writer.writerow([c[k] for k in keys] + [*c["safe_and_reach_ci"], *c["safe_ci"]])


# -- pictures -------------------------------------------------------------------------


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_rates(cells: list[dict[str, Any]], methods: tuple[str, ...], out: Path) -> tuple[Path, Path]:
    plt = _pyplot()
    fig3, ax = plt.subplots(figsize=(6.4, 4.2))
    fig4, (ax_safe, ax_dist) = plt.subplots(1, 2, figsize=(11, 4.2))
    for method in methods:
        mine = sorted((c for c in cells if c["method"] == method), key=lambda c: c["objects"])
        if not mine:
            continue
        x = [c["objects"] for c in mine]
        for axis, key in ((ax, "safe_and_reach"), (ax_safe, "safe")):
            y = np.array([c[key] for c in mine])
            lo = np.maximum(0.0, y - np.array([c[f"{key}_ci"][0] for c in mine]))  # rounding at 0% / 100%
            hi = np.maximum(0.0, np.array([c[f"{key}_ci"][1] for c in mine]) - y)
            axis.errorbar(x, 100 * y, yerr=100 * np.vstack([lo, hi]), marker="o", capsize=3, label=label(method))
        ax_dist.plot(x, [c["final_distance"] for c in mine], marker="o", label=label(method))
    robot = f", {cells[0]['robot']}" if has_arm(cells) else ""
    ax.set(xlabel="bottles on the table", ylabel="safe and reached (% of episodes)", title=f"Safe-and-reach rate (95% CI{robot})", ylim=(-3, 103))
    ax_safe.set(xlabel="bottles on the table", ylabel="safe (% of episodes)", title="Safe rate (95% CI)", ylim=(-3, 103))
    ax_dist.set(xlabel="bottles on the table", ylabel="mean final distance to goal (m)", title="Final distance")
    for axis in (ax, ax_safe, ax_dist):
        axis.set_xscale("log")
        axis.set_xticks(sorted({c["objects"] for c in cells}))
        axis.get_xaxis().set_major_formatter(plt.matplotlib.ticker.ScalarFormatter())
        axis.get_xaxis().set_minor_locator(plt.matplotlib.ticker.NullLocator())  # no 6x10^0 labels between counts
        axis.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax_dist.legend(fontsize=8)
    fig3.tight_layout()
    fig4.tight_layout()
    p3, p4 = out / "safe_and_reach.png", out / "safe_rate_and_distance.png"
    fig3.savefig(p3, dpi=90)
    fig4.savefig(p4, dpi=90)
    plt.close(fig3)
    plt.close(fig4)
    return p3, p4


def telling_seed(rows: list[dict[str, Any]], methods: tuple[str, str], n_objects: int, default: int) -> int:
    """The first task where the first method tipped a bottle and the second reached the goal safely
    (the paper's Fig. 1 shows such a task); `default` when there is none."""
    outcome = {(r["method"], r["seed"]): r for r in rows if r["objects"] == n_objects}
    for (method, seed), row in sorted(outcome.items(), key=lambda kv: kv[0][1]):
        other = outcome.get((methods[1], seed))
        if method == methods[0] and not row["safe"] and other and other["safe"] and other["reached"]:
            return seed
    return default


def plot_traces(
    methods: tuple[str, str],
    n_objects: int,
    seed: int,
    initial: str,
    out: Path,
    control_period: float = REFERENCE_PERIOD,
    robot: str = "sphere",
    family: str = "bottles",
    heading: float | str = 0.0,
    perception: str | None = None,
    friction_cone: str = "pyramidal",
    library: Library = Library(),
) -> Path:
    """Top-down view and tilt traces of the touched bottles for two methods on one task, at the
    benchmark's control period, scene family (its objects from `library`'s models when it names
    some), heading, perception and cone, pushed by `robot`."""
    plt = _pyplot()
    config = benchmark_scene(n_objects, control_period, family, heading, friction_cone, library)
    fig, axes = plt.subplots(2, len(methods), figsize=(4.6 * len(methods), 8.0), squeeze=False)
    for col, method in enumerate(methods):
        with warnings.catch_warnings():  # as in run_job: another period is outside on purpose
            warnings.simplefilter("ignore", EnvelopeWarning)
            controller = make_method(method, config, initial, perception, seed)
            result, record = run_episode(config, seed, controller, record_states=False, robot=robot)
        verdict = f"{'reached' if result.reached else 'not reached'}, {'safe' if result.safe else 'UNSAFE'}"
        draw_top_down(axes[0, col], record, config, f"{label(method)}: {verdict}")
        draw_tilt_traces(axes[1, col], record, config, f"{label(method)}: tilt of touched bottles")
    kind = "bottles" if family == "bottles" else f"objects ({family})"
    pusher = "" if robot == "sphere" else f", pushed by the {robot}"
    turned = "" if heading == 0.0 else f", heading {math.degrees(record.spec.heading):.0f}°"
    fig.suptitle(f"{n_objects} {kind}, task seed {seed}, control period {config.control_period * 1e3:g} ms{pusher}{turned}")
    fig.tight_layout()
    path = out / "tilt_traces.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def settings_line(config: BenchmarkConfig) -> str:
    """The paragraph that says a run's tasks were turned, its filters' states perceived, or its friction
    cone not the zoo's ("" for none of them)."""
    said = []
    if config.heading == RANDOM:
        said.append("Every task at a heading drawn from its seed, uniform over the circle.")
    elif config.heading != 0.0:
        said.append(f"Every task turned to heading {config.heading:g}°.")
    if config.perception is not None:
        said.append(f"The learned filters saw the objects through perception `{config.perception}`; the world, the baselines and the oracle stayed exact.")
    if config.friction_cone != "pyramidal":
        said.append(f"MuJoCo's {config.friction_cone} friction cone (the zoo's data: pyramidal).")
    if config.objects_from:
        names = f" ({', '.join(config.object_names)})" if config.object_names else ""
        said.append(f"Objects drawn from the models of {', '.join(config.objects_from)}{names}.")
    return " ".join(said) + "\n\n" if said else ""


def write_results(cells: list[dict], rows: list[dict], config, out: Path) -> list[Path]:
    """Tables and pictures of a benchmark run into `out`; returns the files written."""
    period = "" if is_default_period(config.control_period) else f"Control period {config.control_period * 1e3:g} ms.\n\n"
    versions = recorded_versions(out)
    made = f"\nMade with {describe_versions(versions)}.\n" if versions else ""
    (out / "results.md").write_text(period + settings_line(config) + markdown_table(cells) + "\n" + made)
    write_csv(cells, out / "results.csv")
    written = [out / "results.md", out / "results.csv", *plot_rates(cells, config.methods, out)]
    # the traces compare Do Nothing with Ours (or, failing that, any other method); none if it ran alone
    others = [m for m in config.methods if m.startswith("ours:")] or [m for m in config.methods if m != "do_nothing"]
    if others:
        pair, n = ("do_nothing", others[0]), max(config.counts)
        seed = telling_seed(rows, pair, n, config.seed)
        written.append(
            plot_traces(
                pair, n, seed, config.initial, out, config.control_period, config.robot, config.family,
                config.heading, config.perception, config.friction_cone, config.library,
            )
        )
    return written


def attach_to_card(name: str, cells: list[dict[str, Any]], notes: list[str], cards_dir: Path | None = None) -> Path:
    """Rewrite a published barrier's card and metadata with its benchmark cells (weights unchanged)."""
    keep = ("objects", "episodes", "safe_and_reach", "safe", "final_distance", "max_tilt_unsafe", "stall", "latency_ms")
    rows = [{k: c[k] for k in keep} for c in cells]
    return rewrite_record(name, cards_dir, benchmark=rows, benchmark_notes=list(notes), benchmark_versions=stack_versions())
