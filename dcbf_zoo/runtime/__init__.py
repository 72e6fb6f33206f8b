"""The runtime: a published barrier as a safety filter, on our scenes, any MuJoCo model, or Gymnasium."""

from dcbf_zoo.runtime.candidates import candidate_actions, choose
from dcbf_zoo.runtime.envelope import EnvelopeError, EnvelopeWarning
from dcbf_zoo.runtime.envelope_watch import InputWarning
from dcbf_zoo.runtime.filter import SafetyFilter
from dcbf_zoo.runtime.perception import Perception, PerceptionConfig
from dcbf_zoo.runtime.settings import Deployment, FilterConfig
from dcbf_zoo.runtime.wrappers import FilteredController, SafetyFilterWrapper

__all__ = [
    "Deployment",
    "EnvelopeError",
    "EnvelopeWarning",
    "FilterConfig",
    "FilteredController",
    "InputWarning",
    "Perception",
    "PerceptionConfig",
    "SafetyFilter",
    "SafetyFilterWrapper",
    "candidate_actions",
    "choose",
]
