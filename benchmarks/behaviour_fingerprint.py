"""A behaviour fingerprint of every rollout path, to show a restructuring changed nothing.

    python benchmarks/behaviour_fingerprint.py OUT

Run from the repository root. Three pieces: a small benchmark (4 episodes per cell, every
default method, the oracle on 1) whose rows are compared with the committed
docs/benchmark/results.jsonl on every field but timings; a small calibration sweep; and
collect -> relabel -> refine into OUT/ds. Writes OUT/fingerprint.json. Run it on two
checkouts, compare the fingerprints, and the datasets with
`python benchmarks/compare_datasets.py A/ds B/ds`.
"""

from __future__ import annotations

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


def benchmark_rows(out: Path) -> dict:
    dcbf("benchmark", "--episodes", "4", "--oracle-episodes", "1", "--out", str(out), "--quiet", "--workers", "2")
    committed = {row_key(r): r for r in map(json.loads, open("docs/benchmark/results.jsonl"))}
    rows = [json.loads(line) for line in open(out / "results.jsonl")]
    # every field the committed row has, but timings (rows may gain fields older ones lack)
    differ = [row_key(r) for r in rows if any(r.get(k) != v for k, v in committed[row_key(r)].items() if k not in TIMINGS)]
    return {"benchmark_rows": len(rows), "benchmark_rows_differing_from_committed": differ}


def calibration_rows(out: Path) -> dict:
    shutil.copytree("cards/bottles4-hold10-initial", out / "bottles4-hold10-initial")
    config = CalibrationConfig(margins=(0.0, 0.1), counts=(4, 10), episodes=3)
    return {"calibrate_rows": sweep("bottles4-hold10-initial", config, cards_dir=out, workers=2, progress=False)}


def dataset_parts(ds: Path) -> dict:
    dcbf("collect", "--out", str(ds), "--objects", "4", "--episodes", "6", "--workers", "2", "--seed", "5", "--quiet")
    dcbf("relabel", "--dataset", str(ds), "--hold", "10", "--workers", "2", "--quiet")
    dcbf("refine", "--dataset", str(ds), "--barrier", "bottles4-hold10-initial", "--samples", "6", "--branches", "2",
         "--hold", "10", "--workers", "2", "--quiet")
    manifest = json.loads((ds / "manifest.json").read_text())
    return {"parts": [(p["id"], p["kind"], p["counts"]) for p in manifest["parts"]]}


def main() -> None:
    out = Path(sys.argv[1])
    shutil.rmtree(out, ignore_errors=True)
    out.mkdir(parents=True)
    fingerprint = {**benchmark_rows(out / "bench"), **calibration_rows(out / "cards"), **dataset_parts(out / "ds")}
    text = json.dumps(fingerprint, indent=1, default=str)
    (out / "fingerprint.json").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
