"""The states a user's robot really has: heading and perception, side by side, on the suite's cells.

    python benchmarks/robustness_suite.py --barrier recommended [--episodes 20] [--objects 40] [--workers 2]
        [--settings exact random noise5 noise10 dropout] [--families mixed medium shelf] [--out runs/robustness]

Each setting runs the same tasks (seeds --seed + k, the suite's 10000+, and the user scenes'
50000+) of the generalisation suite's families at --objects objects plus every raw-MJCF user
family (`evaluation.user_scenes`), Do Nothing through the barrier, and prints one table: per cell,
safe-and-reach and safe under each setting, the change from the exact run, and how many
episodes ended farther from their goal than they started (the issue's "it may stop, never
flee"). Settings:

- `exact`: heading 0, exact states (the reference);
- `random`: every task at a heading drawn from its seed (for the package's families MuJoCo's
  pyramidal friction cone makes that another world: `benchmarks/heading_physics.py`);
- `quarter`: headings of 90, 180 and 270 degrees by turn (the same physics as 0, to float order);
- `noise5`: 5 mm and 1.5 degrees of noise with one step of delay; `noise10`: 1 cm and 3 degrees;
- `dropout`: each object missing for 5 steps with probability 0.02 a step (one occlusion in
  about every 50 steps); the table adds the tips this run has that the exact run does not.

Every cell's rows stay in --out (resumable, as every benchmark folder).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dcbf_zoo.evaluation.benchmark import BenchmarkConfig, benchmark_scene
from dcbf_zoo.evaluation.suite import USER_SCENES, cell_folder, run_suite
from dcbf_zoo.sim.tasks import make_episode

SETTINGS = {
    "exact": dict(heading=0.0, perception=None),
    "random": dict(heading="random", perception=None),
    "quarter": dict(heading="quarter", perception=None),
    "noise5": dict(heading=0.0, perception="noise=0.005,tilt=1.5,delay=1"),
    "noise10": dict(heading=0.0, perception="noise=0.01,tilt=3"),
    "dropout": dict(heading=0.0, perception="dropout=0.02,dropout_steps=5"),
}
QUARTER = (90.0, 180.0, 270.0)


def rows_of(folder: Path, name: str) -> list[dict]:
    path = folder / ("rows.jsonl" if name == USER_SCENES else "results.jsonl")
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def start_distance(row: dict) -> float:
    """How far the task's start lies from its goal (user rows carry it; family rows are rebuilt from their seed)."""
    if "start_distance" in row:
        return float(row["start_distance"])
    config = benchmark_scene(row["objects"], row["control_period"], row["family"], row.get("heading", 0.0))
    return make_episode(config, int(row["seed"]))[1].distance


def key(row: dict) -> tuple:
    return (row.get("family"), row.get("objects", row.get("n_objects")), int(row["seed"]))


def run_setting(name: str, barrier: str, plan, args) -> list[dict]:
    """Rows of every cell of `plan` under setting `name`, each with its cell's name."""
    settings = SETTINGS[name]
    headings = QUARTER if settings["heading"] == "quarter" else (settings["heading"],)
    rows = []
    for heading in headings:
        base = BenchmarkConfig(
            methods=(f"ours:{barrier}",), episodes=args.episodes, seed=args.seed, heading=heading, perception=settings["perception"]
        )
        out = Path(args.out) / barrier / (name if len(headings) == 1 else f"{name}-{heading:g}")
        run_suite(plan, base, out, workers=args.workers, progress=False, log=lambda _: None)
        for cell, counts in plan:
            for row in rows_of(cell_folder(out, cell, counts), cell):
                rows.append({**row, "cell": f"user:{row['family']}" if cell == USER_SCENES else f"{cell}-{row['objects']}"})
    return rows


def summary(rows: list[dict]) -> dict[str, dict]:
    cells: dict[str, dict] = {}
    for row in rows:
        c = cells.setdefault(row["cell"], {"n": 0, "sr": 0, "safe": 0, "farther": 0, "unsafe": set()})
        safe = bool(row["safe"])
        c["n"] += 1
        c["safe"] += safe
        c["sr"] += bool(row.get("safe_and_reach", safe and row["reached"]))
        c["farther"] += row["final_distance"] > start_distance(row) + 1e-9
        if not safe:
            c["unsafe"].add(key(row))
    return cells


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--barrier", default="recommended")
    parser.add_argument("--episodes", type=int, default=20)
    parser.add_argument("--objects", type=int, default=40)
    parser.add_argument("--seed", type=int, default=10_000)
    parser.add_argument("--families", nargs="*", default=["mixed", "medium", "shelf"])
    parser.add_argument("--no-user-scenes", action="store_true")
    parser.add_argument("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--out", default="runs/robustness")
    args = parser.parse_args()
    from dcbf_zoo.zoo import load_barrier

    barrier = load_barrier(args.barrier).record.name  # the real card's name, also behind an alias
    plan = tuple((family, (args.objects,)) for family in args.families) + (() if args.no_user_scenes else ((USER_SCENES, ()),))
    results = {name: summary(run_setting(name, barrier, plan, args)) for name in args.settings}
    reference = results.get("exact")
    print(f"{barrier}: {args.episodes} tasks per cell (seeds {args.seed}+; user scenes {args.seed + 40_000}+), Do Nothing through the filter\n")
    head = " | ".join(f"{name}: S&R / safe{' (Δ S&R)' if reference and name != 'exact' else ''}" for name in args.settings)
    print(f"| cell | {head} | ended farther than it started |")
    print("|---" * (len(args.settings) + 2) + "|")
    totals = {name: {"n": 0, "sr": 0, "safe": 0, "farther": 0} for name in args.settings}
    for cell in results[args.settings[0]]:
        parts, farther = [], []
        for name in args.settings:
            c = results[name][cell]
            for k in totals[name]:
                totals[name][k] += c[k]
            text = f"{c['sr']}/{c['n']} / {c['safe']}/{c['n']}"
            if reference and name != "exact":
                text += f" ({100 * (c['sr'] / c['n'] - reference[cell]['sr'] / reference[cell]['n']):+.0f})"
            if name == "dropout" and reference:
                text += f", new tips {len(c['unsafe'] - reference[cell]['unsafe'])}"
            parts.append(text)
            farther.append(f"{name} {c['farther']}")
        print(f"| {cell} | {' | '.join(parts)} | {', '.join(farther)} |")
    line = []
    for name in args.settings:
        t = totals[name]
        line.append(f"{100 * t['sr'] / t['n']:.1f}% / {100 * t['safe'] / t['n']:.1f}%")
    farther = ", ".join(f"{n} {totals[n]['farther']}" for n in args.settings)
    print(f"| all | {' | '.join(line)} | {farther} |")


if __name__ == "__main__":
    main()
