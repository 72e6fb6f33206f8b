"""What the barrier sees of an object: its features, computed from its states and geometry.

An object's state is (x, y, z, tilt) at each step of its history, planar positions in the
object-centric frame. The paper's barrier reads exactly that (`LEGACY`). A barrier that knows
the objects (`GEOMETRY`) also reads each object's observable geometry, and expresses its state
so that it does not depend on its size: the centre's height above its resting height
(`dz` = z - height / 2: 0 upright, negative as it falls), its radius and height, and where the
pusher meets it (`push` = push height / object height). Its unseen properties (mass, friction)
stay for the history to reveal, as in the paper.

Three further inputs may be named (`EXTRA`, issue 33.3), read from geometry columns 3-5 where the
caller gives (B, 6): `mass` (log10 of the mass in kg), `extent` (how far the object's footprint
reaches from its centre along the push, the direction from the robot now to the object, m: the
lever arm a push tips it about) and `com` (its centre of mass's height over its height). A
barrier that names none of them reads the first three columns only, as before.
"""

from __future__ import annotations

from dataclasses import dataclass

LEGACY = ("x", "y", "z", "tilt")
"""The paper's features: the object's state as stored."""
GEOMETRY = ("x", "y", "dz", "tilt", "radius", "height", "push")
"""State in a size-free form plus the object's geometry and the push height relative to it."""
EXTRA = ("mass", "extent", "com")
"""Optional inputs from geometry columns 3, 4, 5: mass (kg), footprint extent along the push (m),
centre-of-mass height (m); each read as the module docstring says."""
KNOWN = ("x", "y", "z", "dz", "tilt", "radius", "height", "push", *EXTRA)
USES_GEOMETRY = frozenset({"dz", "radius", "height", "push", *EXTRA})
"""Features that need each object's geometry (radius, height, push height) at run time."""
GEOMETRY_COLUMNS = ("radius", "height", "push_height", "mass", "extent", "com_height")
"""The columns of a geometry tensor, in order: the first three always, the last three when a barrier names `EXTRA`."""


def geometry_columns(names: tuple[str, ...]) -> int:
    """How many geometry columns features `names` read: 0, 3 (radius, height, push height) or 6 (and mass, extent, com height)."""
    if set(EXTRA) & set(names):
        return 6
    return 3 if uses_geometry(names) else 0


def uses_geometry(names: tuple[str, ...]) -> bool:
    return bool(USES_GEOMETRY & set(names))


@dataclass(frozen=True)
class ObjectInputs:
    """What a barrier config's `object_features` and `frame` say the barrier needs at run time:
    one reading for every kind of config (the torch barrier's and the ONNX one's). The config
    itself holds `object_features` (a tuple of names) and `frame`; the mixin declares no fields of
    its own, and is itself a (field-less, frozen) dataclass, so that a config built on it is a pure
    dataclass to LightningCLI's parser (a plain base class made jsonargparse read `BarrierConfig` as
    a class to instantiate, and the recipe's link to `model.barrier.history` no longer parsed)."""

    @property
    def uses_geometry(self) -> bool:
        """Whether the barrier needs each object's radius, height and the push height."""
        return uses_geometry(self.object_features)

    @property
    def geometry_columns(self) -> int:
        """Columns of the geometry the barrier reads (`GEOMETRY_COLUMNS`): 0, 3, or 6 with mass, extent and com height."""
        return geometry_columns(self.object_features)

    @property
    def canonical(self) -> bool:
        """Whether the barrier reads its objects in the canonical frame (and so needs the robot's position now)."""
        return self.frame == "canonical"


def check_features(names: tuple[str, ...]) -> None:
    """Refuse unknown, repeated or frame-less feature lists, naming what is wrong."""
    unknown = [n for n in names if n not in KNOWN]
    if unknown:
        raise ValueError(f"BarrierConfig.object_features: unknown {unknown}; expected names from {KNOWN}")
    if len(set(names)) != len(names):
        raise ValueError(f"BarrierConfig.object_features={names}: a feature appears twice")
    if names[:2] != ("x", "y") or "tilt" not in names or not {"z", "dz"} & set(names):
        raise ValueError(
            f"BarrierConfig.object_features={names}: expected the planar position (x, y) first, the tilt, and the height (z or dz)"
        )


def object_features(history, geometry, names: tuple[str, ...]):
    """Features of object histories (torch tensors).

    history (B, T, 4) x, y, z, tilt; geometry (B, 3) radius, height, push height (m), or None for
    features that need none -> (B, T, F) in the order of `names`.
    """
    if tuple(names) == LEGACY:
        return history
    import torch

    if uses_geometry(names) and geometry is None:
        raise ValueError(
            f"this barrier's features {tuple(names)} use each object's geometry: pass its radius, height and the push height "
            "(SafetyFilter.step(..., sizes=(N, 2), push_height=...))"
        )
    if geometry is not None and geometry.shape[-1] < geometry_columns(names):
        raise ValueError(
            f"features {tuple(names)} read {geometry_columns(names)} geometry columns {GEOMETRY_COLUMNS[:geometry_columns(names)]}; "
            f"got {geometry.shape[-1]}"
        )
    if tuple(names) == GEOMETRY:  # the geometry barriers' layout, in fewer tensor operations (the same numbers)
        per_object = torch.stack([geometry[:, 0], geometry[:, 1], geometry[:, 2] / geometry[:, 1]], dim=-1)  # radius, height, push
        dz = history[..., 2:3] - (geometry[:, 1] / 2)[:, None, None]
        return torch.cat([history[..., :2], dz, history[..., 3:4], per_object[:, None, :].expand(-1, history.shape[1], -1)], dim=-1)
    steps = history.shape[1]
    column = lambda k: geometry[:, None, k].expand(-1, steps)  # noqa: E731 - one value per object, every step
    values = {"x": history[..., 0], "y": history[..., 1], "z": history[..., 2], "tilt": history[..., 3]}
    if geometry is not None:
        values.update(dz=history[..., 2] - column(1) / 2, radius=column(0), height=column(1), push=column(2) / column(1))
    if geometry is not None and geometry.shape[-1] >= 6:
        values.update(mass=torch.log10(column(3)), extent=column(4), com=column(5) / column(1))
    return torch.stack([values[name] for name in names], dim=-1)
