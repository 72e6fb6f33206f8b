"""The scene families at 40 objects (task seed 10000), rendered: `python docs/families/make_picture.py`."""

from pathlib import Path

import numpy as np
from PIL import Image

from dcbf_zoo.evaluation.closed_loop import scene_for
from dcbf_zoo.sim import ClutterWorld
from dcbf_zoo.sim.render import WorldRenderer
from dcbf_zoo.sim.tasks import make_episode

FAMILIES = ("bottles", "thin-tall", "short-jars", "mixed", "shelf", "clusters")

panels = []
for name in FAMILIES:
    config = scene_for(40, family_name=name)
    spec, task = make_episode(config, 10_000)
    world = ClutterWorld(spec, config)
    world.reset(task.start)
    panels.append(WorldRenderer(world, width=360, height=270, task=task).render())
rows = [np.concatenate(panels[k : k + 3], axis=1) for k in (0, 3)]
Image.fromarray(np.concatenate(rows, axis=0)).save(Path(__file__).with_name("families.png"))
print("wrote", Path(__file__).with_name("families.png"), "panels:", ", ".join(FAMILIES))
