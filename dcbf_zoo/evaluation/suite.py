"""Benchmark suites: several scene families and object counts, one benchmark each, one summary.

`dcbf benchmark --suite generalisation` runs the held-out families (`SUITES`): sizes inside the
envelope but not the exact ones trained on (`medium`), a mix of sizes (`mixed`), rows with small
gaps (`shelf`), 80 and 160 objects at 40 per square metre, and household objects: `household`
(sparse) and `household-dense` (rows 2 mm apart), LIBERO's validation packs 2 and 3 (the
`household` extra; where it is not installed their cells are skipped, and the log says so), always
at headings drawn per task, and a long `counter` (3 m x 2 m, 2.5 m paths) at 160 and 400 objects, at
headings drawn per task too. Each (family, counts) cell is an ordinary benchmark in its own folder
(resumable, with its tables and pictures); the suite adds `suite.md`, `suite.csv` and `suite.png`
over all of them. The base config's heading, perception and friction cone hold for every other
cell: `--heading random` runs every cell's tasks at headings drawn per task, so a suite at heading
0 and one at random headings (two --out folders) compare cell by cell.

Cells run outside the package (the raw-MJCF worlds of `benchmarks/`, e.g. `python
benchmarks/rates.py household --cell OUT/household-mjcf`) join the summary when their folder
inside the suite's holds a `cells.jsonl` in the suite's schema (`OUTSIDE_CELLS`).
"""

from __future__ import annotations

import csv
import json
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable

from dcbf_zoo._version import describe as describe_versions
from dcbf_zoo._version import stack_versions
from dcbf_zoo.evaluation.benchmark import BenchmarkConfig, _pyplot, label, run_benchmark, settings_line, summarise, write_results
from dcbf_zoo.evaluation.closed_loop import scene_for
from dcbf_zoo.jobs import Executor
from dcbf_zoo.sim.config import SceneConfigError
from dcbf_zoo.sim.families import family as scene_family
from dcbf_zoo.zoo.load import list_barriers

PERCEIVED = "mixed-perceived"
"""The perception cell: the `mixed` family with the learned filters seeing its objects through
`PERCEIVED_SPEC` (a suite run with its own `--perception` applies that one here too)."""
PERCEIVED_SPEC = "noise=0.005,tilt=1.5,delay=1"
"""5 mm and 1.5 degrees of noise on every object state, one step late (issue 24's first target)."""
SUITES: dict[str, tuple[tuple[str, tuple[int, ...]], ...]] = {
    "generalisation": (
        ("medium", (10, 40)), ("mixed", (10, 40)), ("shelf", (10, 40)), ("mixed", (80, 160)), (PERCEIVED, (40,)),
        ("household", (10, 25)), ("household-dense", (25, 30)), ("counter", (160, 400)),
    ),
}
HOUSEHOLD_CELLS = ("household", "household-dense")
"""Cells of library objects: each object stands at its own random yaw, and the task is run at a
heading drawn per task whatever the suite's (`household_cell`)."""
OUTSIDE_CELLS = "cells.jsonl"
"""The file, in a folder of a suite's own, by which a cell run outside the package joins its summary."""
SUITE_METHODS = (
    "do_nothing",
    "ours:bottles4-hold10-refined-s0.01",
    "ours:mixed-initial",
    "ours:mixed-refined",
    "ours:mixed-canonical-initial",
    "ours:mixed-canonical-refined",
    "oracle",
)
"""What a suite compares, of those published: straight, the paper-scene barrier, the mixed ones, the oracle."""
ORACLE_MAX_OBJECTS = 40
"""The physics oracle rolls every candidate out: beyond this many objects it is left out."""


def name_of(method: str) -> str:
    """A suite names each barrier in full: several are compared, not one family's sigmas."""
    return method.split(":", 1)[1] if method.startswith("ours:") else label(method)


def suite_methods(cards_dir: Path | None = None) -> tuple[str, ...]:
    published = {r.name for r in list_barriers(cards_dir)}
    return tuple(m for m in SUITE_METHODS if not m.startswith("ours:") or m.split(":", 1)[1] in published)


def cell_folder(out: Path, family: str, counts: tuple[int, ...]) -> Path:
    return Path(out) / (f"{family}-{'-'.join(str(n) for n in counts)}" if counts else family)


def family_cell(family: str, counts: tuple[int, ...], base: BenchmarkConfig, folder: Path, **run: Any) -> list[dict[str, Any]]:
    """One cell on a scene family of the package (`dcbf_zoo.sim.families`): an ordinary benchmark
    in `folder` with `base`'s methods (the oracle only up to ORACLE_MAX_OBJECTS), episodes, seeds,
    heading and perception; its summary cells, each with its family and density. `run`: the
    workers, progress and executor of `run_benchmark`."""
    methods = tuple(m for m in base.methods if m != "oracle" or max(counts) <= ORACLE_MAX_OBJECTS)
    config = replace(base, family=family, counts=counts, methods=methods)
    rows = run_benchmark(config, folder, **run)
    summary = summarise(rows, methods, counts)
    write_results(summary, rows, config, folder)
    cells = []
    for cell in summary:
        area = scene_for(cell["objects"], base.control_period, family).area
        cells.append({"family": family, "density": cell["objects"] / (area[0] * area[1]), **cell})
    return cells


CellRunner = Callable[..., list[dict[str, Any]]]
"""How a suite runs one cell: (name, counts, base, folder, **run) -> summary cells, each with
`family` (the cell's name), `density` and the keys of `summarise`'s cells."""
def perceived_cell(name: str, counts: tuple[int, ...], base: BenchmarkConfig, folder: Path, **run: Any) -> list[dict[str, Any]]:
    """The `mixed` family's cell with the filters seeing through perception (`PERCEIVED_SPEC`, or the base's own)."""
    cells = family_cell("mixed", counts, replace(base, perception=base.perception or PERCEIVED_SPEC), folder, **run)
    return [{**cell, "family": name} for cell in cells]


def household_cell(name: str, counts: tuple[int, ...], base: BenchmarkConfig, folder: Path, **run: Any) -> list[dict[str, Any]]:
    """A household family's cell at headings drawn per task ("random"), whatever the base's heading."""
    return family_cell(name, counts, replace(base, heading="random"), folder, **run)


def unavailable(name: str) -> str | None:
    """Why the cell `name` cannot run here (its library is not installed), or None."""
    if name not in HOUSEHOLD_CELLS:
        return None
    try:
        scene_family(name, n_objects=1).library_objects()
    except SceneConfigError as error:
        return f"{error} (pip install 'dcbf_zoo[household]')"
    return None


CELL_RUNNERS: dict[str, CellRunner] = {PERCEIVED: perceived_cell, **{name: household_cell for name in HOUSEHOLD_CELLS}, "counter": household_cell}
"""Cells that are not a scene family of the package, by the name a plan gives them (any other
name is a family, run by `family_cell`)."""


def run_suite(
    suite: str | tuple[tuple[str, tuple[int, ...]], ...],
    base: BenchmarkConfig,
    out: Path,
    workers: int = 2,
    progress: bool = True,
    executor: Executor | None = None,
    log=print,
) -> list[dict[str, Any]]:
    """Every cell of a suite (a name in `SUITES`, or its (family, counts) cells) with `base`'s
    methods, episodes, seeds, heading and perception; the summary cells (one per cell, count and
    method), each with its family and density."""
    if isinstance(suite, str) and suite not in SUITES:
        raise ValueError(f"suite {suite!r}: expected one of {', '.join(SUITES)}")
    name, plan = (suite, SUITES[suite]) if isinstance(suite, str) else ("of your own", suite)
    cells = []
    for cell, counts in plan:
        if why := unavailable(cell):
            log(f"suite {name}: {cell} skipped: {why}")
            continue
        folder = cell_folder(out, cell, counts)
        log(f"suite {name}: {cell} at {', '.join(map(str, counts))} objects -> {folder}")
        run_cell = CELL_RUNNERS.get(cell, family_cell)
        cells += run_cell(cell, counts, base, folder, workers=workers, progress=progress, executor=executor)
    return cells


def outside_cells(out: Path, cells: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The cells of `out/*/cells.jsonl` (written by `benchmarks/` scripts in the suite's schema) whose
    family is not among `cells`, in folder order."""
    have = {c["family"] for c in cells}
    found = []
    for path in sorted(Path(out).glob(f"*/{OUTSIDE_CELLS}")):
        for line in path.read_text().splitlines():
            cell = json.loads(line) if line.strip() else None
            if cell is not None and cell["family"] not in have:
                found.append(cell)
    return found


def suite_table(cells: list[dict[str, Any]]) -> str:
    lines = [
        "| family | objects | per m² | method | episodes | safe & reach | safe | stall | mean final distance (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in cells:
        rate = lambda key: f"{100 * c[key]:.0f}% [{100 * c[key + '_ci'][0]:.0f}–{100 * c[key + '_ci'][1]:.0f}]"  # noqa: E731
        lines.append(
            f"| {c['family']} | {c['objects']} | {c['density']:.0f} | {name_of(c['method'])} | {c['episodes']} | "
            f"{rate('safe_and_reach')} | {rate('safe')} | {rate('stall')} | {c['final_distance']:.3f} |"
        )
    return "\n".join(lines)


def write_suite(cells: list[dict[str, Any]], out: Path, base: BenchmarkConfig | None = None) -> list[Path]:
    """suite.md, suite.csv and suite.png (safe-and-reach of each method in each family cell);
    suite.md opens by saying the heading and perception of `base` where they are not the defaults.
    Cells run outside the package into a folder of `out` (`OUTSIDE_CELLS`) are added after them."""
    out = Path(out)
    cells = cells + outside_cells(out, cells)
    versions = stack_versions()  # one process ran every cell (each cell's folder records them too)
    (out / "versions.json").write_text(json.dumps(versions, indent=1) + "\n")
    said = settings_line(base) if base is not None else ""
    (out / "suite.md").write_text(said + suite_table(cells) + f"\n\nMade with {describe_versions(versions)}.\n")
    keys = ["family", "objects", "density", "method", "episodes", "safe_and_reach", "safe", "stall", "final_distance"]
    with open(out / "suite.csv", "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(keys + ["safe_and_reach_lo", "safe_and_reach_hi", "safe_lo", "safe_hi"])
        for c in cells:
            writer.writerow([c[k] for k in keys] + [*c["safe_and_reach_ci"], *c["safe_ci"]])
    return [out / "suite.md", out / "suite.csv", plot_suite(cells, out / "suite.png")]


def plot_suite(cells: list[dict[str, Any]], path: Path) -> Path:
    plt = _pyplot()
    groups = list(dict.fromkeys((c["family"], c["objects"]) for c in cells))
    methods = list(dict.fromkeys(c["method"] for c in cells))
    width = 0.8 / max(len(methods), 1)
    fig, ax = plt.subplots(figsize=(1.4 * len(groups) + 2, 4.2))
    for k, method in enumerate(methods):
        xs, ys, errors = [], [], [[], []]
        for g, (family, n) in enumerate(groups):
            cell = next((c for c in cells if c["family"] == family and c["objects"] == n and c["method"] == method), None)
            if cell is None:
                continue
            xs.append(g + (k - (len(methods) - 1) / 2) * width)
            ys.append(100 * cell["safe_and_reach"])
            errors[0].append(max(0.0, ys[-1] - 100 * cell["safe_and_reach_ci"][0]))
            errors[1].append(max(0.0, 100 * cell["safe_and_reach_ci"][1] - ys[-1]))
        ax.bar(xs, ys, width, yerr=errors, capsize=2, label=name_of(method))
    ax.set_xticks(range(len(groups)), [f"{family}\n{n}" for family, n in groups])
    ax.set(ylabel="safe and reached (% of episodes, 95% CI)", ylim=(0, 122), yticks=range(0, 101, 20), title="Generalisation suite")
    ax.legend(fontsize=7, ncol=len(methods), loc="upper center")  # above the 100% line, clear of the bars
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
