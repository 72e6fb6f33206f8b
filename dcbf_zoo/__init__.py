"""dcbf_zoo: Dense Contact Barrier Functions for safe pushing through clutter.

Importing the package is cheap: it registers the Gymnasium environment ``dcbf/Clutter-v0``
(by entry-point string, so MuJoCo is loaded only when the environment is made) and nothing
heavier.
"""

__version__ = "0.1.0"

from dcbf_zoo.envs.registration import register_envs as _register_envs

_register_envs()
