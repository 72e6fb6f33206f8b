"""How often a controller tips something, reaches its goal or freezes: closed-loop rates over seeded tasks.

    python benchmarks/rates.py COMMAND [options]      # -h lists the commands; COMMAND -h tells what each measures

Every command runs whole episodes (Do Nothing behind the filter, or a baseline) on seeded tasks
and counts outcomes; the benchmark's tasks are seeds 10000+, the validation tasks 20000+, the
user scenes 50000+.
"""

from __future__ import annotations

import json
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import warnings
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from dcbf_zoo._version import describe, differences, stack_versions
from dcbf_zoo.control import DoNothing, make_controller
from dcbf_zoo.control.baselines import CONTROLLERS
from dcbf_zoo.evaluation import benchmark as bench
from dcbf_zoo.evaluation.benchmark import BenchmarkConfig, benchmark_scene, recorded_versions, wilson
from dcbf_zoo.evaluation.calibrate import CALIBRATION_SEED, CalibrationConfig, sweep
from dcbf_zoo.evaluation.closed_loop import filtered_nominal, make_perception, published_barrier, scene_filter, scene_for
from dcbf_zoo.evaluation.reproduce import check_rates
from dcbf_zoo.evaluation.suite import cell_folder, run_suite, suite_table
from dcbf_zoo.jobs import run_jobs
from dcbf_zoo.rollout.episode import run_episode
from dcbf_zoo.runtime.filter import SafetyFilter
from dcbf_zoo.runtime.perception import Perception
from dcbf_zoo.sim import SceneConfig
from dcbf_zoo.sim.panda import world as panda_world
from dcbf_zoo.sim.robots import make_world
from dcbf_zoo.sim.scene import SceneSpec
from dcbf_zoo.sim.tasks import make_episode

sys.path.insert(0, str(Path(__file__).resolve().parent))  # run as a script from the repository root
from harness import Suite, arg, one_torch_thread, take_turns  # noqa: E402
from user_loop import HEADINGS, USER_CELL, run_user_scenes, user_cell  # noqa: E402
from user_world import FAMILIES  # noqa: E402

suite = Suite(__doc__)
BARRIER = "bottles4-hold10-refined-s0.01"
"""The barrier the periods, lead and Panda commands put behind Do Nothing."""


# -- baselines ---------------------------------------------------------------------------------------


@suite.command(
    "baselines",
    arg("--seeds", type=int, default=20),
    arg("--objects", type=int, nargs="+", default=[4, 10, 20, 40]),
    arg("--controllers", nargs="+", default=list(CONTROLLERS), choices=CONTROLLERS),
)
def baseline_rates(args) -> None:
    """How often each baseline tips a bottle, reaches, or freezes, per bottle count.

    python benchmarks/rates.py baselines [--seeds 20] [--objects 4 10 20 40] [--controllers do_nothing ...]
"""
    print("| controller | bottles | unsafe rate | reach rate | safe & reach | mean final dist (m) | mean max tilt of unsafe (deg) | stall rate | s/episode |")
    print("|---|---|---|---|---|---|---|---|---|")
    for name in args.controllers:
        for n in args.objects:
            cfg = SceneConfig(n_objects=n)
            started = time.perf_counter()
            results = [run_episode(cfg, s, make_controller(name, cfg), record_states=False)[0] for s in range(args.seeds)]
            per_episode = (time.perf_counter() - started) / args.seeds
            unsafe = [r for r in results if not r.safe]
            tilt = f"{np.mean([r.max_tilt_deg.max() for r in unsafe]):.1f}" if unsafe else "-"
            print(
                f"| {name} | {n} | {len(unsafe) / len(results):.2f} | {np.mean([r.reached for r in results]):.2f} | "
                f"{np.mean([r.reached and r.safe for r in results]):.2f} | {np.mean([r.final_distance for r in results]):.3f} | "
                f"{tilt} | {np.mean([r.stalled for r in results]):.2f} | {per_episode:.2f} |",
                flush=True,
            )


# -- fingerprint -------------------------------------------------------------------------------------

TIMINGS = {"step_latency_ms", "wall_s"}


def dcbf(*args: str) -> str:
    done = subprocess.run([sys.executable, "-m", "dcbf_zoo.cli", *args], capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"dcbf {' '.join(args)} failed:\n{done.stderr[-3000:]}")
    return done.stdout


def row_key(row: dict) -> tuple:
    return row["method"], row["objects"], row["seed"], row.get("barrier")


def fingerprint_rows(out: Path, episodes: int = 4, objects: tuple[int, ...] = (4, 10, 20, 40), oracle_episodes: int = 1) -> dict:
    counts = [str(n) for n in objects]
    dcbf("benchmark", "--episodes", str(episodes), "--objects", *counts, "--oracle-episodes", str(oracle_episodes),
         "--out", str(out), "--quiet", "--workers", "2")
    committed = {row_key(r): r for r in map(json.loads, open("docs/rates/paper/results.jsonl"))}
    rows = [json.loads(line) for line in open(out / "results.jsonl")]
    # every field the committed row has, but timings (rows may gain fields older ones lack)
    differ = [row_key(r) for r in rows if any(r.get(k) != v for k, v in committed[row_key(r)].items() if k not in TIMINGS)]
    return {"benchmark_rows": len(rows), "benchmark_rows_differing_from_committed": differ}


def calibration_rows(out: Path, episodes: int = 3, counts: tuple[int, ...] = (4, 10)) -> dict:
    shutil.copytree("cards/bottles4-hold10-initial", out / "bottles4-hold10-initial")
    config = CalibrationConfig(margins=(0.0, 0.1), counts=counts, episodes=episodes)
    return {"calibrate_rows": sweep("bottles4-hold10-initial", config, cards_dir=out, workers=2, progress=False)}


def dataset_parts(ds: Path, episodes: int = 6, samples: int = 6) -> dict:
    dcbf("collect", "--out", str(ds), "--objects", "4", "--episodes", str(episodes), "--workers", "2", "--seed", "5", "--quiet")
    dcbf("relabel", "--dataset", str(ds), "--hold", "10", "--workers", "2", "--quiet")
    dcbf("refine", "--dataset", str(ds), "--barrier", "bottles4-hold10-initial", "--samples", str(samples), "--branches", "2",
         "--hold", "10", "--workers", "2", "--quiet")
    manifest = json.loads((ds / "manifest.json").read_text())
    return {"parts": [(p["id"], p["kind"], p["counts"]) for p in manifest["parts"]]}


@suite.command(
    "fingerprint",
    arg("out", type=Path),
    arg("--episodes", type=int, default=4, help="benchmark episodes per cell"),
    arg("--objects", type=int, nargs="+", default=[4, 10, 20, 40], help="benchmark bottle counts"),
    arg("--oracle-episodes", type=int, default=1),
    arg("--small", action="store_true", help="one calibration task per margin at 4 bottles, 2 states refined"),
)
def behaviour_fingerprint(args) -> None:
    """A behaviour fingerprint of every rollout path, to show a restructuring changed nothing.

    python benchmarks/rates.py fingerprint OUT
    python benchmarks/rates.py fingerprint OUT --episodes 1 --objects 4 --oracle-episodes 0 --small   # a smoke run

Run from the repository root. Three pieces: a small benchmark (4 episodes per cell, every
default method, the oracle on 1) whose rows are compared with the committed
docs/rates/paper/results.jsonl on every field but timings; a small calibration sweep; and
collect -> relabel -> refine into OUT/ds. Writes OUT/fingerprint.json. Run it on two
checkouts, compare the fingerprints, and the datasets with
`python tools/compare_datasets.py A/ds B/ds`.
"""
    out = args.out
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    calibration = {"episodes": 1, "counts": (4,)} if args.small else {}
    collection = {"samples": 2} if args.small else {}
    fingerprint = {
        **fingerprint_rows(out / "bench", args.episodes, tuple(args.objects), args.oracle_episodes),
        **calibration_rows(out / "cards", **calibration),
        **dataset_parts(out / "ds", **collection),
    }
    text = json.dumps(fingerprint, indent=1, default=str)
    (out / "fingerprint.json").write_text(text)
    print(text)


# -- committed ---------------------------------------------------------------------------------------


@suite.command(
    "committed",
    arg("--results", type=Path, default=Path("docs/rates/paper"), help="the committed benchmark folder"),
    arg("--objects", type=int, nargs="+", default=[4, 10, 20, 40]),
    arg("--episodes", type=int, default=30, help="tasks rerun per cell (the first of the committed ones)"),
    arg("--methods", nargs="+", default=None, help="default: every committed method but the oracle"),
    arg("--workers", type=int, default=2),
)
def committed_rates(args) -> int:
    """Do the committed benchmark rates hold on the MuJoCo, torch and NumPy installed here?

    python benchmarks/rates.py committed                      # every committed method but the oracle, 4-40 bottles, 30 tasks
    python benchmarks/rates.py committed --objects 4 --episodes 10 --methods do_nothing   # a quick look

Run from the repository root. Reruns the first --episodes tasks of docs/rates/paper's cells (or
--results) on this stack and prints, for every cell, the committed safe-and-reach and safe rates
beside the rerun's 99% Wilson interval, then the versions on both sides. Exits 1 when a rate moved
outside its interval, naming it. On the pinned stack (`make setup`) the rerun's rows are the
committed ones; on another it is the statistical check the exact tests skip in favour of.
"""
    started = time.perf_counter()
    with tempfile.TemporaryDirectory() as out:
        checks = check_rates(args.results, Path(out), tuple(args.objects), args.episodes, tuple(args.methods or ()) or None, args.workers)
    print("| method | objects | metric | committed | rerun | rerun 99% interval | |")
    print("|---|---|---|---|---|---|---|")
    for c in checks:
        print(f"| {c.method} | {c.objects} | {c.metric} | {c.committed:.0%} ({c.committed_tasks}) | {c.rerun:.0%} ({c.tasks}) | "
              f"{c.interval[0]:.0%}-{c.interval[1]:.0%} | {'inside' if c.inside else 'MOVED'} |")
    recorded = recorded_versions(args.results)
    print(f"\ncommitted with: {describe(recorded) if recorded else 'no versions recorded'}")
    print(f"rerun with:     {describe(stack_versions())}" + (f" ({'; '.join(moved)})" if (moved := differences(recorded)) else " (the same)"))
    moved_cells = [c for c in checks if not c.inside]
    print(f"{len(checks) - len(moved_cells)}/{len(checks)} committed rates inside the rerun's interval "
          f"({time.perf_counter() - started:.0f} s)")
    for c in moved_cells:
        print(f"moved: {c.describe()}")
    return 1 if moved_cells else 0


# -- periods -----------------------------------------------------------------------------------------


def period_episode(job: tuple[str, float, int, int]) -> tuple[str, float, bool, bool]:
    from dcbf_zoo.runtime.envelope import EnvelopeWarning

    mode, period, n, seed = job
    config = scene_for(n, period)
    told = period if mode == "adapted" else 0.04
    controller = filtered_nominal(SafetyFilter(published_barrier(BARRIER), control_period=told), config)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvelopeWarning)
        result, _ = run_episode(config, seed, controller, record_states=False)
    return mode, period, bool(result.safe), bool(result.reached)


@suite.command(
    "periods",
    arg("--periods", type=float, nargs="+", default=[0.01, 0.02, 0.04, 0.06]),
    arg("--episodes", type=int, default=50),
    arg("--objects", type=int, default=40),
    arg("--modes", nargs="+", default=["adapted", "unadapted"]),
    arg("--workers", type=int, default=2),
)
def control_periods(args) -> None:
    """Do Nothing behind the filter at several control periods, with and without the period adaptation.

    python benchmarks/rates.py periods [--periods 0.01 0.02 0.04 0.06] [--episodes 50] [--objects 40]

The same seeded tasks (benchmark seeds 10000+) at each period. "adapted" is the filter told the
scene's period (what `dcbf benchmark --control-period P` runs); "unadapted" is the filter told
40 ms whatever the scene's, so that its history is the last T states and each move is judged as
it is: the filter as it was before it knew its period. Safe-and-reach and safe rates with 95%
Wilson intervals; the episode budget is the same for both (`default_max_steps`).
"""
    jobs = [(m, p, args.objects, 10_000 + k) for p in args.periods for k in range(args.episodes) for m in args.modes]
    tally: dict[tuple[str, float], list[int]] = {}
    for mode, period, safe, reached in run_jobs(period_episode, jobs, args.workers, desc="control periods"):
        cell = tally.setdefault((mode, period), [0, 0, 0])
        cell[0] += safe and reached
        cell[1] += safe
        cell[2] += 1
    print(f"\nDo Nothing behind {BARRIER}, {args.objects} bottles, {args.episodes} seeded tasks per period\n")
    print("| control period | filter | safe & reach | safe |")
    print("|---|---|---|---|")
    for period in args.periods:
        for mode in args.modes:
            sr, safe, n = tally[(mode, period)]
            lo, hi = wilson(sr, n)
            slo, shi = wilson(safe, n)
            print(f"| {period * 1e3:g} ms | {mode} | {100 * sr / n:.0f}% [{100 * lo:.0f}–{100 * hi:.0f}] | {100 * safe / n:.0f}% [{100 * slo:.0f}–{100 * shi:.0f}] |")


# -- panda-lead --------------------------------------------------------------------------------------


def lead_episode(job: tuple[str, float, int, int, float]) -> tuple[str, float, int, bool]:
    robot, lead, n, seed, contact_feedforward = job
    torch.set_num_threads(1)
    panda_world.CONTACT_FEEDFORWARD = contact_feedforward  # read when a world is made, in this worker
    config = scene_for(n)
    controller = filtered_nominal(scene_filter(published_barrier(BARRIER), config, lead=lead), config)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the envelope's notes on a robot it did not see are the point here
        result, _ = run_episode(config, seed, controller, record_states=False, robot=robot)
    return robot, lead, n, bool(result.safe and result.reached)


@suite.command(
    "panda-lead",
    arg("--leads", type=float, nargs="+", default=[0.0, 0.25, 0.5, 0.75]),
    arg("--objects", type=int, nargs="+", default=[4, 10, 20, 40]),
    arg("--episodes", type=int, default=20),
    arg("--contact-feedforward", type=float, default=panda_world.CONTACT_FEEDFORWARD),
    arg("--workers", type=int, default=2),
)
def panda_lead(args) -> None:
    """The filter's lead for the Panda on validation tasks: safe-and-reach per lead, the sphere beside.

    python benchmarks/rates.py panda-lead [--leads 0 0.25 0.5 0.75] [--objects 4 10 20 40] [--episodes 20]
                                          [--contact-feedforward 0.5] [--workers 2]

Do Nothing behind the recommended barrier, pushed by the Panda with each candidate `lead`
(FilterConfig.lead: the filter judges u as the move (1 + lead) u) and by the sphere with the
paper's f (lead 0), on the validation tasks 20000+ (`dcbf calibrate`'s; the benchmark's start at
10000, so nothing here sees them). The best lead is the one with the most safe-and-reach episodes
over every count; ties go to the smallest. `--contact-feedforward` sets the share of the contact
torques the Panda's servos compensate (`dcbf_zoo.sim.panda.world.CONTACT_FEEDFORWARD`, 0.5 as
shipped; 1 makes the arm stiff against what it pushes).
"""
    settings = [("sphere", 0.0)] + [("panda", lead) for lead in args.leads]
    jobs = [
        (robot, lead, n, CALIBRATION_SEED + k, args.contact_feedforward) for n in args.objects for k in range(args.episodes) for robot, lead in settings
    ]
    tally: dict[tuple[str, float, int], int] = {}
    for robot, lead, n, ok in run_jobs(lead_episode, jobs, args.workers, desc="panda lead"):
        tally[(robot, lead, n)] = tally.get((robot, lead, n), 0) + ok
    print(
        f"\nDo Nothing behind {BARRIER}: safe-and-reach of {args.episodes} validation tasks (seeds {CALIBRATION_SEED}+) per count; "
        f"the Panda's servos compensate {args.contact_feedforward:g} of the contact torques\n"
    )
    print("| robot | lead | " + " | ".join(f"@{n}" for n in args.objects) + " | total | Panda / sphere |")
    print("|---|---|" + "---|" * len(args.objects) + "---|---|")
    sphere = sum(tally[("sphere", 0.0, n)] for n in args.objects)
    best = None
    for robot, lead in settings:
        counts = [tally[(robot, lead, n)] for n in args.objects]
        total = sum(counts)
        ratio = f"{total / sphere:.2f}" if robot == "panda" and sphere else "–"
        print(f"| {robot} | {lead:g} | " + " | ".join(map(str, counts)) + f" | {total} | {ratio} |")
        if robot == "panda" and (best is None or total > best[1]):
            best = (lead, total)
    print(f"\nbest lead for the Panda: {best[0]:g} ({best[1]} of {args.episodes * len(args.objects)} safe and reached; sphere {sphere})")


# -- panda-vs-sphere ---------------------------------------------------------------------------------

METHODS = ("do_nothing", f"ours:{BARRIER}", bench.ORACLE)
ROBOTS = ("sphere", "panda")


def benchmark_rows(args, out: Path) -> dict[str, list[dict]]:
    cells = {}
    for robot in ROBOTS:
        config = bench.BenchmarkConfig(
            methods=METHODS, counts=tuple(args.objects), episodes=args.episodes, oracle_episodes=args.oracle_episodes, robot=robot
        )
        folder = out / robot
        rows = bench.run_benchmark(config, folder, workers=args.workers, progress=not args.quiet)
        cells[robot] = bench.summarise(rows, METHODS, config.counts)
        (folder / "results.md").write_text(bench.markdown_table(cells[robot]) + "\n")
        bench.write_csv(cells[robot], folder / "results.csv")
        bench.plot_rates(cells[robot], METHODS, folder)
        pair, n = ("do_nothing", METHODS[1]), max(config.counts)
        bench.plot_traces(pair, n, bench.telling_seed(rows, pair, n, config.seed), config.initial, folder, robot=robot)
    return cells


def side_by_side_table(cells: dict[str, list[dict]]) -> str:
    lines = [
        "| method | bottles | episodes | sphere safe & reach | Panda safe & reach | Panda − sphere (points) | Panda arm contacts (% of steps) | Panda median tracking error (mm) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    sphere = {(c["method"], c["objects"]): c for c in cells["sphere"]}
    for c in cells["panda"]:
        s = sphere.get((c["method"], c["objects"]))
        if s is None:
            continue
        lines.append(
            f"| {bench.label(c['method'])} | {c['objects']} | {c['episodes']} | {100 * s['safe_and_reach']:.0f}% | {100 * c['safe_and_reach']:.0f}% | "
            f"{100 * (c['safe_and_reach'] - s['safe_and_reach']):+.0f} | {100 * c['arm_contact_rate']:.2f} | {1e3 * c['tracking_error_median']:.2f} |"
        )
    return "\n".join(lines)


def model_errors(counts: list[int], episodes: int) -> list[tuple[int, float, float, float]]:
    """(count, median, 95th percentile, max) of |r_{t+1} - (r_t + u_t)| in m, the Panda behind the barrier."""
    found = []
    for n in counts:
        config = scene_for(n)
        gaps = []
        for k in range(episodes):
            controller = filtered_nominal(scene_filter(published_barrier(BARRIER), config), config)
            _, record = run_episode(config, 10_000 + k, controller, record_states=False, robot="panda")
            gaps.append(np.linalg.norm(record.robot[1:] - (record.robot[:-1] + record.actions), axis=1))
        gap = np.concatenate(gaps)
        found.append((n, float(np.median(gap)), float(np.percentile(gap, 95)), float(gap.max())))
    return found


def steps_per_second(n: int, steps: int, repeats: int, seeds: int = 3) -> dict[str, float]:
    """Do Nothing's control steps per second with each robot, the robots taking turns (median of `repeats`)."""
    config = scene_for(n)

    def rate(robot: str) -> float:
        done, elapsed = 0, 0.0
        for seed in range(10_000, 10_000 + seeds):
            spec, task = make_episode(config, seed)
            world = make_world(robot, spec, config)
            world.reset(task.start)
            nominal = DoNothing(config.max_step)
            started = time.perf_counter()
            for _ in range(steps):
                world.step(nominal.act({"robot": world.robot_xy, "goal": task.goal, "objects": None}))
            elapsed += time.perf_counter() - started
            done += steps
        return done / elapsed

    rates = take_turns({robot: (lambda robot=robot: rate(robot)) for robot in ROBOTS}, repeats)
    return {robot: statistics.median(v) for robot, v in rates.items()}


def contact_give(robot: str) -> tuple[float, float]:
    """Penetration of the pusher into a sliding bottle and its tip's lag behind the command (m),
    averaged over the last 10 of 25 full steps."""
    config = SceneConfig(n_objects=1)
    world = make_world(robot, SceneSpec.uniform(np.array([[0.0, 0.0]]), config, friction=0.3), config)
    world.reset(np.array([-0.1, 0.0]))
    reach = config.bottle_radius + config.ee_radius
    sink, lag = [], []
    for k in range(25):
        world.step(np.array([config.max_step, 0.0]))
        bottle = world.object_states()[0]
        if k >= 15:
            sink.append(reach - float(np.hypot(*(bottle[:2] - world.robot_xy))))
            lag.append(world.last_tracking_error)
    return float(np.mean(sink)), float(np.mean(lag))


@suite.command(
    "panda-vs-sphere",
    arg("--out", default="runs/panda_vs_sphere"),
    arg("--episodes", type=int, default=30),
    arg("--oracle-episodes", type=int, default=10),
    arg("--objects", type=int, nargs="+", default=[4, 10, 20, 40]),
    arg("--workers", type=int, default=2),
    arg("--model-episodes", type=int, default=5, help="tasks per count for the model-error figures"),
    arg("--repeats", type=int, default=5),
    arg("--steps", type=int, default=60, help="control steps per timed run"),
    arg("--quiet", action="store_true"),
)
def panda_vs_sphere(args) -> None:
    """The Panda against the sphere pusher on the same tasks: the issue-13 targets, side by side.

    python benchmarks/rates.py panda-vs-sphere [--out runs/panda_vs_sphere] [--episodes 30] [--oracle-episodes 10]
                                               [--objects 4 10 20 40] [--workers 2]

1. Benchmark rows (`dcbf benchmark --robot sphere|panda` on the benchmark's tasks, seeds 10000+):
   Do Nothing, the recommended barrier and the physics oracle at each bottle count, each robot's
   results, tables and pictures in <out>/<robot>/ (resumable: rerun with the same --out). The
   table puts the two robots' safe-and-reach rates side by side, with the Panda's arm contacts (%
   of control steps in which a part of the arm other than the tool touched a bottle) and its median
   tracking error (commanded to achieved tip, mm).
2. The filter's model of the robot: how far the achieved tip lands from f(r, u) = r + u after each
   step, the Panda behind the barrier on the first tasks of each count.
3. Simulation speed: Do Nothing's control steps per second from the same task starts at the
   largest count, the two robots timed alternately `--repeats` times (medians compared).
4. Contact give: how deep each pusher sits in a bottle it pushes at full speed (a bottle that
   slides, friction 0.3) and how far the Panda's tip yields behind its command meanwhile. The
   barrier learned from the mocap sphere, which sinks deep; the Panda's servos keep half their
   compliance (`CONTACT_FEEDFORWARD`) so that its tip gives way too.
"""
    one_torch_thread()
    warnings.simplefilter("ignore")  # envelope notes (a robot the barrier did not see) are the point here
    out = Path(args.out)

    cells = benchmark_rows(args, out)
    print(f"\n1. Benchmark tasks (seeds 10000+), {args.episodes} per count ({args.oracle_episodes} for the oracle); results in {out}/<robot>/\n")
    print(side_by_side_table(cells))
    sr = {r: {c["objects"]: c["safe_and_reach"] for c in cells[r] if c["method"] == METHODS[1]} for r in ROBOTS}
    gaps = [100 * (sr["panda"][n] - sr["sphere"][n]) for n in args.objects]
    print(f"\nrecommended barrier, Panda − sphere safe-and-reach: {', '.join(f'{g:+.0f}' for g in gaps)} points at {args.objects} bottles "
          f"(target: within 5)")
    panda = [c for c in cells["panda"] if c["method"] == METHODS[1]]
    contacts = ", ".join(f"{100 * c['arm_contact_rate']:.2f}%" for c in panda)
    tracking = ", ".join(f"{1e3 * c['tracking_error_median']:.2f}" for c in panda)
    print(f"arm contacts, Panda behind the barrier: {contacts} of steps (target <= 1%)")
    print(f"median tracking error, Panda behind the barrier: {tracking} mm (target <= 3 mm)")

    print("\n2. The filter's f(r, u) = r + u against the Panda's achieved tip (behind the barrier)\n")
    print("| bottles | median (mm) | 95th percentile (mm) | max (mm) |")
    print("|---|---|---|---|")
    for n, med, p95, top in model_errors(args.objects, args.model_episodes):
        print(f"| {n} | {1e3 * med:.2f} | {1e3 * p95:.2f} | {1e3 * top:.2f} |")

    n = max(args.objects)
    rate = steps_per_second(n, args.steps, args.repeats)
    print(f"\n3. Do Nothing at {n} bottles: sphere {rate['sphere']:.0f}, Panda {rate['panda']:.0f} control steps/s; "
          f"ratio Panda / sphere {rate['panda'] / rate['sphere']:.2f} (target >= 0.5)")

    give = {robot: contact_give(robot) for robot in ROBOTS}
    print(f"\n4. Pushing a sliding bottle at full speed: the sphere sinks {1e3 * give['sphere'][0]:.1f} mm into it; the Panda's tip sinks "
          f"{1e3 * give['panda'][0]:.1f} mm and lags its command by {1e3 * give['panda'][1]:.1f} mm")


# -- robustness --------------------------------------------------------------------------------------

SETTINGS = {
    "exact": dict(heading=0.0, perception=None),
    "random": dict(heading="random", perception=None),
    "quarter": dict(heading="quarter", perception=None),
    "noise5": dict(heading=0.0, perception="noise=0.005,tilt=1.5,delay=1"),
    "noise10": dict(heading=0.0, perception="noise=0.01,tilt=3"),
    "dropout": dict(heading=0.0, perception="dropout=0.02,dropout_steps=5"),
}
QUARTER = (90.0, 180.0, 270.0)
USER_SEED_OFFSET = 40_000
"""User-scene tasks are seeds --seed + 40000 + k (50000+ for the default 10000): scenes of their own."""


def rows_of(path: Path) -> list[dict]:
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def start_distance(row: dict) -> float:
    """How far the task's start lies from its goal (user rows carry it; family rows are rebuilt from their seed)."""
    if "start_distance" in row:
        return float(row["start_distance"])
    config = benchmark_scene(row["objects"], row["control_period"], row["family"], row.get("heading", 0.0))
    return make_episode(config, int(row["seed"]))[1].distance


def task_key(row: dict) -> tuple:
    return (row.get("family"), row.get("objects", row.get("n_objects")), int(row["seed"]))


def run_setting(name: str, barrier: str, plan, args) -> list[dict]:
    """Rows of every cell of `plan` (and of every user family, unless --no-user-scenes) under
    setting `name`, each with its cell's name."""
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
            rows += [{**row, "cell": f"{cell}-{row['objects']}"} for row in rows_of(cell_folder(out, cell, counts) / "results.jsonl")]
        if not args.no_user_scenes:
            seeds = range(args.seed + USER_SEED_OFFSET, args.seed + USER_SEED_OFFSET + args.episodes)
            seen = make_perception(base.perception) if base.perception else None  # reseeded per task
            user_cell(base.methods, heading, seeds, out / USER_CELL, seen, workers=args.workers, progress=False)
            rows += [{**row, "cell": f"user:{row['family']}"} for row in rows_of(out / USER_CELL / "rows.jsonl")]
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
            c["unsafe"].add(task_key(row))
    return cells


@suite.command(
    "robustness",
    arg("--barrier", default="recommended"),
    arg("--episodes", type=int, default=20),
    arg("--objects", type=int, default=40),
    arg("--seed", type=int, default=10_000),
    arg("--families", nargs="*", default=["mixed", "medium", "shelf"]),
    arg("--no-user-scenes", action="store_true"),
    arg("--settings", nargs="+", default=list(SETTINGS), choices=list(SETTINGS)),
    arg("--workers", type=int, default=2),
    arg("--out", default="runs/robustness"),
)
def robustness_suite(args) -> None:
    """The states a user's robot really has: heading and perception, side by side, on the suite's cells.

    python benchmarks/rates.py robustness --barrier recommended [--episodes 20] [--objects 40] [--workers 2]
        [--settings exact random noise5 noise10 dropout] [--families mixed medium shelf] [--out runs/robustness]

Each setting runs the same tasks (seeds --seed + k, the suite's 10000+, and the user scenes'
50000+) of the generalisation suite's families at --objects objects plus every raw-MJCF user
family (`benchmarks/user_world.py`, run by `benchmarks/user_loop.py`), Do Nothing through the barrier, and prints one table: per cell,
safe-and-reach and safe under each setting, the change from the exact run, and how many
episodes ended farther from their goal than they started (the issue's "it may stop, never
flee"). Settings:

- `exact`: heading 0, exact states (the reference);
- `random`: every task at a heading drawn from its seed (for the package's families MuJoCo's
  pyramidal friction cone makes that another world: `benchmarks/physics.py headings`);
- `quarter`: headings of 90, 180 and 270 degrees by turn (the same physics as 0, to float order);
- `noise5`: 5 mm and 1.5 degrees of noise with one step of delay; `noise10`: 1 cm and 3 degrees;
- `dropout`: each object missing for 5 steps with probability 0.02 a step (one occlusion in
  about every 50 steps); the table adds the tips this run has that the exact run does not.

Every cell's rows stay in --out (resumable, as every benchmark folder).
"""
    from dcbf_zoo.zoo import load_barrier

    barrier = load_barrier(args.barrier).record.name  # the real card's name, also behind an alias
    plan = tuple((family, (args.objects,)) for family in args.families)
    results = {name: summary(run_setting(name, barrier, plan, args)) for name in args.settings}
    reference = results.get("exact")
    print(f"{barrier}: {args.episodes} tasks per cell (seeds {args.seed}+; user scenes {args.seed + USER_SEED_OFFSET}+), Do Nothing through the filter\n")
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


# -- user-scenes -------------------------------------------------------------------------------------

NOISE = {"none": (0.0, 0.0), "2mm": (0.002, 0.5), "5mm": (0.005, 1.5), "1cm": (0.01, 3.0)}
"""Noise levels: (position standard deviation in m, tilt standard deviation in degrees)."""


def perception(noise_pos: float, noise_tilt_deg: float, delay_steps: int) -> Perception | None:
    """The runtime's perception model at a noise level (reseeded per task from its seed); None when exact."""
    if noise_pos == 0 and noise_tilt_deg == 0 and delay_steps == 0:
        return None
    return Perception(noise_pos=noise_pos, noise_tilt_deg=noise_tilt_deg, delay_steps=delay_steps)


def outcome(rows: list[dict[str, Any]], distances: bool = False) -> str:
    """'5/6' safe and reached, with the frozen and tipping counts where there are any."""
    text = f"{sum(r['safe_and_reach'] for r in rows)}/{len(rows)}"
    notes = []
    if frozen := sum(r["frozen"] for r in rows):
        notes.append(f"{frozen} frozen")
    if tipped := sum(not r["safe"] for r in rows):
        notes.append(f"{tipped} tipped")
    if distances:
        notes.append(f"ends {np.mean([r['final_distance'] for r in rows]):.2f} m from a goal {np.mean([r['start_distance'] for r in rows]):.2f} m away")
    return text + (f" ({', '.join(notes)})" if notes else "")


def heading_table(args, families: dict[str, Any], log) -> None:
    headings = [HEADINGS.get(h, h) for h in args.headings]
    baseline = run_user_scenes(None, list(families.values()), [0.0], args.seeds, workers=args.workers, max_steps=args.max_steps)
    rows = run_user_scenes(args.barrier, list(families.values()), headings, args.seeds, workers=args.workers, max_steps=args.max_steps)
    log(f"\n{args.barrier} on user scenes, {len(args.seeds)} tasks a cell (seeds {args.seeds[0]}-{args.seeds[-1]}): safe & reach\n")
    log("| scene | objects | Do Nothing, +x | " + " | ".join(f"{args.barrier}, {h}" for h in args.headings) + " |")
    log("|---|---|---|" + "---|" * len(headings))
    for name, fam in families.items():
        line = [outcome([r for r in baseline if r["family"] == name])]
        line += [outcome([r for r in rows if r["family"] == name and r["heading"] == h]) for h in headings]
        log(f"| {name} | {fam.n_objects} | " + " | ".join(line) + " |")


def noise_table(args, families: dict[str, Any], log) -> None:
    names = args.noise_families
    log(f"\n{args.barrier}, travel along +x, noise on the object states the filter reads"
        f"{f' and {args.delay} step(s) of delay' if args.delay else ''}: safe & reach of {len(args.seeds)} tasks\n")
    log("| noise per object state, per step | " + " | ".join(names) + " |")
    log("|---|" + "---|" * len(names))
    for level in args.noise:
        pos, tilt = NOISE[level]
        seen = perception(pos, tilt, args.delay if level != "none" else 0)
        row = run_user_scenes(args.barrier, [families[n] for n in names], [0.0], args.seeds, perception=seen, workers=args.workers, max_steps=args.max_steps)
        label = "none" if level == "none" else f"{pos * 1e3:g} mm, {tilt:g}°" + (f", {args.delay} step late" if args.delay else "")
        log(f"| {label} | " + " | ".join(outcome([r for r in row if r["family"] == n], distances=True) for n in names) + " |")


@suite.command(
    "user-scenes",
    arg("--barrier", default="mixed-refined", help="a published barrier's name"),
    arg("--tasks", type=int, default=6, help="seeded tasks per cell"),
    arg("--seed", type=int, default=50_000, help="the first task's seed (tasks are seed, seed + 1, ...)"),
    arg("--families", nargs="+", default=list(FAMILIES), choices=list(FAMILIES), help="families of the heading table"),
    arg("--headings", default=",".join(HEADINGS),
        help="comma-separated: +x, +y, 45, -x, random or degrees (write --headings=-x,... when the first starts with -; empty: no heading table)"),
    arg("--noise", nargs="*", default=list(NOISE), choices=list(NOISE), help="noise levels of the noise table (none: no table)"),
    arg("--noise-families", nargs="+", default=["four-sizes"], choices=list(FAMILIES)),
    arg("--delay", type=int, default=0, help="steps of delay added to every noisy level"),
    arg("--objects", type=int, default=None, help="objects per scene instead of each family's own (quick runs)"),
    arg("--max-steps", type=int, default=None, help="control steps per task (default: 2.5 x the straight path + 50)"),
    arg("--workers", type=int, default=1),
    arg("--cell", default=None, help="instead of the tables: write the suite-schema cell of every family here (rows.jsonl, cells.md)"),
    arg("--methods", nargs="+", default=None, help="--cell: do_nothing and ours:NAME (default: do_nothing, ours:--barrier)"),
)
def user_scenes(args) -> None:
    """A barrier on scenes written outside the package, turned and seen through noise (issues 23, 24).

    python benchmarks/rates.py user-scenes --barrier mixed-refined [--tasks 6] [--seed 50000]
        [--families thin-tall-bottles four-sizes ...] [--headings +x,+y,45,-x,random]
        [--noise none 2mm 5mm 1cm] [--noise-families four-sizes] [--delay 0] [--workers 2]

The scenes are `benchmarks/user_world.py`'s: raw MJCF (objects `item*`, a 2.5 cm mocap
sphere `pusher`, 40 ms control period, 1 cm waypoints), Do Nothing behind `MujocoSafetyFilter`
(`benchmarks/user_loop.py`).
Tasks are seeded `--seed`, `--seed` + 1, ... (default 50000+, apart from the benchmark's 10000+);
the same seeds at every heading, so a column is the same layouts turned ("random": a heading
drawn per task from its seed).

Two tables, each cell the safe-and-reach count over the tasks, with how many froze (ended far
from the goal, hardly moving) and how many tipped something:
1. families x headings, with Do Nothing (no filter) along +x beside them;
2. noise on the object states the filter reads (`--noise` levels: `dcbf_zoo.runtime.Perception`'s
   Gaussian noise on x, y, z and on the tilt, per object per step, plus `--delay` whole steps),
   travel along +x, each cell with the mean final and start distances to the goal.

With `--cell FOLDER`, instead: one cell per family in the generalisation suite's schema, Do Nothing
and each of `--methods` at the one heading of `--headings` (the `user-mjcf` cells committed
beside the suite, e.g. `docs/rates/headings/heading-random/user-mjcf`, came from
`--cell FOLDER --methods do_nothing ours:mixed-canonical-refined ours:mixed-refined --tasks 20 --headings random --workers 2`).
"""
    args.seeds = list(range(args.seed, args.seed + args.tasks))
    args.headings = [h.strip() for h in args.headings.split(",") if h.strip()]
    if args.cell:
        (heading,) = [HEADINGS.get(h, h) if h in HEADINGS else float(h) for h in args.headings]
        methods = args.methods or ["do_nothing", f"ours:{args.barrier}"]
        cells = user_cell(methods, heading, args.seeds, Path(args.cell), workers=args.workers, progress=False)
        print(suite_table(cells))
        return
    families = {n: f if args.objects is None else replace(f, n_objects=args.objects) for n, f in FAMILIES.items()}
    started = time.perf_counter()
    if args.headings:
        heading_table(args, {n: families[n] for n in args.families}, print)
    if args.noise:
        noise_table(args, families, print)
    print(f"\nMade with {describe(stack_versions())}, in {time.perf_counter() - started:.0f} s.")


# -- counter -----------------------------------------------------------------------------------------

HANDS = {"moving": None, "still": 0.0}
"""The hand's settings side by side: at the counter-hand family's speed (7.5 cm/s), and standing at its lane's start."""


class Tallied:
    """A filtered controller that counts, over an episode, the steps on which the filter kept the
    nominal move and those on which no candidate was safe (its fallback)."""

    def __init__(self, controller) -> None:
        self.controller, self.kept, self.fallbacks = controller, 0, 0

    def reset(self) -> None:
        self.controller.reset()
        self.kept = self.fallbacks = 0

    def act(self, observation):
        u = self.controller.act(observation)
        info = self.controller.last_info
        self.kept += bool(info["nominal_kept"])
        self.fallbacks += bool(info["fallback"])
        return u


def hand_moved(record, config: SceneConfig) -> int:
    """How many objects on the counter's far half (y > 0 in its own frame) moved more than 1 cm."""
    from dcbf_zoo.sim.heading import turn_points

    first, last = (turn_points(record.objects[k][:, :2], -record.spec.heading) for k in (0, -1))
    return int(np.sum((first[:, 1] > 0) & (np.linalg.norm(last - first, axis=1) > 0.01)))


def counter_episode(job: tuple[str, int, int, str, str, int | None]) -> dict[str, Any]:
    """One task on the counter with the hand moving or still: Do Nothing behind `barrier`."""
    from dcbf_zoo.sim.heading import setting_range

    hand, n, seed, barrier, heading, max_steps = job
    torch.set_num_threads(1)
    config = replace(scene_for(n, family_name="counter-hand"), heading=setting_range(heading))
    config = config if HANDS[hand] is None else replace(config, hand_speed=HANDS[hand])
    controller = Tallied(filtered_nominal(scene_filter(published_barrier(barrier), config), config))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the envelope's notes on a counter denser than its data
        result, record = run_episode(config, seed, controller, max_steps=max_steps, record_states=False)
    return {
        "hand": hand, "objects": n, "seed": seed, "heading": heading, "safe": bool(result.safe), "reached": bool(result.reached),
        "steps": result.steps, "kept": controller.kept, "fallbacks": controller.fallbacks, "max_tilt_deg": float(result.max_tilt_deg.max()),
        "hand_moved": hand_moved(record, config), "wall_s": result.wall_time,
    }


def counter_table(rows: list[dict], counts: list[int]) -> str:
    """Moving beside still, per count: rates with 95% Wilson intervals, the crossing's steps, the filter's share of steps."""
    lines = [
        "| objects | hand | tasks | safe & reach | safe | steps to cross (mean, reached) | moving / still steps (same tasks) | nominal kept | fallback | objects the hand moved (mean) |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n in counts:
        cell = {h: sorted((r for r in rows if r["objects"] == n and r["hand"] == h), key=lambda r: r["seed"]) for h in HANDS}
        both = [(m, s) for m, s in zip(cell["moving"], cell["still"]) if m["reached"] and s["reached"]]
        ratio = f"{sum(m['steps'] for m, _ in both) / sum(s['steps'] for _, s in both):.2f} ({len(both)})" if both else "–"
        for hand, got in cell.items():
            if not got:
                continue
            k, sr, safe, steps = len(got), sum(r["safe"] and r["reached"] for r in got), sum(r["safe"] for r in got), sum(r["steps"] for r in got)
            crossing = np.mean([r["steps"] for r in got if r["reached"]]) if any(r["reached"] for r in got) else float("nan")
            (lo, hi), (slo, shi) = wilson(sr, k), wilson(safe, k)
            lines.append(
                f"| {n} | {hand} | {k} | {100 * sr / k:.0f}% [{100 * lo:.0f}–{100 * hi:.0f}] | {100 * safe / k:.0f}% [{100 * slo:.0f}–{100 * shi:.0f}] | "
                f"{crossing:.0f} | {ratio if hand == 'moving' else '1'} | {100 * sum(r['kept'] for r in got) / steps:.0f}% | "
                f"{100 * sum(r['fallbacks'] for r in got) / steps:.1f}% | {np.mean([r['hand_moved'] for r in got]):.1f} |"
            )
    return "\n".join(lines)


@suite.command(
    "counter",
    arg("--objects", type=int, nargs="+", default=[150]),
    arg("--tasks", type=int, default=20, help="seeded tasks per count, the same for the hand moving and still"),
    arg("--seed", type=int, default=10_000, help="the first task's seed (10000+: the figures; below 10000: choosing things)"),
    arg("--barrier", default="recommended"),
    arg("--heading", default="0", help="DEG|random: the heading of every task"),
    arg("--hands", nargs="+", default=list(HANDS), choices=list(HANDS)),
    arg("--max-steps", type=int, default=None, help="control steps per task (default: 2.5 x the straight path + 50)"),
    arg("--workers", type=int, default=2),
    arg("--out", type=Path, default=None, help="also write OUT/rows.jsonl and OUT/results.md"),
)
def counter(args) -> None:
    """A long counter with a person's hand at work on its far side, moving beside still (issue 34.2-3).

    python benchmarks/rates.py counter [--objects 150] [--tasks 20] [--seed 10000] [--heading 0]
        [--barrier recommended] [--workers 2] [--out DIR]

The `counter-hand` family (`dcbf_zoo.sim.families`): objects over 3 m x 2 m, a 2.5 m path along the
near side, a hand (`dcbf_zoo.sim.others`) sweeping the lane 1.25-1.7 m beyond it at 7.5 cm/s
("moving") or standing at the lane's start ("still"), on the same seeded tasks. Do Nothing behind
--barrier through the SafetyFilter. Per count and hand: safe-and-reach and safe (95% Wilson
intervals), the mean steps of the crossings that reached, the moving/still ratio of steps over
the tasks reached in both, the share of steps the filter kept the nominal move and fell back,
and how many far-side objects moved more than 1 cm.
"""
    jobs = [(h, n, args.seed + k, args.barrier, args.heading, args.max_steps) for n in args.objects for k in range(args.tasks) for h in args.hands]
    started = time.perf_counter()
    rows = list(run_jobs(counter_episode, jobs, args.workers, desc="counter"))
    table = counter_table(rows, args.objects)
    note = (f"Do Nothing behind {args.barrier} on the counter-hand family, {args.tasks} tasks per cell (seeds {args.seed}-{args.seed + args.tasks - 1}), "
            f"heading {args.heading}; {describe(stack_versions())}; {time.perf_counter() - started:.0f} s.")
    print(f"\n{note}\n\n{table}")
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "rows.jsonl").write_text("".join(json.dumps(r, sort_keys=True) + "\n" for r in rows))
        (args.out / "results.md").write_text(f"{note}\n\n{table}\n")


# -- household ---------------------------------------------------------------------------------------


def household_jobs(args, out: Path) -> tuple[list[dict], list[tuple]]:
    """The rows already in out/rows.jsonl (a rerun resumes) and the episodes still to run."""
    from household_loop import plan

    done = rows_of(out / "rows.jsonl") if (out / "rows.jsonl").is_file() else []
    have = {(r["table"], r["controller"], r["seed"]) for r in done}
    todo = [key for key in plan(args.tables, args.controllers, args.tasks, args.oracle_tasks, args.seed) if key not in have]
    packs = household_packs(args.packs)
    return done, [(t, c, s, packs, args.barrier, args.objects, args.max_steps) for t, c, s in todo]


def household_packs(name: str) -> tuple[int, ...]:
    from household_world import TEST_PACKS, VALIDATION_PACKS

    return {"test": TEST_PACKS, "validation": VALIDATION_PACKS}[name]


def run_household_jobs(jobs: list[tuple], workers: int, out: Path) -> list[dict]:
    """Run `jobs` in `workers` processes, each finished row appended to out/rows.jsonl and reported."""
    from concurrent.futures import ProcessPoolExecutor

    from household_loop import episode_job

    rows, started = [], time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as pool, open(out / "rows.jsonl", "a") as log:
        for k, row in enumerate(pool.map(episode_job, jobs), start=1):
            log.write(json.dumps(row, sort_keys=True) + "\n")
            log.flush()
            rows.append(row)
            print(f"[{k}/{len(jobs)} {time.perf_counter() - started:.0f} s] {row['table']} {row['controller']} seed {row['seed']} "
                  f"({row['n_objects']} items, {row['heading_deg']:.0f} deg): safe {row['safe']} reached {row['reached']} "
                  f"frozen {row['frozen']} max tilt {row['max_tilt_deg']:.1f} fallbacks {row['fallbacks']}/{row['steps']}", flush=True)
    return rows


HOUSEHOLD_CELL = "household-mjcf"
"""The folder, inside a generalisation suite's, of the raw-MJCF household cells (`household --cell`)."""


def household_suite_cells(rows: list[dict]) -> list[dict]:
    """The household rows as the generalisation suite's cells, one per table and controller, named
    `household-mjcf:<table>` (`user_loop.summarise`: rates with 95% intervals, a frozen episode the
    suite's stall): going straight is Do Nothing, the filter `ours:<barrier>`, the oracle `oracle`."""
    from household_world import TABLES
    from user_loop import summarise

    def as_user_row(row: dict) -> dict:
        barrier = {"straight": "none", "oracle": "oracle"}.get(row["controller"], row.get("barrier") or "recommended")
        area = TABLES[row["table"]].area
        return {**row, "family": f"{HOUSEHOLD_CELL}:{row['table']}", "barrier": barrier, "heading": "random", "density": row["n_objects"] / (area[0] * area[1])}

    cells = summarise([as_user_row(r) for r in rows])
    return [{**c, "method": "oracle" if c["method"] == "ours:oracle" else c["method"]} for c in cells]


def write_household_cells(rows: list[dict], out: Path) -> list[dict]:
    """out/cells.jsonl (what a suite's summary reads, `dcbf_zoo.evaluation.suite.OUTSIDE_CELLS`) and out/cells.md."""
    from dcbf_zoo.evaluation.suite import OUTSIDE_CELLS

    cells = household_suite_cells(rows)
    (out / OUTSIDE_CELLS).write_text("".join(json.dumps(c, sort_keys=True, default=float) + "\n" for c in cells))
    (out / "cells.md").write_text(suite_table(cells) + "\n")
    return cells


@suite.command(
    "household",
    arg("--tables", nargs="+", default=None, help="default: every table of benchmarks/household_world.py"),
    arg("--tasks", type=int, default=6, help="seeded tasks per table for going straight and the filter"),
    arg("--oracle-tasks", type=int, default=3, help="the first tasks of each table, for the oracle"),
    arg("--seed", type=int, default=10_000, help="the first task's seed (10000+: the figures; below 10000: choosing things)"),
    arg("--packs", default="test", choices=["test", "validation"], help="test: LIBERO packs 1, 4, 5; validation: 2, 3"),
    arg("--controllers", nargs="+", default=["straight", "filter", "oracle"], choices=["straight", "filter", "oracle"]),
    arg("--barrier", default="recommended", help="the published barrier the filter loads"),
    arg("--objects", type=int, default=None, help="items per table instead of each table's own (quick runs)"),
    arg("--max-steps", type=int, default=None, help="control steps per task (default: the package's step budget)"),
    arg("--workers", type=int, default=1),
    arg("--out", type=Path, default=Path("docs/rates/household")),
    arg("--cell", action="store_true", help=f"also write OUT/cells.jsonl and cells.md in the generalisation suite's schema (OUT: SUITE/{HOUSEHOLD_CELL})"),
)
def household(args) -> None:
    """Household tables of LIBERO's object models at a heading drawn per task, as a user builds them (issue 33).

    python benchmarks/rates.py household [--tables groceries bottles ...] [--tasks 6] [--oracle-tasks 3]
        [--seed 10000] [--packs test] [--workers 1] [--out docs/rates/household]

The world is `benchmarks/household_world.py` (raw MJCF around the installed packs'
models, nothing from dcbf_zoo.sim), run by `benchmarks/household_loop.py` through
`from dcbf_zoo import load_barrier, MujocoSafetyFilter, PhysicsOracleFilter`: going straight,
the filter given only end_effector and objects, and the physics oracle on the first tasks.
Rows in OUT/rows.jsonl (a rerun with the same OUT resumes), the table in OUT/results.md,
the versions in OUT/versions.json. With --cell, the generalisation suite's raw-MJCF household cells
too (`household-mjcf:<table>`, OUT/cells.jsonl, which `write_suite` adds to a suite's summary when
OUT is a folder of the suite's: `--packs validation --cell --out SUITE/household-mjcf`). A cell is safe-and-reached/tasks with how many froze,
tipped something past 15 degrees from its settled pose, or ended farther from the goal than it started.
"""
    from household_loop import results_table, versions
    from household_world import TABLES

    args.tables = args.tables or list(TABLES)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    stamp = versions(args.barrier)
    (out / "versions.json").write_text(json.dumps(stamp, indent=1) + "\n")
    done, jobs = household_jobs(args, out)
    print(f"household: {len(done)} rows in {out}, {len(jobs)} to run; dcbf_zoo from {stamp['dcbf_zoo_path']} at {stamp['dcbf_zoo_commit'][:10]}", flush=True)
    rows = done + run_household_jobs(jobs, args.workers, out)
    table = results_table(rows, args.tables, args.controllers)
    seeds = sorted({r["seed"] for r in rows})
    note = (f"Safe and reached of {args.tasks} tasks per table ({args.oracle_tasks} for the oracle), seeds {seeds[0]}-{seeds[-1]}, "
            f"LIBERO packs {', '.join(map(str, household_packs(args.packs)))}, a heading drawn per task; "
            f"{stamp['barrier']} through MujocoSafetyFilter; dcbf_zoo {stamp['dcbf_zoo_commit'][:10]}"
            f"{' (with uncommitted changes)' if stamp['dcbf_zoo_dirty'] else ''}; {describe(stamp)}.")
    (out / "results.md").write_text(f"{note}\n\n{table}\n")
    print(f"\n{note}\n\n{table}")
    if args.cell:
        write_household_cells(rows, out)
        print(f"suite cells: {out / 'cells.jsonl'}, {out / 'cells.md'}")


if __name__ == "__main__":
    sys.exit(suite.main())
