"""Regenerate the golden outputs of the shipped barrier, and of the filter built on it, on stored inputs.

    python tests/golden/make_golden.py [--barrier bottles4-initial]

Inputs are 256 windows cut from datasets/bottles-4 (a fixed seed) and a 16-candidate grid of
robot positions around each; outputs are B for each (window, candidate). Rerun it only when a
barrier is republished on purpose: the test compares against these files.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import save_file

import dcbf_zoo
from dcbf_zoo.data import TransitionConfig, build_transitions

HERE = Path(__file__).resolve().parent
REPO = HERE.parents[1]


def golden_inputs(history: int) -> dict[str, torch.Tensor]:
    transitions = build_transitions(dcbf_zoo.open_dataset(REPO / "datasets" / "bottles-4"), TransitionConfig(history=history))
    rows = np.random.default_rng(0).choice(len(transitions), size=256, replace=False)
    w = transitions.windows(np.sort(rows))
    offsets = np.stack(np.meshgrid(np.linspace(-0.01, 0.01, 4), np.linspace(-0.01, 0.01, 4)), -1).reshape(-1, 2)
    candidates = w["robot"][:, None, :] + offsets[None].astype(np.float32)
    return {"history": torch.from_numpy(w["history"]), "robot": torch.from_numpy(w["robot"]), "candidates": torch.from_numpy(candidates)}


def golden_outputs(barrier, inputs: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    with torch.no_grad():
        encoding = barrier.encode(inputs["history"])
        return {"b": barrier.score(encoding, inputs["robot"]), "b_candidates": barrier.score(encoding, inputs["candidates"])}


def filter_episode(barrier) -> dict[str, torch.Tensor]:
    """A seeded 10-bottle episode run by Do Nothing behind the filter: per step the filter's
    inputs (robot, objects, nominal action) and outputs (safe action, B_global, flags)."""
    from dcbf_zoo.control import DoNothing
    from dcbf_zoo.runtime import FilteredController, SafetyFilter
    from dcbf_zoo.sim import SceneConfig
    from dcbf_zoo.rollout import run_episode

    controller = FilteredController(DoNothing(), SafetyFilter(barrier))
    _, record = run_episode(SceneConfig(n_objects=10), seed=7, controller=controller, record_states=False)
    replay = SafetyFilter(barrier)
    nominal = DoNothing()
    outputs = {"u_safe": [], "b_global": [], "nominal_kept": [], "fallback": []}
    for t in range(len(record.actions)):
        observation = {"robot": record.robot[t], "goal": record.task.goal, "objects": record.objects[t]}
        u, info = replay.step(record.robot[t], record.objects[t], nominal.act(observation))
        outputs["u_safe"].append(u)
        outputs["b_global"].append(min(info["b_global"], 1e9))
        outputs["nominal_kept"].append(info["nominal_kept"])
        outputs["fallback"].append(info["fallback"])
    goal = np.repeat(record.task.goal[None], len(record.actions), axis=0)
    return {
        "robot": torch.from_numpy(record.robot[:-1].copy()),
        "objects": torch.from_numpy(record.objects[:-1].copy()),
        "goal": torch.from_numpy(goal),
        "u_safe": torch.from_numpy(np.array(outputs["u_safe"])),
        "b_global": torch.tensor(outputs["b_global"], dtype=torch.float64),
        "nominal_kept": torch.tensor(outputs["nominal_kept"]),
        "fallback": torch.tensor(outputs["fallback"]),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--barrier", default="bottles4-initial")
    args = parser.parse_args()
    torch.set_num_threads(1)  # the test replays on one thread: near-tied candidates then resolve alike
    barrier = dcbf_zoo.load_barrier(args.barrier)
    inputs = golden_inputs(barrier.config.history)
    out = HERE / f"{args.barrier}.safetensors"
    save_file({**inputs, **golden_outputs(barrier, inputs)}, str(out), metadata={"barrier": args.barrier})
    out.chmod(0o644)
    print(f"wrote {out}")
    out = HERE / f"filter-{args.barrier}.safetensors"
    save_file(filter_episode(barrier), str(out), metadata={"barrier": args.barrier, "episode": "10 bottles, seed 7"})
    out.chmod(0o644)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
