"""dcbf_zoo: Dense Contact Barrier Functions for safe pushing through clutter.

Importing the package is cheap: it registers the Gymnasium environment ``dcbf/Clutter-v0``
(by entry-point string, so MuJoCo is loaded only when the environment is made) and nothing
heavier. On a machine without a display it sets ``MUJOCO_GL=egl`` (unless set) before anything
imports MuJoCo, so that offscreen rendering works (``dcbf_zoo.display``).
"""

from dcbf_zoo.display import choose_gl_backend as _choose_gl_backend

_choose_gl_backend()

from dcbf_zoo._version import __version__  # noqa: E402  (after the GL choice: nothing below may import mujoco first)
from dcbf_zoo.envs.registration import register_envs as _register_envs  # noqa: E402

_register_envs()

_LAZY = {
    "open_dataset": ("dcbf_zoo.data.dataset", "open_dataset"),
    "load_barrier": ("dcbf_zoo.zoo.load", "load_barrier"),
    "SafetyFilter": ("dcbf_zoo.runtime.filter", "SafetyFilter"),
    "FilterConfig": ("dcbf_zoo.runtime.filter", "FilterConfig"),
    "MujocoSafetyFilter": ("dcbf_zoo.runtime.mujoco_filter", "MujocoSafetyFilter"),
    "SafetyFilterWrapper": ("dcbf_zoo.runtime.wrappers", "SafetyFilterWrapper"),
    "PhysicsOracleFilter": ("dcbf_zoo.runtime.oracle", "PhysicsOracleFilter"),
    "Perception": ("dcbf_zoo.runtime.perception", "Perception"),
    "PerceptionConfig": ("dcbf_zoo.runtime.perception", "PerceptionConfig"),
}


def __getattr__(name: str):
    # Heavy pieces (zarr, mujoco, torch) load on first use, not at `import dcbf_zoo`.
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        return getattr(importlib.import_module(module), attr)
    raise AttributeError(f"module 'dcbf_zoo' has no attribute {name!r}")


__all__ = sorted(_LAZY)
