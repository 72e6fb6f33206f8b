"""Record an episode of the package's world as a steps file the replay example reads.

    python native/examples/record_episode.py OUT.csv [--objects 40] [--seed 0] [--steps 150] [--barrier recommended]

Do Nothing walks the robot through a scene of `--objects` bottles behind the Python filter (its
moves applied); each step's robot, nominal move, object states, sizes and push height are written in
the .csv format of `dcbf explain --steps` (`evaluation.recorded_steps`).
"""

from __future__ import annotations

import argparse

import numpy as np

import dcbf_zoo
from dcbf_zoo.control import DoNothing
from dcbf_zoo.evaluation.recorded_steps import RecordedSteps, write_recorded
from dcbf_zoo.rollout import run_episode
from dcbf_zoo.runtime import FilteredController, SafetyFilter
from dcbf_zoo.sim import SceneConfig


class Recorder:
    """The Python filter, keeping every step's inputs."""

    def __init__(self, barrier) -> None:
        self.safety = SafetyFilter(barrier)
        self.rows: list[tuple] = []

    def reset(self) -> None:
        self.safety.reset()

    def step(self, robot, objects, u_nom, time=None, sizes=None, push_height=None):
        self.rows.append((np.array(robot, float), np.array(u_nom, float), np.array(objects, float), sizes, push_height))
        return self.safety.step(robot, objects, u_nom, time=time, sizes=sizes, push_height=push_height)


def record(out: str, objects: int, seed: int, steps: int, barrier: str) -> RecordedSteps:
    recorder = Recorder(dcbf_zoo.load_barrier(barrier))
    run_episode(SceneConfig(n_objects=objects), seed=seed, controller=FilteredController(DoNothing(), recorder), max_steps=steps, record_states=False)
    robot, nominal, states, sizes, push = zip(*recorder.rows)
    period = recorder.safety.envelope.control_period
    recorded = RecordedSteps(robot=np.array(robot), nominal=np.array(nominal), objects=np.array(states), time=np.arange(len(robot)) * period,
                             control_period=period, sizes=np.asarray(sizes[0], float), push_height=float(push[0]))
    write_recorded(out, recorded)
    return recorded


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out")
    parser.add_argument("--objects", type=int, default=40)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=150)
    parser.add_argument("--barrier", default="recommended")
    args = parser.parse_args()
    recorded = record(args.out, args.objects, args.seed, args.steps, args.barrier)
    print(f"wrote {args.out}: {len(recorded.robot)} steps of {recorded.objects.shape[1]} objects")
