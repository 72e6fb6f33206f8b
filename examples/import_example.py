"""Worked example: episodes recorded in a MuJoCo scene of our own, imported, validated, trained on.

    python examples/import_example.py [--episodes 120] [--hold 10] [--tasks 16] [--epochs 3] [--out runs/import-example]

Nothing here uses dcbf_zoo's simulator. The scene (`PANTRY`, written below) is a counter with two
rows of jars, 4.5 cm in radius and 18 cm tall, 1 to 3 cm apart, pushed by a kinematic box (a
"wand") 13 cm above the counter: other names, sizes, layout and pusher than the package's. The
script plays the part of a contributor:

1. records episodes with its own policy (straight across the rows, backing off along its last
   move when a jar leans past a threshold drawn per episode), reading robot, actions, jar states
   and sizes from MuJoCo, and writes them as a steps table (Parquet, `pyarrow` only);
   Its own hold labels too: from the MuJoCo state after each move, the wand stands still for
   10 steps; the sample is unsafe when a jar reaches 15 deg (dcbf_zoo cannot compute these for
   imported steps, which carry no state of its scene; the table's `labels` column carries them);
2. imports the table twice, with labels by tilt and with its hold labels (`dcbf dataset
   import`), and validates both (`dcbf dataset validate`);
3. fine-tunes `bottles4-hold10-refined-s0.01` on bottles-4 plus each import (a list of
   datasets in the data config) and publishes each into the run folder;
4. measures, on validation tasks of the pantry (seeds 1000+, apart from the recording seeds),
   going straight, and straight behind `MujocoSafetyFilter` with each barrier.

It prints the commands a user would type for steps 2 and 3, and one table.
"""

from __future__ import annotations

import argparse
import math
import shlex
import subprocess
import sys
import time
import warnings
from pathlib import Path

import mujoco
import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

JAR_RADIUS, JAR_HEIGHT, WAND_HEIGHT = 0.045, 0.18, 0.13
ROWS, PER_ROW = (-0.06, 0.06), 5
TIMESTEP, SUBSTEPS, STEP = 0.002, 20, 0.01  # 40 ms control steps, 1 cm waypoints
TIP = math.radians(15.0)
BARRIER = "bottles4-hold10-refined-s0.01"


def pantry(seed: int) -> str:
    """The scene's MJCF: jars in two rows with random gaps, masses and a little jitter."""
    rng = np.random.default_rng(seed)
    jars = []
    for r, y in enumerate(ROWS):
        x = -0.34 + rng.uniform(0.0, 0.04)
        for k in range(PER_ROW):
            mass = rng.uniform(1.0, 1.8)
            jars.append(
                f'<body name="jar_{r}{k}" pos="{x:.4f} {y + rng.uniform(-0.005, 0.005):.4f} {JAR_HEIGHT / 2:.4f}"><freejoint/>'
                f'<geom type="cylinder" size="{JAR_RADIUS} {JAR_HEIGHT / 2}" mass="{mass:.3f}" friction="0.6 0.005 0.0001" rgba="0.8 0.6 0.3 1"/></body>'
            )
            x += 2 * JAR_RADIUS + rng.uniform(0.01, 0.03)
    return f"""
<mujoco model="pantry">
  <option timestep="{TIMESTEP}" integrator="implicitfast"><flag multiccd="enable"/></option>
  <worldbody>
    <geom name="counter" type="box" size="0.6 0.5 0.02" pos="0 0 -0.02" friction="0.5 0.005 0.0001"/>
    <body name="wand" mocap="true" pos="0 -0.35 {WAND_HEIGHT}">
      <geom type="box" size="0.015 0.015 0.015" rgba="0.2 0.2 0.8 1"/>
    </body>
    {"".join(jars)}
  </worldbody>
</mujoco>"""


class Pantry:
    """The scene in MuJoCo, read as a contributor would: by body names."""

    def __init__(self, seed: int) -> None:
        self.model = mujoco.MjModel.from_xml_string(pantry(seed))
        self.data = mujoco.MjData(self.model)
        self.jars = np.array([b for b in range(self.model.nbody) if self.model.body(b).name.startswith("jar_")])
        rng = np.random.default_rng([seed, 1])
        self.start = np.array([rng.uniform(-0.25, 0.25), -0.35])
        self.goal = np.array([rng.uniform(-0.25, 0.25), 0.35])
        self.data.mocap_pos[0] = (*self.start, WAND_HEIGHT)
        for _ in range(50):  # the jars settle on the counter
            mujoco.mj_step(self.model, self.data)

    def robot(self) -> np.ndarray:
        return self.data.mocap_pos[0, :2].copy()

    def objects(self) -> np.ndarray:
        """(N, 4) x, y, z and tilt: the angle between each jar's axis and the vertical."""
        quat = self.data.xquat[self.jars]
        w, x, y = quat[:, 0], quat[:, 1], quat[:, 2]
        cos_tilt = np.clip(1.0 - 2.0 * (x * x + y * y), -1.0, 1.0)
        return np.column_stack([self.data.xpos[self.jars], np.arccos(cos_tilt)])

    def step(self, u: np.ndarray) -> None:
        start = self.robot()
        for k in range(1, SUBSTEPS + 1):
            self.data.mocap_pos[0, :2] = start + u * k / SUBSTEPS
            mujoco.mj_step(self.model, self.data)


def toward(robot: np.ndarray, goal: np.ndarray) -> np.ndarray:
    gap = goal - robot
    distance = float(np.linalg.norm(gap))
    return gap if distance <= STEP else gap * (STEP / distance)


# -- 1. recording -----------------------------------------------------------------------


def record(seed: int, hold: int, max_steps: int = 150) -> dict[str, list]:
    """One episode of the contributor's policy: straight to the goal; when a jar leans past the
    episode's threshold, step back along the last move (no threshold: never back off). With
    `hold` > 0 each step also gets the contributor's own hold labels (`hold_labels`)."""
    scene = Pantry(seed)
    threshold = math.radians([8.0, 11.0, 90.0][seed % 3])
    rows = {k: [] for k in ("robot", "action", "objects", "states")}
    last = np.zeros(2)
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    for _ in range(max_steps):
        objects = scene.objects()
        u = -last if objects[:, 3].max() > threshold and last.any() else toward(scene.robot(), scene.goal)
        state = np.empty(mujoco.mj_stateSize(scene.model, spec))
        mujoco.mj_getState(scene.model, scene.data, state, spec)
        rows["robot"].append(scene.robot())
        rows["objects"].append(objects)
        rows["action"].append(u)
        rows["states"].append(state)
        if np.linalg.norm(scene.goal - scene.robot()) < 0.01:
            break
        scene.step(u)
        last = u
    rows["sizes"] = [[JAR_RADIUS, JAR_HEIGHT]] * len(scene.jars)
    if hold:
        rows["labels"] = hold_labels(scene, rows, hold)
    del rows["states"]
    return rows


def hold_labels(scene: Pantry, rows: dict[str, list], hold: int) -> list[list[int]]:
    """The contributor's labels, computed in its own simulator (dcbf_zoo cannot: it has no state of
    this scene): the sample at step t is unsafe for a jar when, from the state after t's move, the
    wand standing still for `hold` steps leaves it at 15 deg or more at some step."""
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    labels = []
    for t in range(len(rows["states"]) - 1):
        mujoco.mj_setState(scene.model, scene.data, rows["states"][t + 1], spec)
        worst = scene.objects()[:, 3]
        for _ in range(hold):
            scene.step(np.zeros(2))
            worst = np.maximum(worst, scene.objects()[:, 3])
        labels.append((worst >= TIP).astype(int).tolist())
    return labels + [[0] * len(scene.jars)]  # an episode's last step is no sample


def write_table(episodes: list[dict[str, list]], path: Path, labels: bool) -> int:
    """The steps table (README: "Datasets from elsewhere"), one row per control step; `labels`
    adds the contributor's own labels column."""
    columns = {k: [] for k in ("episode_index", "step", "robot", "action", "objects", "object_sizes", "push_height", "control_period")}
    if labels:
        columns["labels"] = [row for episode in episodes for row in episode["labels"]]
    for e, episode in enumerate(episodes):
        for t in range(len(episode["robot"])):
            columns["episode_index"].append(e)
            columns["step"].append(t)
            columns["robot"].append(episode["robot"][t].tolist())
            columns["action"].append(episode["action"][t].tolist())
            columns["objects"].append(episode["objects"][t].tolist())
            columns["object_sizes"].append(episode["sizes"])
            columns["push_height"].append(WAND_HEIGHT)
            columns["control_period"].append(TIMESTEP * SUBSTEPS)
    pq.write_table(pa.table(columns), str(path))
    return len(columns["step"])


# -- 3 and 4. fine-tuning and the closed loop --------------------------------------------


def closed_loop(barrier, seed: int, max_steps: int = 200) -> tuple[bool, bool, float]:
    """Straight to the goal, behind the filter when `barrier` is given: (safe, reached, final distance)."""
    from dcbf_zoo.runtime.envelope import EnvelopeWarning
    from dcbf_zoo.runtime.mujoco_filter import MujocoSafetyFilter

    scene = Pantry(seed)
    safety = None
    if barrier is not None:
        safety = MujocoSafetyFilter(barrier, scene.model, scene.data, end_effector="wand", objects="jar_", threads=1)
    worst = 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EnvelopeWarning)  # the published barrier's envelope is 5 cm, 20 cm, 12 cm: counted in the table's note
        for _ in range(max_steps):
            u = toward(scene.robot(), scene.goal)
            if safety is not None:
                u, _ = safety.filter(u)
            scene.step(u)
            worst = max(worst, float(scene.objects()[:, 3].max()))
            if np.linalg.norm(scene.goal - scene.robot()) < 0.01:
                break
    distance = float(np.linalg.norm(scene.goal - scene.robot()))
    return worst < TIP, distance < 0.02, distance


def dcbf(*args: str) -> str:
    """Run a `dcbf` command as a user would, echoing it quoted as a shell takes it (so the echo can
    be pasted); its output is returned."""
    print("$ " + shlex.join(["dcbf", *args]), flush=True)
    result = subprocess.run([sys.executable, "-m", "dcbf_zoo.cli", *args], capture_output=True, text=True)
    if result.returncode != 0:
        raise SystemExit(result.stderr.strip())
    print("  " + result.stdout.strip().replace("\n", "\n  "), flush=True)
    return result.stdout


def import_and_check(table: Path, dataset: Path, name: str, source: str) -> None:
    if (dataset / "manifest.json").exists():
        print(f"{dataset}: already imported; reused")
    else:
        dcbf("dataset", "import", "--steps", str(table), "--out", str(dataset), "--name", name, "--license", "cc-by-4.0", "--source", source)
    dcbf("dataset", "validate", "--dataset", str(dataset))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=120, help="recorded episodes (seeds 0, 1, ...)")
    parser.add_argument("--hold", type=int, default=10, help="control steps of the contributor's own hold labels")
    parser.add_argument("--tasks", type=int, default=16, help="closed-loop validation tasks (seeds 1000+)")
    parser.add_argument("--epochs", type=int, default=3, help="fine-tuning epochs")
    parser.add_argument("--alone", action="store_true", help="fine-tune on the imported dataset alone (not bottles-4 plus it)")
    parser.add_argument("--out", default="runs/import-example")
    args = parser.parse_args()

    import torch

    from dcbf_zoo.refinement.loop import FinetuneConfig, finetune
    from dcbf_zoo.zoo import load_barrier, publish
    from dcbf_zoo.zoo.reference import BarrierReference

    torch.set_num_threads(1)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    episodes = [record(seed, args.hold) for seed in range(args.episodes)]
    steps = write_table(episodes, out / "pantry-tilt.parquet", labels=False)
    write_table(episodes, out / "pantry-hold.parquet", labels=True)
    print(f"recorded {len(episodes)} episodes, {steps} steps, with {args.hold}-step hold labels, in {time.perf_counter() - started:.1f} s\n")

    source = "examples/import_example.py: a pantry of jars pushed by a kinematic wand"
    datasets = {"tilt": out / "pantry-tilt", "hold": out / "pantry-hold"}
    import_and_check(out / "pantry-tilt.parquet", datasets["tilt"], "pantry-tilt", source + " (labels by tilt)")
    import_and_check(out / "pantry-hold.parquet", datasets["hold"], "pantry-hold", source + f" (its own {args.hold}-step hold labels)")
    dcbf("dataset", "info", "--dataset", str(datasets["hold"]))

    barriers = {"straight, no filter": None, BARRIER: load_barrier(BARRIER)}
    for labels, dataset in datasets.items():
        mix = [str(dataset)] if args.alone else ["bottles-4", str(dataset)]
        versions = [None] if args.alone else [BarrierReference(BARRIER).dataset_version(), None]
        print(f"\nfine-tuning {BARRIER} on {' + '.join(mix)} ({args.epochs} epochs); a barrier trained from scratch on the same mix:")
        print(
            "  python recipes/train.py fit --config recipes/configs/bottles4_hold10_initial.yaml "
            f"--data.dataset=[{', '.join(mix)}] --data.version=[{', '.join(v or 'null' for v in versions)}]"
        )
        started = time.perf_counter()
        checkpoint = finetune(
            BARRIER, mix if len(mix) > 1 else mix[0], versions if len(mix) > 1 else None, FinetuneConfig(epochs=args.epochs), out / f"finetune-{labels}"
        )
        name = f"pantry-{labels}-finetuned"
        folder = publish(checkpoint, name, cards_dir=out / "cards", summary=f"{BARRIER} fine-tuned on {' + '.join(mix)}")
        print(f"fine-tuned and published in {time.perf_counter() - started:.0f} s -> {folder}")
        barriers[f"{name} ({labels} labels)"] = load_barrier(folder)

    print(f"\n| pantry tasks (seeds 1000-{999 + args.tasks}), 10 jars | safe | reached | safe & reach | mean final distance (m) | val. balanced acc. |")
    print("|---|---|---|---|---|---|")
    for name, barrier in barriers.items():
        results = [closed_loop(barrier, 1000 + k) for k in range(args.tasks)]
        safe = sum(r[0] for r in results)
        reached = sum(r[1] for r in results)
        both = sum(r[0] and r[1] for r in results)
        acc = "–" if barrier is None else f"{barrier.record.metrics.get('balanced_acc', float('nan')):.3f}"
        print(f"| {name} | {safe}/{args.tasks} | {reached}/{args.tasks} | {both}/{args.tasks} | {np.mean([r[2] for r in results]):.3f} | {acc} |")
    print(
        "\nval. balanced acc.: each card's, on the validation episodes of the data it was trained on "
        f"({BARRIER}: bottles-4; the fine-tuned ones: {'the import' if args.alone else 'bottles-4 plus the import'})."
    )


if __name__ == "__main__":
    main()
