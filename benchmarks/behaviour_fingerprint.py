"""A behaviour fingerprint of every rollout path, to show a restructuring changed nothing.

    python benchmarks/behaviour_fingerprint.py OUT
    python benchmarks/behaviour_fingerprint.py OUT --episodes 1 --objects 4 --oracle-episodes 0 --small   # a smoke run

Run from the repository root. Three pieces: a small benchmark (4 episodes per cell, every
default method, the oracle on 1) whose rows are compared with the committed
docs/benchmark/results.jsonl on every field but timings; a small calibration sweep; and
collect -> relabel -> refine into OUT/ds. Writes OUT/fingerprint.json. Run it on two
checkouts, compare the fingerprints, and the datasets with
`python benchmarks/compare_datasets.py A/ds B/ds`.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
from pathlib import Path

from dcbf_zoo.evaluation.calibrate import CalibrationConfig, sweep

TIMINGS = {"step_latency_ms", "wall_s"}


def dcbf(*args: str) -> str:
    done = subprocess.run([sys.executable, "-m", "dcbf_zoo.cli", *args], capture_output=True, text=True)
    if done.returncode:
        raise SystemExit(f"dcbf {' '.join(args)} failed:\n{done.stderr[-3000:]}")
    return done.stdout


def row_key(row: dict) -> tuple:
    return row["method"], row["objects"], row["seed"], row.get("barrier")


def benchmark_rows(out: Path, episodes: int = 4, objects: tuple[int, ...] = (4, 10, 20, 40), oracle_episodes: int = 1) -> dict:
    counts = [str(n) for n in objects]
    dcbf("benchmark", "--episodes", str(episodes), "--objects", *counts, "--oracle-episodes", str(oracle_episodes),
         "--out", str(out), "--quiet", "--workers", "2")
    committed = {row_key(r): r for r in map(json.loads, open("docs/benchmark/results.jsonl"))}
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("--episodes", type=int, default=4, help="benchmark episodes per cell")
    parser.add_argument("--objects", type=int, nargs="+", default=[4, 10, 20, 40], help="benchmark bottle counts")
    parser.add_argument("--oracle-episodes", type=int, default=1)
    parser.add_argument("--small", action="store_true", help="one calibration task per margin at 4 bottles, 2 states refined")
    args = parser.parse_args()
    out = args.out
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    calibration = {"episodes": 1, "counts": (4,)} if args.small else {}
    collection = {"samples": 2} if args.small else {}
    fingerprint = {
        **benchmark_rows(out / "bench", args.episodes, tuple(args.objects), args.oracle_episodes),
        **calibration_rows(out / "cards", **calibration),
        **dataset_parts(out / "ds", **collection),
    }
    text = json.dumps(fingerprint, indent=1, default=str)
    (out / "fingerprint.json").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
