"""The clutter world: scene sampling, the MuJoCo model, tasks and the episode runner."""

from dcbf_zoo.sim.config import SceneConfig, SceneConfigError, friction_coefficient
from dcbf_zoo.sim.episode import SAFETY_THRESHOLD_DEG, EpisodeRecord, EpisodeResult, run_episode
from dcbf_zoo.sim.scene import SceneSpec, place_discs, sample_scene, scene_mjcf
from dcbf_zoo.sim.tasks import REACH_TOLERANCE, Task, make_episode, sample_task
from dcbf_zoo.sim.world import ActionError, ClutterWorld, clip_action, tilt_from_quat

__all__ = [
    "REACH_TOLERANCE",
    "SAFETY_THRESHOLD_DEG",
    "ActionError",
    "ClutterWorld",
    "EpisodeRecord",
    "EpisodeResult",
    "SceneConfig",
    "SceneConfigError",
    "SceneSpec",
    "Task",
    "clip_action",
    "friction_coefficient",
    "make_episode",
    "place_discs",
    "run_episode",
    "sample_scene",
    "sample_task",
    "scene_mjcf",
    "tilt_from_quat",
]
