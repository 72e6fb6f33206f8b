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
FRAME_WIDTH = 3
"""Numbers a canonical frame keeps per object: cos and sin of the reference direction, the soft sign."""


def check_frame(frame: str) -> None:
    if frame not in FRAMES:
        raise ValueError(f"BarrierConfig.frame={frame!r}: expected one of {FRAMES}")


def canonical_frame(history, reference):
    """The frame of each object: history (B, T, F) with planar positions (the first two features)
    relative to the object's oldest position, reference (B, 2) the robot now in the same
    coordinates -> (B, 3) cos and sin of the reference direction and the mirror's soft sign.
    A robot exactly at the origin (never, in contact physics) takes the direction +x."""
    import torch

    norm = torch.linalg.vector_norm(reference, dim=-1, keepdim=True)
    fallback = torch.zeros_like(reference)
    fallback[:, 0] = 1.0
    unit = torch.where(norm > 1e-9, reference / norm.clamp_min(1e-9), fallback)
    cos, sin = unit[:, 0], unit[:, 1]
    lateral = (cos[:, None] * history[..., 1] - sin[:, None] * history[..., 0]).mean(dim=1)
    sign = lateral / torch.sqrt(lateral * lateral + LATERAL_SCALE**2)
    return torch.stack([cos, sin, sign], dim=-1)


def planar_in_frame(xy, frame):
    """Planar vectors in their object's canonical frame: xy (B, 2) or (B, K, 2), frame (B, 3) ->
    (B, 3) or (B, K, 3): along the reference direction, |across|, across * soft sign."""
    import torch

    cos, sin, sign = frame[:, 0], frame[:, 1], frame[:, 2]
    if xy.dim() == 3:
        cos, sin, sign = cos[:, None], sin[:, None], sign[:, None]
    along = cos * xy[..., 0] + sin * xy[..., 1]
    across = cos * xy[..., 1] - sin * xy[..., 0]
    return torch.stack([along, across.abs(), across * sign], dim=-1)
