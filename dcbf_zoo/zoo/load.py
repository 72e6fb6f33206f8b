"""`dcbf_zoo.load_barrier(name_or_path)`: a published barrier, checked, ready for inference.

Nothing is unpickled: weights come from safetensors, the record from its JSON metadata. The
weights' checksum must match the card's, the card's config the weights' metadata, and every
tensor the shape the config implies; otherwise loading refuses with the reason.
"""

from __future__ import annotations

import json
import os
from pathlib import Path

import yaml

from dcbf_zoo.files import file_sha256
from dcbf_zoo.zoo.record import CARD, METADATA_KEY, WEIGHTS, BarrierRecord


class BarrierLoadError(ValueError):
    """A published barrier whose files disagree, or that cannot be found."""


def default_cards_dir() -> Path:
    """$DCBF_ZOO_CARDS, else the repository's `cards/` beside the package."""
    env = os.environ.get("DCBF_ZOO_CARDS")
    return Path(env) if env else Path(__file__).resolve().parents[2] / "cards"


def resolve(name_or_path: str | Path, cards_dir: str | Path | None = None) -> Path:
    path = Path(name_or_path)
    if (path / WEIGHTS).is_file():
        return path
    folder = Path(cards_dir) if cards_dir else default_cards_dir()
    if (folder / str(name_or_path) / WEIGHTS).is_file():
        return folder / str(name_or_path)
    known = sorted(p.name for p in folder.glob("*") if (p / WEIGHTS).is_file()) if folder.is_dir() else []
    raise BarrierLoadError(f"no published barrier {str(name_or_path)!r}: not a folder with {WEIGHTS}, nor one of {known} in {folder}")


def read_front_matter(card: Path) -> dict:
    text = card.read_text()
    if not text.startswith("---\n") or "\n---" not in text[4:]:
        raise BarrierLoadError(f"{card}: no YAML front matter")
    return yaml.safe_load(text[4 : text.index("\n---", 4)])


def read_record(folder: Path) -> BarrierRecord:
    from safetensors import safe_open  # with torch behind it: loaded when a barrier is

    with safe_open(str(folder / WEIGHTS), framework="pt") as handle:
        metadata = handle.metadata() or {}
    if METADATA_KEY not in metadata:
        raise BarrierLoadError(f"{folder / WEIGHTS}: no {METADATA_KEY} in its metadata; not a dcbf_zoo barrier")
    return BarrierRecord.from_json(metadata[METADATA_KEY])


def load_barrier(name_or_path: str | Path, cards_dir: str | Path | None = None):
    """The barrier named in `cards/` (or at a folder path), in eval mode, with `.record` attached."""
    from safetensors.torch import load_file

    from dcbf_zoo.barriers.modeling_dcbf import DenseContactBarrier  # torch: loaded with the first barrier

    folder = resolve(name_or_path, cards_dir)
    card = read_front_matter(folder / CARD).get("dcbf", {})
    digest = file_sha256(folder / WEIGHTS)
    if card.get("weights_sha256") != digest:
        raise BarrierLoadError(f"{folder / WEIGHTS}: checksum {digest} disagrees with the card's {card.get('weights_sha256')}")
    record = read_record(folder)
    if json.dumps(card.get("config"), sort_keys=True) != json.dumps(record.config, sort_keys=True):
        raise BarrierLoadError(f"{folder}: the card's config {card.get('config')} disagrees with the weights' {record.config}")
    barrier = DenseContactBarrier(record.barrier_config)
    tensors = load_file(str(folder / WEIGHTS))
    expected = {k: tuple(v.shape) for k, v in barrier.state_dict().items()}
    found = {k: tuple(v.shape) for k, v in tensors.items()}
    if expected != found:
        differ = sorted(k for k in set(expected) | set(found) if expected.get(k) != found.get(k))
        raise BarrierLoadError(
            f"{folder / WEIGHTS}: tensors disagree with config {record.config}: "
            + ", ".join(f"{k} is {found.get(k)}, expected {expected.get(k)}" for k in differ[:4])
        )
    barrier.load_state_dict(tensors)
    barrier.eval()
    barrier.record = record
    return barrier


def list_barriers(cards_dir: str | Path | None = None) -> list[BarrierRecord]:
    """Every published barrier's record, by name."""
    folder = Path(cards_dir) if cards_dir else default_cards_dir()
    return [read_record(p) for p in sorted(folder.glob("*")) if (p / WEIGHTS).is_file()]
