"""A hand-written barrier with the learned one's interface, for exact filter tests."""

from __future__ import annotations

import torch

from dcbf_zoo.barriers import BarrierConfig


class DiscBarrier(torch.nn.Module):
    """B = |r - o| - clearance, o the object's position at the newest history step (object-centric
    coordinates), so a robot position is unsafe within `clearance` of any evaluated object."""

    def __init__(self, clearance: float = 0.1, history: int = 4, nan: bool = False) -> None:
        super().__init__()
        self.config = BarrierConfig(history=history)
        self.clearance = clearance
        self.nan = nan
        self.encode_calls = 0
        self.score_shapes: list[tuple[int, ...]] = []

    def encode(self, history: torch.Tensor) -> torch.Tensor:
        self.encode_calls += 1
        return history[:, -1, :2]

    def score(self, encoding: torch.Tensor, robot: torch.Tensor) -> torch.Tensor:
        self.score_shapes.append(tuple(robot.shape))
        e = encoding if robot.dim() == 2 else encoding.unsqueeze(1)
        b = torch.linalg.norm(robot - e, dim=-1) - self.clearance
        return torch.full_like(b, float("nan")) if self.nan else b
