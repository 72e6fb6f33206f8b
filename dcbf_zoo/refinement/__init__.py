"""Refinement: re-simulating near-boundary states with the safest control, as dataset deltas."""

from dcbf_zoo.refinement.round import MODES, RefineConfig, refine, resimulate, select_samples

__all__ = ["MODES", "RefineConfig", "refine", "resimulate", "select_samples"]
