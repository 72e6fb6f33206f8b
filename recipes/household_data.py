"""Collect the household training data (issue 33.3): light, small and thin objects, boxes of any
aspect, pushed at 3-12 cm, as one dataset of several parts (a part per scene family and push height).

`dcbf collect` takes a family's push height as the family states it; the household data needs
each family at several push heights, so this script builds the scene configs itself (the same
`SceneConfig`s, `ee_height` changed) and hands each to `dcbf_zoo.data.collect`, one part each,
in order, with seed `seed + k` for the k-th part. Objects come only from LIBERO packs 2 and 3
(the training packs, `families.HOUSEHOLD`) and from generated kinds; packs 1, 4 and 5 stay held out.

    python recipes/household_data.py --out runs/household --episodes 100 --objects 7 --area 0.6 0.6 --workers 2
    python recipes/household_data.py --out datasets/household-sample --episodes 2 \
        --regenerate "python recipes/household_data.py --out runs/household --episodes 100 --objects 7 --area 0.6 0.6 --seed 0"
"""

from __future__ import annotations

import argparse
import time

from dcbf_zoo.data.collect import CollectRequest, collect
from dcbf_zoo.sim.config import ObjectKind, SceneConfig
from dcbf_zoo.sim.families import family

LIGHT_SMALL = ObjectKind(radius=(0.015, 0.03), height=(0.04, 0.12), mass=(0.01, 0.2))
"""Generated: spice jars, small cans, a thin cup: 1.5-3 cm radius, 4-12 cm tall, 10-200 g."""
LIGHT_TALL = ObjectKind(radius=(0.025, 0.045), height=(0.12, 0.25), mass=(0.05, 0.6))
"""Generated: empty and half-full bottles: 2.5-4.5 cm radius, 12-25 cm tall, 50-600 g."""
SQUAT = ObjectKind(radius=(0.03, 0.06), height=(0.05, 0.10), mass=(0.05, 1.0))
"""Generated: tubs, tins and jars about as wide as tall: 3-6 cm radius, 5-10 cm tall, 50 g-1 kg."""

PARTS: tuple[tuple[str, float, dict], ...] = (
    ("household", 0.03, {}),
    ("household", 0.05, {}),
    ("household", 0.08, {}),
    ("household", 0.12, {}),
    ("household-dense", 0.05, {"n_objects": 10, "area": (0.9, 0.6)}),
    ("household-dense", 0.08, {"n_objects": 10, "area": (0.9, 0.6)}),
    ("bottles", 0.03, {"kinds": (LIGHT_SMALL, SQUAT)}),
    ("bottles", 0.06, {"kinds": (LIGHT_SMALL, SQUAT, LIGHT_TALL)}),
    ("bottles", 0.10, {"kinds": (LIGHT_TALL,)}),
)
"""(family, push height m, fields changed): the parts, in the order they are collected."""


def part_configs(n_objects: int, area: tuple[float, float]) -> list[SceneConfig]:
    """The scene config of every part, with `n_objects` and `area` unless the part states its own."""
    return [family(name, **{"n_objects": n_objects, "area": area, "ee_height": push, **fields}) for name, push, fields in PARTS]


def card_info(command: str, regenerate: str | None) -> dict:
    """What the dataset card says regenerates the data: this command, or for a sample the full one."""
    if regenerate is None:
        return {"regenerate": command}
    return {"regenerate": regenerate, "regenerate_label": "This is a sample; the full dataset comes from:"}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="the dataset folder to write (new, or one to add these parts to)")
    parser.add_argument("--episodes", type=int, default=40, help="episodes per part")
    parser.add_argument("--objects", type=int, default=7, help="objects per scene (the dense parts have their own)")
    parser.add_argument("--area", type=float, nargs=2, default=(0.6, 0.6))
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--seed", type=int, default=0, help="seed of the first part; the k-th uses seed + k (keep below 10000)")
    parser.add_argument("--regenerate", help="for a sample's card: the command that makes the full dataset (default: this one)")
    args = parser.parse_args()
    command = f"python recipes/household_data.py --out {args.out} --episodes {args.episodes} --objects {args.objects} --area {args.area[0]:g} {args.area[1]:g} --seed {args.seed}"
    for k, config in enumerate(part_configs(args.objects, tuple(args.area))):
        start = time.time()
        request = CollectRequest(scene=config.to_dict(), episodes=args.episodes, seed=args.seed + k)
        entry = collect(args.out, request, workers=args.workers, progress=False, command=command, info=card_info(command, args.regenerate))
        c = entry["counts"]
        print(
            f"part {k + 1}/{len(PARTS)} {entry['id']} {PARTS[k][0]} push {config.ee_height:g} m: {c['episodes']} episodes, "
            f"{c['transitions']} transitions, {c['unsafe']} unsafe, {time.time() - start:.0f} s",
            flush=True,
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
