"""Registers the package's Gymnasium environments under the ``dcbf/`` namespace."""

CLUTTER_ENV_ID = "dcbf/Clutter-v0"
PANDA_CLUTTER_ENV_ID = "dcbf/PandaClutter-v0"


def register_envs() -> None:
    """Register ``dcbf/Clutter-v0`` and ``dcbf/PandaClutter-v0`` once; a second call is a no-op."""
    try:
        import gymnasium
    except ImportError:  # gymnasium is a dependency, but keep `import dcbf_zoo` working without it
        return
    if CLUTTER_ENV_ID not in gymnasium.registry:
        gymnasium.register(id=CLUTTER_ENV_ID, entry_point="dcbf_zoo.envs.clutter:ClutterEnv")
    if PANDA_CLUTTER_ENV_ID not in gymnasium.registry:
        gymnasium.register(id=PANDA_CLUTTER_ENV_ID, entry_point="dcbf_zoo.envs.panda_clutter:PandaClutterEnv")
