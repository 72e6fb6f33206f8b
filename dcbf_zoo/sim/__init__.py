"""The clutter world: scene sampling, the MuJoCo model and seeded tasks (episodes run in `dcbf_zoo.rollout`)."""

from dcbf_zoo.sim.config import SceneConfig, SceneConfigError, friction_coefficient
from dcbf_zoo.sim.scene import SceneSpec, place_discs, sample_scene, scene_mjcf
from dcbf_zoo.sim.tasks import REACH_TOLERANCE, SAFETY_THRESHOLD_DEG, Task, default_max_steps, make_episode, sample_task, turn_episode
from dcbf_zoo.sim.world import ActionError, ClutterWorld, clip_action, tilt_from_quat

__all__ = [
    "REACH_TOLERANCE",
    "SAFETY_THRESHOLD_DEG",
    "ActionError",
    "ClutterWorld",
    "SceneConfig",
    "SceneConfigError",
    "SceneSpec",
    "Task",
    "clip_action",
    "default_max_steps",
    "friction_coefficient",
    "make_episode",
    "place_discs",
    "sample_scene",
    "sample_task",
    "scene_mjcf",
    "tilt_from_quat",
    "turn_episode",
]
