"""Rollouts: a controller run through a seeded task, and the stand-still look-ahead after a move."""

from dcbf_zoo.rollout.episode import STALL_MOTION, STALL_WINDOW, EpisodeRecord, EpisodeResult, run_episode
from dcbf_zoo.rollout.hold import hold_labels, hold_peaks

__all__ = ["STALL_MOTION", "STALL_WINDOW", "EpisodeRecord", "EpisodeResult", "hold_labels", "hold_peaks", "run_episode"]
