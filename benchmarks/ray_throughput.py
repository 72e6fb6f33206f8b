"""Rollouts through Ray against the local pool, the driver's write rate, and scaling on paper.

Prints, each measured in this run on this machine's cores:
  1. Ray's start-up (a new local instance with --workers CPUs), apart from what follows;
  2. episodes per second through the local pool and through Ray, side by side, for
       - the benchmark's 40-bottle cell (every default method but the slow oracle,
         --bench-episodes seeded tasks each; target Ray / local >= 0.85),
       - 4-bottle collection (bottles-4's scene, back-stepping, --collect-episodes episodes;
         target >= 0.85),
       - a refinement round (bottles-4's newest version copied, bottles4-hold10-initial,
         --resims one-step re-simulations labelled by the 10-step hold, 480 being one batch of
         the zoo's loops; no target);
     each run in a process of its own, as a command runs it. A Ray run starts its own local
     instance, whose workers begin by importing what the driver has loaded (as forked local
     workers inherit it): that start-up, until every worker has answered, is reported apart.
     Local and Ray runs alternate and each keeps its best of --repeats (the machine is shared);
  3. what the driver alone does per episode: its CPU seconds in the Ray runs (waiting,
     receiving, staging, committing), staging one 4-bottle episode, loading and committing a
     part, appending a benchmark row; the manifest is written once per part, not per episode;
  4. from the measured per-episode costs, how long the paper's 1,200 trajectories and 47
     refinement batches would take on 2, 16 and 128 cores, and what limits each.

    python benchmarks/ray_throughput.py [--bench-episodes 4] [--collect-episodes 300] [--resims 480] [--repeats 3]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

from dcbf_zoo.control import make_controller
from dcbf_zoo.data.collect import CollectRequest, collect, episode_seed
from dcbf_zoo.data.dataset import open_dataset
from dcbf_zoo.data.staging import load_staged, stage_record
from dcbf_zoo.data.store import commit_part, episodes_to_arrays, writer_lock
from dcbf_zoo.evaluation.benchmark import ORACLE, BenchmarkConfig, default_methods, run_benchmark
from dcbf_zoo.jobs import Executor, ray_session
from dcbf_zoo.refinement.round import RefineConfig, load_refining_barrier, refine, select_samples
from dcbf_zoo.rollout.episode import run_episode
from dcbf_zoo.sim import SceneConfig

REPO = Path(__file__).resolve().parents[1]
RAY = Executor("ray")
BOTTLES4 = SceneConfig(n_objects=4, area=(0.5, 0.5))
PAPER_TRAJECTORIES, PAPER_BATCHES = 1200, 47
ROUND = RefineConfig(band=0.05, steps=1, samples=60, branches=8, hold=10)
"""One refinement batch as the zoo's loops run it (recipes/configs/bottles4_hold10_refine_s0.01.yaml)."""
CORES = (2, 16, 128)


def _answer(seconds: float) -> int:
    time.sleep(seconds)
    return os.getpid()


def fresh_ray(workers: int) -> float:
    """Shut down this process's Ray instance, if any, and start a new one; the seconds until each
    of its worker processes has answered (Ray's own start-up: no package import counted)."""
    import ray

    if ray.is_initialized():
        ray.shutdown()
    started = time.perf_counter()
    ray_session(RAY, workers)
    answer = ray.remote(_answer).options(num_cpus=1)
    pids = ray.get([answer.remote(0.05) for _ in range(workers)])  # all at once: one per worker
    assert len(set(pids)) == workers, pids
    return time.perf_counter() - started


def timed(run, executor: Executor | None, workers: int) -> dict[str, float]:
    """Seconds of `run(executor)` (after starting a Ray instance, for Ray) and this process's CPU
    seconds meanwhile (the driver's own work)."""
    startup = fresh_ray(workers) if executor is not None else 0.0
    wall, cpu = time.perf_counter(), time.process_time()
    run(executor)
    return {"seconds": time.perf_counter() - wall, "driver_cpu": time.process_time() - cpu, "startup": startup}


def measure_apart(args: argparse.Namespace, key: str, executor: str) -> dict[str, float]:
    """One timed run of workload `key` in a new process, as a command would run it."""
    command = [sys.executable, __file__, "--measure", key, executor, "--tmp", str(args.tmp), "--workers", str(args.workers),
               "--bench-episodes", str(args.bench_episodes), "--collect-episodes", str(args.collect_episodes), "--resims", str(args.resims)]
    out = subprocess.run(command, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise SystemExit(f"{key} on {executor} failed:\n{out.stderr[-3000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def alternate(args: argparse.Namespace, key: str) -> tuple[dict, dict, list[float]]:
    """Best local and best Ray run of `repeats` alternated pairs, and every Ray start-up."""
    local, ray = [], []
    for _ in range(args.repeats):
        local.append(measure_apart(args, key, "local"))
        ray.append(measure_apart(args, key, "ray"))
    return min(local, key=lambda r: r["seconds"]), min(ray, key=lambda r: r["seconds"]), [r["startup"] for r in ray]


# -- the three workloads ------------------------------------------------------------------


def benchmark_cell(tmp: Path, episodes: int, workers: int):
    methods = tuple(m for m in default_methods() if m != ORACLE)
    config = BenchmarkConfig(methods=methods, counts=(40,), episodes=episodes, oracle_episodes=0)

    def run(executor):
        out = tmp / f"bench-{executor.kind if executor else 'local'}"
        shutil.rmtree(out, ignore_errors=True)
        run_benchmark(config, out, workers=workers, progress=False, executor=executor)

    return run, len(config.jobs()), f"benchmark, 40 bottles ({len(methods)} methods x {episodes} tasks)"


def collection(tmp: Path, episodes: int, workers: int):
    request = CollectRequest(scene=BOTTLES4.to_dict(), policy="backstep", episodes=episodes, seed=0)

    def run(executor):
        root = tmp / f"collect-{executor.kind if executor else 'local'}"
        shutil.rmtree(root, ignore_errors=True)
        collect(root, request, workers=workers, progress=False, executor=executor)

    return run, episodes, f"collection, 4 bottles ({episodes} episodes)"


def refinement(tmp: Path, resims: int, workers: int):
    """A round of `resims` re-simulations on a fresh copy of bottles-4 (`prepare` makes the source;
    the copy is not timed)."""
    source = tmp / "bottles-4"
    config = replace(ROUND, samples=max(1, resims // ROUND.branches))
    jobs = config.samples * config.branches

    def run(executor):
        root = tmp / f"refine-{executor.kind if executor else 'local'}"
        refine(root, "bottles4-hold10-initial", config, workers=workers, progress=False, executor=executor)

    def before() -> None:
        for kind in ("local", "ray"):
            shutil.rmtree(tmp / f"refine-{kind}", ignore_errors=True)
            shutil.copytree(source, tmp / f"refine-{kind}")

    run.before = before
    return run, jobs, f"refinement round ({jobs} re-simulations, the driver's selection included)"


def selection_seconds(tmp: Path) -> float:
    """The driver's serial part of a round: scoring every sample of bottles-4 and choosing."""
    barrier, _ = load_refining_barrier("bottles4-hold10-initial")
    version = open_dataset(tmp / "bottles-4")
    started = time.perf_counter()
    select_samples(version, barrier, ROUND)
    return time.perf_counter() - started


# -- the driver's writes ----------------------------------------------------------------------


def driver_writes(tmp: Path, episodes: int = 100) -> dict[str, float]:
    """Seconds per episode of what only the driver does with Ray: staging an episode, and at the
    end loading every staged one and committing the part; appending a benchmark row."""
    records = [run_episode(BOTTLES4, episode_seed(0, k), make_controller("backstep", BOTTLES4))[1] for k in range(episodes)]
    staged = tmp / "staged"
    staged.mkdir()
    started = time.perf_counter()
    for k, record in enumerate(records):
        stage_record(staged / f"episode_{k:06d}.npz", record)
    stage = (time.perf_counter() - started) / episodes
    started = time.perf_counter()
    loaded = [load_staged(staged / f"episode_{k:06d}.npz")[0] for k in range(episodes)]
    root = tmp / "committed"
    with writer_lock(root):
        commit_part(root, episodes_to_arrays(loaded), kind="base", producer={"type": "timing"}, config=BOTTLES4)
    commit = (time.perf_counter() - started) / episodes
    row = {"method": "ours:x", "objects": 40, "seed": 10000, "reached": True, "safe": True, "final_distance": 0.01,
           "max_tilt_deg": 3.2, "stalled": False, "path_length": 1.2, "steps": 150, "barrier": None,
           "control_period": 0.04, "step_latency_ms": 0.9, "wall_s": 1.1}
    with open(tmp / "results.jsonl", "a") as handle:
        started = time.perf_counter()
        for _ in range(2000):
            handle.write(json.dumps(row) + "\n")
            handle.flush()
        append = (time.perf_counter() - started) / 2000
    stage_bytes = sum(p.stat().st_size for p in staged.iterdir()) / episodes
    return {"stage": stage, "commit": commit, "append": append, "stage_bytes": stage_bytes}


# -- scaling on paper -------------------------------------------------------------------------


def estimate(jobs: int, core_seconds: float, intake: float, cores: int, serial: float) -> tuple[float, str]:
    """Wall seconds for `jobs` rollouts of `core_seconds` each on `cores` workers, whose results
    one driver (on a core of its own) takes in at `intake` seconds each, plus `serial` seconds
    that only the driver does before or after them; and which term is the largest."""
    terms = {"rollouts": jobs * core_seconds / cores, "driver intake": jobs * intake, "driver's serial work": serial}
    return max(terms["rollouts"], terms["driver intake"]) + serial, max(terms, key=terms.get)


def minutes(seconds: float) -> str:
    return f"{seconds / 60:.1f} min" if seconds < 5400 else f"{seconds / 3600:.1f} h"


WORKLOADS = {
    "bench": (lambda tmp, a: benchmark_cell(tmp, a.bench_episodes, a.workers), 0.85),
    "collect": (lambda tmp, a: collection(tmp, a.collect_episodes, a.workers), 0.85),
    "refine": (lambda tmp, a: refinement(tmp, a.resims, a.workers), None),
}


def measure(args: argparse.Namespace) -> None:
    """The child's part: one workload on one executor; one JSON line."""
    key, kind = args.measure
    run, _, _ = WORKLOADS[key][0](args.tmp, args)
    getattr(run, "before", lambda: None)()
    print(json.dumps(timed(run, RAY if kind == "ray" else None, args.workers)))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bench-episodes", type=int, default=4, help="seeded 40-bottle tasks per method")
    parser.add_argument("--collect-episodes", type=int, default=300, help="4-bottle episodes collected")
    parser.add_argument("--resims", type=int, default=480, help="re-simulations in the timed refinement round (480: one of the loops' batches)")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument(
        "--finetune-s", type=float, default=45.0,
        help="serial seconds per refinement batch for fine-tuning and measuring (not timed here; "
        "the README's loop table: rounds of 64-75 s wall with 2 workers, of which the re-simulations take ~20 s)",
    )
    parser.add_argument("--measure", nargs=2, metavar=("WORKLOAD", "EXECUTOR"), help=argparse.SUPPRESS)
    parser.add_argument("--tmp", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        return measure(args)
    with tempfile.TemporaryDirectory() as tmp:
        args.tmp = Path(tmp)
        shutil.copytree(REPO / "datasets" / "bottles-4", args.tmp / "bottles-4")
        writes = driver_writes(args.tmp)
        select = selection_seconds(args.tmp)
        rows, costs, startups = [], {}, []
        for key, (make, target) in WORKLOADS.items():
            _, jobs, label = make(args.tmp, args)
            serial = select if key == "refine" else 0.0
            local, ray, starts = alternate(args, key)
            startups += starts
            rows.append((label, jobs / local["seconds"], jobs / ray["seconds"], target))
            # a rollout's cost in core-seconds, the driver's serial selection taken out
            costs[key] = {"core_s": args.workers * (local["seconds"] - serial) / jobs, "driver_cpu": ray["driver_cpu"] / jobs}
    report(args, rows, costs, startups, writes, select)


def report(args, rows, costs, startups, writes, select) -> None:
    print(f"1. Ray start-up, a new local instance with {args.workers} CPUs until each worker answers: "
          f"{min(startups):.1f}-{max(startups):.1f} s ({len(startups)} starts; not counted below)")
    print(f"\n2. episodes per second on {args.workers} workers (best of {args.repeats} alternated runs each)\n")
    print("| workload | local pool (episodes/s) | Ray (episodes/s) | Ray / local | target |")
    print("|---|---|---|---|---|")
    for label, local_rate, ray_rate, target in rows:
        met = "–" if target is None else f"≥ {target} ({'met' if ray_rate / local_rate >= target else 'not met'})"
        print(f"| {label} | {local_rate:.2f} | {ray_rate:.2f} | {ray_rate / local_rate:.2f} | {met} |")

    print("\n3. the driver's own work per episode\n")
    print(f"- CPU of the driver process in the Ray runs, all told (waiting, receiving, staging, the final commit): "
          f"collection {1e3 * costs['collect']['driver_cpu']:.2f} ms, benchmark {1e3 * costs['bench']['driver_cpu']:.2f} ms, "
          f"refinement {1e3 * costs['refine']['driver_cpu']:.2f} ms (its selection included)")
    print(f"- staging a 4-bottle episode ({writes['stage_bytes'] / 1e3:.0f} kB npz): {1e3 * writes['stage']:.2f} ms "
          f"({1 / writes['stage']:,.0f} episodes/s, {writes['stage_bytes'] / writes['stage'] / 1e6:.0f} MB/s)")
    print(f"- at the end, loading the staged episodes and committing the part (Zarr, hashes, the manifest once): "
          f"{1e3 * writes['commit']:.2f} ms per episode ({1 / writes['commit']:,.0f} episodes/s)")
    print(f"- appending a benchmark row to results.jsonl: {1e6 * writes['append']:.0f} µs")
    print("- the manifest is written once per committed part (once per command), never per episode")

    start, intake = max(startups), max(costs["collect"]["driver_cpu"] - writes["commit"], writes["stage"])
    batch = ROUND.samples * ROUND.branches
    print("\n4. on paper: one driver on a core of its own, Ray's start-up once; per rollout "
          f"{costs['collect']['core_s']:.3f} core-s (collection), {costs['refine']['core_s']:.3f} core-s (re-simulation); "
          f"driver intake {1e3 * intake:.2f} ms per result; per batch the driver also selects ({select:.1f} s) and "
          f"fine-tunes and measures ({args.finetune_s:.0f} s, --finetune-s)\n")
    print("| work | " + " | ".join(f"{n} cores" for n in CORES) + " |")
    print("|---|" + "---|" * len(CORES))
    cells = []
    for n in CORES:
        wall, limit = estimate(PAPER_TRAJECTORIES, costs["collect"]["core_s"], intake, n, serial=PAPER_TRAJECTORIES * writes["commit"])
        cells.append(f"{minutes(start + wall)} ({limit})")
    print(f"| {PAPER_TRAJECTORIES:,} trajectories (4 bottles) | " + " | ".join(cells) + " |")
    cells = []
    for n in CORES:
        serial = select + args.finetune_s + batch * writes["commit"]
        wall, limit = estimate(batch, costs["refine"]["core_s"], intake, n, serial=serial)
        cells.append(f"{minutes(start + PAPER_BATCHES * wall)} ({limit})")
    print(f"| {PAPER_BATCHES} refinement batches ({batch} re-simulations each) | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
