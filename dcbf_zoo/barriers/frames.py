"""Object frames: how an object's history and the robot are placed before the barrier reads them.

`translate` (the paper's, Sec. V-B): every planar position minus the object's planar position at
the oldest step of its window. B then still depends on the direction the robot travels in.

`canonical` (DESIGN §5c): translate, then turn so that the *reference direction*, from the
object's origin to where the robot is now (before the move being judged), points along +x. What
is left of a planar vector is how far it lies along that direction and across it. A mirror image
of the scene flips every "across" coordinate; the barrier reads each across value `a` as |a| and
a * s, where s = m / sqrt(m^2 + LATERAL_SCALE^2) is a soft sign of the object's mean lateral
displacement m over its window. Under a mirror both a and s change sign, so |a| and a * s do not;
under a turn nothing changes at all. So B is unchanged by any turn about the vertical or any
mirror, by construction, up to float error (the tilt is already a magnitude). The sign is soft so
that an object at rest (m = 0) or jittering by a few millimetres of perception noise does not
flip its frame from step to step: its across coordinates then enter by magnitude only, which is
all a mirror-symmetric situation can tell.

The frame depends on the robot's position now, not on the move, so it is computed once per
object per step, with the history's encoding, and every candidate move is scored in it.
"""

from __future__ import annotations

FRAMES = ("translate", "canonical")
"""The frames a barrier can name (`BarrierConfig.frame`)."""
LATERAL_SCALE = 0.005
"""m: a mean lateral displacement well above this fixes the mirror; one well below it (an object at
rest, or jittering under 5 mm of noise) leaves only magnitudes across the reference direction."""
FRAME_WIDTH = 6
"""Numbers a canonical frame keeps per object (the (2, 3) map of `canonical_planar`, flattened)."""


def check_frame(frame: str) -> None:
    if frame not in FRAMES:
        raise ValueError(f"BarrierConfig.frame={frame!r}: expected one of {FRAMES}")


def canonical_planar(xy, reference):
    """Each object's history put in its canonical frame, and the frame itself.

    xy (B, T, 2) planar positions relative to the object's oldest one, reference (B, 2) the robot
    now in the same coordinates -> planar (B, T, 3) along, |across|, across * soft sign, and the
    frame as the linear map (B, 2, 3) that takes any planar vector of that object's coordinates
    to (along, across, across * sign) (`planar_in_frame` applies it to candidate positions). A
    robot exactly at the origin (never, in contact physics) gives a zero frame."""
    import torch
    from torch.nn import functional as F

    unit = F.normalize(reference, dim=-1, eps=1e-12)
    cos, sin = unit[:, 0], unit[:, 1]
    rotation = torch.stack([cos, -sin, sin, cos], dim=-1).view(-1, 2, 2)  # columns: along, across
    turned = torch.matmul(xy, rotation)
    lateral = turned[..., 1].mean(dim=1)
    sign = (lateral * torch.rsqrt(lateral * lateral + LATERAL_SCALE**2))[:, None, None]
    across = turned[..., 1:]
    planar = torch.cat([turned[..., :1], across.abs(), across * sign], dim=-1)
    return planar, torch.cat([rotation, rotation[..., 1:] * sign], dim=-1)


def planar_in_frame(xy, matrix):
    """Planar vectors in their object's canonical frame: xy (B, 2) or (B, K, 2), matrix (B, 2, 3)
    (`canonical_planar`) -> (B, 3) or (B, K, 3): along the reference direction, |across|, across * sign."""
    import torch

    out = torch.matmul(xy.unsqueeze(1), matrix).squeeze(1) if xy.dim() == 2 else torch.matmul(xy, matrix)
    return torch.cat([out[..., :1], out[..., 1:2].abs(), out[..., 2:]], dim=-1)
