"""Control steps per second of `dcbf/Clutter-v0` against a bare `mj_step` loop on the same model.

For each bottle count the env (as `gymnasium.make` returns it, wrappers included) runs Do
Nothing for STEPS control steps from the task start. The bare loop restores the same start
state and replays the same physics with nothing else: per MuJoCo substep, one write of the
pusher's waypoint (precomputed) and one `mujoco.mj_step`. The ratio is thus what the env's
Python costs on top of the simulation (action checks, observations, info). The two are timed
alternately, REPEATS times, and their medians compared, so that machine noise hits both alike.

    python benchmarks/sim_throughput.py [--repeats 5] [--steps 100]
"""

from __future__ import annotations

import argparse
import statistics
import time

import gymnasium as gym
import mujoco
import numpy as np

import dcbf_zoo  # noqa: F401  (registers dcbf/Clutter-v0)
from dcbf_zoo.control.base import step_towards


def time_env(env, seed: int, steps: int) -> tuple[float, list[tuple[float, float]], np.ndarray]:
    """Seconds for `steps` env steps; the pusher's waypoint at every MuJoCo substep; final qpos."""
    obs, _ = env.reset(seed=seed)
    moves = []
    started = time.perf_counter()
    for _ in range(steps):
        robot = obs["robot"]
        obs, _, _, _, info = env.step(step_towards(robot, obs["goal"], 0.01))
        moves.append((robot, info["applied_action"]))
    elapsed = time.perf_counter() - started
    n = env.unwrapped.config.substeps
    # The same float arithmetic as ClutterWorld.step, so the bare loop replays identical physics.
    waypoints = [
        (float(r[0]) + (k / n) * float(u[0]), float(r[1]) + (k / n) * float(u[1])) for r, u in moves for k in range(1, n + 1)
    ]
    return elapsed, waypoints, env.unwrapped.world.data.qpos.copy()


def time_bare(model, data, state, waypoints: list[tuple[float, float]]) -> float:
    mujoco.mj_setState(model, data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    mocap = data.mocap_pos[0]
    started = time.perf_counter()
    for wx, wy in waypoints:
        mocap[0] = wx
        mocap[1] = wy
        mujoco.mj_step(model, data)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--steps", type=int, default=100)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    print(f"{'bottles':>7} {'env steps/s':>12} {'bare steps/s':>13} {'ratio':>6}")
    for n in (4, 10, 20, 40):
        env = gym.make("dcbf/Clutter-v0", n_objects=n)
        env_times, bare_times = [], []
        for _ in range(args.repeats):
            elapsed, waypoints, final_qpos = time_env(env, args.seed, args.steps)
            env_times.append(elapsed)
            env.reset(seed=args.seed)
            world = env.unwrapped.world
            data = mujoco.MjData(world.model)
            bare_times.append(time_bare(world.model, data, world.get_state(), waypoints))
            if not np.array_equal(data.qpos, final_qpos):
                raise RuntimeError("the bare loop did not replay the env's physics exactly; the ratio would be meaningless")
        env_rate = args.steps / statistics.median(env_times)
        bare_rate = args.steps / statistics.median(bare_times)
        print(f"{n:>7} {env_rate:>12.1f} {bare_rate:>13.1f} {env_rate / bare_rate:>6.3f}")


if __name__ == "__main__":
    np.set_printoptions(precision=3)
    main()
