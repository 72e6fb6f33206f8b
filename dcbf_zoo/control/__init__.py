"""Baseline controllers. Each maps an observation dict (robot, goal, objects) to a planar action."""

from dcbf_zoo.control.base import Controller, Observation, step_towards
from dcbf_zoo.control.baselines import APFConfig, ArtificialPotentialField, BackStepping, DoNothing, make_controller

__all__ = [
    "APFConfig",
    "ArtificialPotentialField",
    "BackStepping",
    "Controller",
    "DoNothing",
    "Observation",
    "make_controller",
    "step_towards",
]
