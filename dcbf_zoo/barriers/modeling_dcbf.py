"""DenseContactBarrier: the learned object-centric barrier B (paper Sec. IV, V-B).

B >= 0 means safe. The runtime needs two halves: `encode` a batch of histories once, then
`score` many robot positions against each encoding (the history encoding does not depend on
the candidate action). Input normalisation statistics are buffers, so they travel with the
weights; `fit_normalisation` sets them from training data.
"""

from __future__ import annotations

import torch
from torch import nn
from torch.nn import functional as F

from dcbf_zoo.barriers._registry import DEFAULT_TYPE, register_barrier
from dcbf_zoo.barriers.configuration_dcbf import BarrierConfig
from dcbf_zoo.barriers.features import object_features
from dcbf_zoo.barriers.frames import FRAME_WIDTH, canonical_planar, planar_in_frame


def mlp(sizes: list[int], final_activation: bool) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if i < len(sizes) - 2 or final_activation:
            layers.append(nn.SiLU())
    return nn.Sequential(*layers)


def _run(layers: nn.Sequential, x: torch.Tensor, start: int = 0) -> torch.Tensor:
    """An MLP of `mlp` from its layer `start` on: the functions its modules' forwards call, without
    each module's call machinery (a step of the filter runs a dozen of them; the same numbers)."""
    for layer in list(layers)[start:]:
        x = F.linear(x, layer.weight, layer.bias) if isinstance(layer, nn.Linear) else F.silu(x)
    return x


def _lstm_last(lstm: nn.LSTM, x: torch.Tensor) -> torch.Tensor:
    """The final hidden states (layers, B, H) of a batch-first LSTM over x (B, T, F) from zero state:
    the kernel nn.LSTM.forward calls, with the arguments it passes."""
    zeros = torch.zeros(lstm.num_layers, x.shape[0], lstm.hidden_size, dtype=x.dtype, device=x.device)
    _, h, _ = torch.lstm(x, (zeros, zeros), lstm._flat_weights, lstm.bias, lstm.num_layers, 0.0, False, False, True)
    return h


@register_barrier(DEFAULT_TYPE, config=BarrierConfig)
class DenseContactBarrier(nn.Module):
    def __init__(self, config: BarrierConfig) -> None:
        super().__init__()
        self.config = config
        # the canonical frame reads each planar (x, y) as (along, |across|, across * sign): one more input
        extra = 1 if config.canonical else 0
        n_obj, n_rob = len(config.object_features) + extra, len(config.robot_features) + extra
        self.register_buffer("object_mean", torch.zeros(n_obj))
        self.register_buffer("object_std", torch.ones(n_obj))
        self.register_buffer("robot_mean", torch.zeros(n_rob))
        self.register_buffer("robot_std", torch.ones(n_rob))
        self.history_encoder = nn.LSTM(n_obj, config.lstm_hidden, num_layers=config.lstm_layers, batch_first=True)
        self.robot_encoder = mlp([n_rob, *config.robot_hidden], final_activation=True)
        self.head = mlp([config.lstm_hidden + config.robot_hidden[-1], *config.head_hidden, 1], final_activation=False)

    def features(self, history: torch.Tensor, geometry: torch.Tensor | None = None, reference: torch.Tensor | None = None):
        """(B, T, 4) states and (B, 3) radius, height, push height -> (B, T, F) the features the
        config names (`barriers.features`; the paper's need no geometry), and each object's frame:
        None in the translate frame; in the canonical frame, given the robot now `reference` (B, 2),
        the planar position becomes three columns and the frame is its (B, 2, 3) map."""
        values = object_features(history, geometry, self.config.object_features)
        if not self.config.canonical:
            return values, None
        if reference is None:
            raise ValueError("this barrier reads objects in the canonical frame: pass the robot's position now as `reference` (B, 2), object-centric")
        planar, frame = canonical_planar(values[..., :2], reference)
        return torch.cat([planar, values[..., 2:]], dim=-1), frame

    def robot_inputs(self, robot: torch.Tensor, frame: torch.Tensor | None) -> torch.Tensor:
        """Robot positions (B, 2) or (B, C, 2) as the robot encoder reads them (in the object's frame)."""
        return robot if frame is None else planar_in_frame(robot, frame)

    @torch.no_grad()
    def fit_normalisation(
        self, history: torch.Tensor, robot: torch.Tensor, geometry: torch.Tensor | None = None, reference: torch.Tensor | None = None
    ) -> None:
        """Set the input statistics from training samples: history (B, T, 4), robot (B, 2),
        geometry (B, 3), reference (B, 2) (the robot now, for the canonical frame)."""
        history, frame = self.features(history, geometry, reference)
        robot = self.robot_inputs(robot, frame)
        flat = history.reshape(-1, history.shape[-1]).double()
        self.object_mean.copy_(flat.mean(0).float())
        self.object_std.copy_(flat.std(0).clamp_min(1e-6).float())
        self.robot_mean.copy_(robot.double().mean(0).float())
        self.robot_std.copy_(robot.double().std(0).clamp_min(1e-6).float())

    def encode(self, history: torch.Tensor, geometry: torch.Tensor | None = None, reference: torch.Tensor | None = None) -> torch.Tensor:
        """(B, T, 4) object-centric histories (and (B, 3) geometry, for a barrier that uses it; (B,
        2) the robot now, for the canonical frame) -> (B, lstm_hidden) encodings, with the frame
        appended (B, lstm_hidden + 6) in the canonical frame."""
        values, frame = self.features(history, geometry, reference)
        x = (values - self.object_mean) / self.object_std
        if self.training or torch.is_grad_enabled():
            _, (h, _) = self.history_encoder(x)
        else:  # inference: the LSTM's own kernel without nn.LSTM's per-call checks (the same numbers)
            h = _lstm_last(self.history_encoder, x)
        return h[-1] if frame is None else torch.cat([h[-1], frame.flatten(1)], dim=-1)

    def score(self, encoding: torch.Tensor, robot: torch.Tensor) -> torch.Tensor:
        """Barrier values of robot positions against encodings.

        encoding (B, E) with robot (B, 2) -> (B,); or encoding (B, E) with robot (B, C, 2) ->
        (B, C): C candidate robot positions scored against each history.
        """
        frame = None
        if self.config.canonical:
            encoding, frame = encoding[:, :-FRAME_WIDTH], encoding[:, -FRAME_WIDTH:].reshape(-1, 2, 3)
        r = _run(self.robot_encoder, (self.robot_inputs(robot, frame) - self.robot_mean) / self.robot_std)
        # The fusion MLP's first layer acts on [encoding, r]; split it so the encoding's share is
        # computed once per history rather than once per candidate.
        first = self.head[0]
        width = encoding.shape[-1]
        from_history = F.linear(encoding, first.weight[:, :width])
        if robot.dim() == 3:
            from_history = from_history.unsqueeze(1)
        hidden = F.linear(r, first.weight[:, width:], first.bias) + from_history
        return _run(self.head, hidden, start=1).squeeze(-1)

    def forward(
        self, robot: torch.Tensor, history: torch.Tensor, geometry: torch.Tensor | None = None, reference: torch.Tensor | None = None
    ) -> torch.Tensor:
        """B(r, O): robot (B, 2), history (B, T, 4), geometry (B, 3) or None, reference (B, 2) the
        robot now (canonical frame) or None -> (B,)."""
        return self.score(self.encode(history, geometry, reference), robot)

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
