"""The filter's settings in two types: what a barrier's card fixes (`FilterConfig`: the evaluated
objects, the candidate grid, the margin and the choice rules) and what a deployment picks
(`Deployment`: what runs the barrier and how, which changes how fast a step is taken, never what it
decides). `settings(card, **overrides)` makes both from a card's `filter_defaults` and a caller's
keywords, each keyword going to the type that has it."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

from dcbf_zoo.configs import at_least, check_fields, from_known_fields, positive
from dcbf_zoo.runtime.candidates import FALLBACKS, TIES


@dataclass(frozen=True)
class FilterConfig:
    """What a barrier's card fixes; `SafetyFilter` takes the card's `filter_defaults` for any not given."""

    radius: float = positive(0.3)
    """Objects whose centre is within this of the robot are evaluated, m."""
    motion_tolerance: float = positive(0.002)
    """Objects that moved farther than this within their history are evaluated too, m."""
    tilt_tolerance_deg: float = positive(1.0)
    """... or whose tilt changed by more than this within their history, degrees."""
    candidates: int = 64
    """Size of the candidate grid (directions x lengths) scored when u_nom is rejected."""
    lengths: int = at_least(1, 4)
    """Step lengths in the grid, evenly spaced up to max_step; directions = candidates / lengths."""
    max_step: float = positive(0.01)
    """Longest action, m."""
    margin: float = 0.0
    """An action is safe when B_global(f(r, u)) >= margin. 0 is the paper's test; a small positive
    margin (of the order of the robustness margin sigma) refuses the moves the barrier calls safe
    by a hair, where its errors lie."""
    lead: float = 0.0
    """The filter judges a move u by where r + (1 + lead) u would put the robot. 0 is the paper's
    f(r, u) = r + u, right for the kinematic sphere of the zoo's data and for the Panda as shipped.
    A robot that meets an object more stiffly than that sphere (a mocap body, which sinks ~10 mm
    into a bottle it slides at full speed) is further into the object for the same move; a lead
    judges the move nearer where the barrier's data would have had the sphere. Measured on the
    Panda made stiff (contact torques fed forward in full): lead 0.5 took it from 69 to 74 of 80
    validation tasks safely to the goal (`benchmarks/rates.py panda-lead --contact-feedforward 1`)."""
    control_period: float | None = None
    """Seconds between calls of `step`. None: measured from the `time` each step is given, or,
    without one, taken to be the barrier's own (its card's envelope)."""
    strict: bool = False
    """Raise `EnvelopeError` when used outside the barrier's envelope, instead of warning once per episode."""
    ties: str = "barrier"
    """Two safe candidates equally near u_nom: the one of larger B (`barrier`), or the first in the
    grid (`grid`, the rule of cards that do not name one) (`runtime.candidates.TIES`)."""
    fallback: str = "no-retreat"
    """When no candidate meets the margin: the safest move that ends no farther from where u_nom
    would take the robot than standing still (`no-retreat`), or the safest of all (`safest`, the
    paper's and the rule of cards that do not name one) (`runtime.candidates.FALLBACKS`)."""
    hold_missing: float = 0.2
    """Seconds an object missing from the observation (a row of NaN) is carried forward at its last
    seen state; missing longer, it is unknown, and the robot may not move nearer to where it was last
    seen (`runtime.tracks`). 0.2 s is five steps of the zoo's 40 ms: a brief occlusion is bridged,
    a long one is not guessed through."""
    smooth_resting: bool = True
    """Under measured noise, the barrier reads an object at rest along the straight line fitted to
    its window, and a moving one as observed (`runtime.estimate`); False reads every object as
    observed. Exact states are never smoothed."""

    def __post_init__(self) -> None:
        if not (isinstance(self.margin, (int, float)) and math.isfinite(self.margin) and self.margin >= 0):
            raise ValueError(f"FilterConfig.margin={self.margin!r}: expected a non-negative number")
        if not (isinstance(self.lead, (int, float)) and math.isfinite(self.lead) and 0 <= self.lead <= 5):
            raise ValueError(f"FilterConfig.lead={self.lead!r}: expected a number in [0, 5] (a fraction of the move)")
        check_fields(self)  # the fields' own rules: radius, tolerances, lengths, max_step
        if not (isinstance(self.candidates, int) and self.candidates >= self.lengths and self.candidates % self.lengths == 0):
            raise ValueError(f"FilterConfig.candidates={self.candidates!r}: expected a multiple of lengths={self.lengths}")
        period = self.control_period
        if period is not None and not (isinstance(period, (int, float)) and math.isfinite(period) and 1e-4 <= period <= 10):
            raise ValueError(f"FilterConfig.control_period={period!r}: expected None or seconds in [0.0001, 10]")
        if not isinstance(self.strict, bool):
            raise ValueError(f"FilterConfig.strict={self.strict!r}: expected True or False")
        if self.ties not in TIES:
            raise ValueError(f"FilterConfig.ties={self.ties!r}: expected one of {TIES}")
        if self.fallback not in FALLBACKS:
            raise ValueError(f"FilterConfig.fallback={self.fallback!r}: expected one of {FALLBACKS}")
        hold = self.hold_missing
        if not (isinstance(hold, (int, float)) and not isinstance(hold, bool) and math.isfinite(hold) and 0 <= hold <= 60):
            raise ValueError(f"FilterConfig.hold_missing={hold!r}: expected seconds in [0, 60]")
        if not isinstance(self.smooth_resting, bool):
            raise ValueError(f"FilterConfig.smooth_resting={self.smooth_resting!r}: expected True or False")

    @classmethod
    def from_card(cls, defaults: dict[str, Any], **overrides: Any) -> FilterConfig:
        """The settings a card's `filter_defaults` hold, with `overrides` (unknown override names
        refused). A card that names no choice rules was published under the paper's (`CARD_RULES`)."""
        known = {f.name for f in fields(cls)}
        return from_known_fields(cls, {**CARD_RULES, **{k: v for k, v in defaults.items() if k in known}, **overrides})

    def to_card(self, deployment: Deployment | None = None) -> dict[str, Any]:
        """A card's `filter_defaults`: every setting here, and the `threads` of `deployment` (the
        default one unless given) that a deployment of the card takes unless told otherwise."""
        card = {}
        for name, value in asdict(self).items():
            card[name] = value
            if name == "lead":  # where cards have always held it
                card["threads"] = (deployment or Deployment()).threads
        return card


@dataclass(frozen=True)
class Deployment:
    """What a deployment picks: how the barrier is run, not what the filter decides. Cards store
    none of it but `threads` (`FilterConfig.to_card`)."""

    threads: int = 1
    """Torch threads for the barrier's inference, set for each step and restored after. At the
    filter's batch sizes more threads gain little on idle cores, and with a core busy they cost
    stalls: at N = 40 on two cores one thread's 95th-percentile step is about a third of two's
    (`python benchmarks/latency.py filter --busy-core`)."""
    backend: str = "torch"
    """What runs the barrier: `torch`, or `onnxruntime` (its encode and score ONNX graphs, on `threads`
    threads; `pip install "dcbf_zoo[onnx]"`), or `native` (the C++ library of `native/`, one thread,
    built by `make setup` where there is a compiler: `runtime.native`). A deployment choice: cards do not store it."""
    scoring: str = "nearest-first"
    """How a refused u's candidates are scored: `nearest-first`, in batches nearest u until the choice
    is settled (`BATCHES`), or `all`, u alone and then every candidate (u among them) in one call, the
    step as it was before issue 26, float for float on torch. The same choice but where two moves' B
    are equal to float error; a deployment choice, not stored in cards."""
    keep_still: bool = True
    """Keep the encodings of objects at rest from step to step (`barriers.scoring`); False encodes
    every evaluated object every step. A deployment choice, not stored in cards."""
    traced: bool = True
    """torch: run each step's encode and score as the barrier's frozen TorchScript graphs, traced at the
    first step and checked to give the modules' numbers to the bit (`barriers.torch_graphs`; a barrier
    that will not trace runs its modules); False calls the modules from Python. The same numbers, in
    less time; a deployment choice, not stored in cards."""

    def __post_init__(self) -> None:
        if not (isinstance(self.threads, int) and not isinstance(self.threads, bool) and self.threads >= 1):
            raise ValueError(f"Deployment.threads={self.threads!r}: expected an integer >= 1")
        if self.backend not in BACKENDS:
            raise ValueError(f"Deployment.backend={self.backend!r}: expected one of {BACKENDS}")
        if self.scoring not in SCORING:
            raise ValueError(f"Deployment.scoring={self.scoring!r}: expected one of {SCORING}")
        for name in ("keep_still", "traced"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"Deployment.{name}={getattr(self, name)!r}: expected True or False")

    @classmethod
    def from_card(cls, defaults: dict[str, Any], **overrides: Any) -> Deployment:
        """The deployment `overrides` name (unknown names refused), taking the card's `threads` unless given."""
        card = {k: defaults[k] for k in CARD_DEPLOYMENT if k in defaults}
        return from_known_fields(cls, {**card, **overrides})


def settings(defaults: dict[str, Any] | None, **overrides: Any) -> tuple[FilterConfig, Deployment]:
    """The filter's settings from a card's `filter_defaults` (None: a barrier without a card, every
    default), each override given to the type that has it; a name neither has is refused."""
    deployed = {f.name for f in fields(Deployment)}
    mine = {k: v for k, v in overrides.items() if k in deployed}
    card = {k: v for k, v in overrides.items() if k not in deployed}
    config = FilterConfig.from_card(defaults, **card) if defaults is not None else from_known_fields(FilterConfig, card)
    return config, Deployment.from_card(defaults or {}, **mine)


BACKENDS = ("torch", "onnxruntime", "native")
SCORING = ("nearest-first", "all")
DEPLOYMENT = ("backend", "scoring", "keep_still", "traced", "threads")
"""The settings that change how fast a step is taken, not what it decides (`Deployment`)."""
CARD_DEPLOYMENT = ("threads",)
"""The deployment's settings a card records, as the default of a deployment of it."""
CARD_RULES = {"ties": "grid", "fallback": "safest"}
"""The choice rules of a card whose `filter_defaults` name none: the zoo's first cards were measured
under them, and keep behaving as they were measured."""
