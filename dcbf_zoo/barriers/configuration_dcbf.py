"""Configuration of a Dense Contact Barrier: sizes and input layout, checked on creation."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass
from typing import Any

from dcbf_zoo.barriers._registry import DEFAULT_TYPE
from dcbf_zoo.barriers.features import LEGACY, ObjectInputs, check_features
from dcbf_zoo.barriers.frames import check_frame
from dcbf_zoo.configs import from_known_fields

OBJECT_FEATURES = LEGACY
ROBOT_FEATURES = ("x", "y")


@dataclass(frozen=True)
class BarrierConfig(ObjectInputs):
    """B(r_i^{t+1}, O_i^t): an LSTM over the object's history, an MLP over the robot position,
    fused by an MLP into one scalar (paper Sec. V-B). Positions are object-centric."""

    history: int = 10
    """T, object states per history window (oldest first)."""
    object_features: tuple[str, ...] = OBJECT_FEATURES
    """What the history encoder reads of each object at each step (`barriers.features`): the
    paper's state (x, y, z, tilt), or with geometry `GEOMETRY` (x, y, dz, tilt, radius, height, push)."""
    robot_features: tuple[str, ...] = ROBOT_FEATURES
    """Layout of the robot state."""
    lstm_hidden: int = 64
    """Width of the LSTM that encodes the history."""
    lstm_layers: int = 1
    robot_hidden: tuple[int, ...] = (64, 64)
    """Hidden widths of the robot-state MLP (its last width is its output)."""
    head_hidden: tuple[int, ...] = (128, 64)
    """Hidden widths of the fusion MLP before the scalar output."""
    frame: str = "translate"
    """How each object's history and the robot are placed (`barriers.frames`): `translate`, the
    paper's (positions relative to the object's oldest one), or `canonical`, also turned to the
    direction of the robot and freed of mirror images, so that B does not depend on heading."""
    type: str = DEFAULT_TYPE
    """The barrier kind (`barriers._registry`): this config is always the paper's LSTM barrier."""

    def __post_init__(self) -> None:
        if self.type != DEFAULT_TYPE:
            raise ValueError(f"BarrierConfig.type={self.type!r}: this config is the kind {DEFAULT_TYPE!r}; build other kinds from their own config")
        object.__setattr__(self, "object_features", tuple(self.object_features))
        object.__setattr__(self, "robot_features", tuple(self.robot_features))
        object.__setattr__(self, "robot_hidden", tuple(int(v) for v in self.robot_hidden))
        object.__setattr__(self, "head_hidden", tuple(int(v) for v in self.head_hidden))
        if not (isinstance(self.history, int) and 1 <= self.history <= 1000):
            raise ValueError(f"BarrierConfig.history={self.history!r}: expected an integer in [1, 1000]")
        check_features(self.object_features)
        check_frame(self.frame)
        if self.robot_features != ROBOT_FEATURES:
            raise ValueError(f"BarrierConfig.robot_features={self.robot_features}: this version reads {ROBOT_FEATURES}")
        for name in ("lstm_hidden", "lstm_layers"):
            value = getattr(self, name)
            if not (isinstance(value, int) and 1 <= value <= 4096):
                raise ValueError(f"BarrierConfig.{name}={value!r}: expected an integer in [1, 4096]")
        for name in ("robot_hidden", "head_hidden"):
            value = getattr(self, name)
            if not value or any(v < 1 or v > 4096 for v in value):
                raise ValueError(f"BarrierConfig.{name}={value!r}: expected one or more widths in [1, 4096]")

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain types; without `type` and `frame` at their defaults, which a dict
        leaves out (so records written before kinds and frames had names read, and are written
        back, as they were)."""
        defaults = {"type": DEFAULT_TYPE, "frame": "translate"}
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items() if defaults.get(k, object()) != v}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    @classmethod
    def from_dict(cls, values: dict[str, Any]) -> BarrierConfig:
        return from_known_fields(cls, values, ValueError)
