"""Pictures of the clutter world: the env's rgb_array mode, Gymnasium's RecordVideo on it, tipped
bottles drawn red, and EGL chosen by itself on a machine without a display."""

import os
import subprocess
import sys

import gymnasium as gym
import imageio.v2 as imageio
import mujoco
import numpy as np
import pytest
from gymnasium.wrappers import RecordVideo

import dcbf_zoo  # noqa: F401  (registers the env, chooses the GL backend)
from dcbf_zoo.display import choose_gl_backend, headless
from dcbf_zoo.envs.clutter import ClutterEnv
from dcbf_zoo.sim import ClutterWorld, SceneConfig, SceneSpec
from dcbf_zoo.sim.render import TIPPED, WorldRenderer, tilt_colours


def reddish(picture: np.ndarray) -> int:
    """How many pixels are strongly red (the tipped colour under any of the scene's lights)."""
    r, g, b = (picture[..., i].astype(int) for i in range(3))
    return int(np.sum((r > 120) & (r > 2.5 * g) & (r > 2.5 * b)))


def test_rgb_array_frames_show_the_robot_moving():
    env = gym.make("dcbf/Clutter-v0", n_objects=4, render_mode="rgb_array", width=160, height=120)
    assert "rgb_array" in env.metadata["render_modes"] and env.metadata["render_fps"] == 25
    obs, _ = env.reset(seed=0)
    first = env.render()
    assert first.shape == (120, 160, 3) and first.dtype == np.uint8
    for _ in range(10):
        obs, *_ = env.step(np.clip(obs["goal"] - obs["robot"], -0.01, 0.01))
    later = env.render()
    assert np.mean(np.any(first != later, axis=2)) > 0.001  # the robot moved 10 cm across the picture
    env.close()


def test_a_tipped_bottle_is_drawn_red_and_an_upright_one_is_not():
    config = SceneConfig(n_objects=1)
    world = ClutterWorld(SceneSpec.uniform([[0.0, 0.0]], config), config)
    world.reset(np.array([-0.5, 0.0]))
    with WorldRenderer(world, 160, 120) as renderer:
        upright = renderer.render()
        world.data.qpos[3:7] = (np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0)  # 90 deg about x: lying down
        world.data.qpos[2] = config.bottle_radius
        mujoco.mj_forward(world.model, world.data)
        lying = renderer.render()
    assert reddish(upright) == 0 and reddish(lying) > 100
    assert np.allclose(tilt_colours(np.array([0.0, 20.0]))[1], TIPPED)


def test_record_video_writes_every_step_of_an_episode(tmp_path):
    env = RecordVideo(
        gym.make("dcbf/Clutter-v0", n_objects=4, render_mode="rgb_array", max_steps=12, width=160, height=120),
        str(tmp_path / "videos"), disable_logger=True,
    )
    obs, _ = env.reset(seed=1)
    steps = 0
    while True:
        obs, _, terminated, truncated, _ = env.step(np.clip(obs["goal"] - obs["robot"], -0.01, 0.01))
        steps += 1
        if terminated or truncated:
            break
    recorded = len(env.recorded_frames)
    env.close()
    (video,) = (tmp_path / "videos").glob("*.mp4")
    decoded = [frame for frame in imageio.get_reader(video)]
    assert recorded == steps + 1  # the reset's picture and one per step
    assert steps <= len(decoded) <= steps + 1 and decoded[0].shape == (120, 160, 3)  # moviepy may drop the last on encoding
    assert np.abs(decoded[0].astype(int) - decoded[-1].astype(int)).mean() > 0.05


def test_bad_render_modes_are_refused():
    with pytest.raises(ValueError, match="render_mode='video'"):
        ClutterEnv(render_mode="video")
    if headless():
        with pytest.raises(ValueError, match="needs a display"):
            ClutterEnv(render_mode="human")


def test_a_headless_machine_gets_egl_unless_the_user_chose(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")
    monkeypatch.delenv("MUJOCO_GL", raising=False)
    assert choose_gl_backend() == "egl"
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    assert choose_gl_backend() == "osmesa"
    monkeypatch.setenv("DISPLAY", ":0")
    monkeypatch.delenv("MUJOCO_GL")
    assert choose_gl_backend() is None


@pytest.mark.skipif(not headless(), reason="the check is of a machine without a display; this one has one")
def test_rendering_works_headless_even_when_mujoco_was_imported_first():
    environment = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM")}
    script = (
        "import mujoco, numpy as np\n"  # mujoco first: it has chosen GLFW, which needs a display
        "import gymnasium as gym, dcbf_zoo\n"
        "env = gym.make('dcbf/Clutter-v0', n_objects=2, render_mode='rgb_array', width=64, height=48)\n"
        "env.reset(seed=0)\n"
        "print(env.render().shape)\n"
    )
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=environment, timeout=120)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "(48, 64, 3)"
