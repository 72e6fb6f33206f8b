"""`dcbf_zoo.load_barrier(reference)`: a published barrier, checked, ready for inference.

A reference is a zoo name unless it is plainly a path: a `Path`, or a string that holds a path
separator, starts with "." or "~", or is absolute. So a folder in the working directory never
shadows the zoo, and a name never walks out of it (".." is refused). A name is looked up in the
zoo's search path (`dcbf_zoo.places`), first wins: `$DCBF_ZOO_CARDS`, the user's own zoo folder
(where `dcbf publish` writes), the zoo shipped with the package; a `cards_dir` given by the
caller replaces that path.

Nothing is unpickled: weights come from safetensors, the record from its JSON metadata, the
card's front matter from YAML without aliases (`files.read_yaml`). The weights' checksum must
match the card's (or, after a rewrite killed between its two renames, the pending card's: see
`vouching_card`); the card and the record must agree on everything the runtime uses (config,
dataset, parameters, envelope, filter defaults) and on the aliases the zoo resolves to it (read
from the record, never from the card's text alone: `alias_entries`); every tensor must have the
shape and dtype (float32) the config implies, and be finite. Whatever is wrong, loading refuses with a `BarrierLoadError`
that says so.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import yaml

from dcbf_zoo.barriers import build_barrier
from dcbf_zoo.files import file_sha256, read_yaml
from dcbf_zoo.places import CARDS, describe_search, search_path, shipped_dir, user_dir
from dcbf_zoo.places import is_path as places_is_path
from dcbf_zoo.runtime.settings import Deployment, FilterConfig
from dcbf_zoo.zoo.names import NAME_RULE, is_name
from dcbf_zoo.zoo.record import CARD, METADATA_KEY, PENDING_CARD, WEIGHTS, BarrierRecord


class BarrierLoadError(ValueError):
    """A published barrier that cannot be found or read, or whose files disagree."""


def default_cards_dir() -> Path:
    """The zoo shipped with the package (a wheel's package data, or a checkout's `cards/`): the
    last folder of the search path."""
    return shipped_dir(CARDS)


def user_cards_dir() -> Path:
    """The user's own zoo folder, where `publish` writes by default and that comes before the shipped zoo."""
    return user_dir(CARDS)


def zoo_search_path(cards_dir: str | Path | None = None) -> list[Path]:
    """The folders a zoo name is looked up in, first wins; only `cards_dir` when it is given."""
    return search_path(CARDS, cards_dir)


# -- which folder a reference names ----------------------------------------------------


def is_path(reference: str | Path) -> bool:
    """Whether a reference names a folder rather than a zoo entry."""
    return places_is_path(reference)


def resolve(reference: str | Path, cards_dir: str | Path | None = None) -> Path:
    """The folder a reference names (it need not hold valid files: loading checks those)."""
    if not isinstance(reference, (str, Path)):
        raise BarrierLoadError(f"barrier reference {reference!r}: expected a zoo name or a folder path")
    text = str(reference)
    if ".." in Path(text).parts:
        raise BarrierLoadError(f"barrier reference {text!r} contains '..'; expected a zoo name or a folder path without '..'")
    if is_path(reference):
        folder = Path(text).expanduser()
        if not folder.is_dir():
            raise BarrierLoadError(f"no published barrier at {text!r}: not a folder")
        return folder
    if not is_name(text):
        raise BarrierLoadError(f"barrier reference {text!r} is not a zoo name; expected {NAME_RULE}, or a folder written as a path (e.g. './folder')")
    found = zoo_entries(cards_dir)  # the same entries `dcbf zoo` shows, so both agree on which folder a name means
    if text not in found:
        aliased = alias_entries(cards_dir)
        if text in aliased:
            return aliased[text]
        known = sorted(name for name, folder in found.items() if (folder / WEIGHTS).is_file())
        raise BarrierLoadError(f"no published barrier {text!r}: not one of {known} in {describe_search(CARDS, cards_dir)}")
    return found[text]


# -- reading and cross-checking the files ----------------------------------------------

READ_ERRORS = (OSError, ValueError, TypeError, KeyError, AttributeError, RuntimeError, yaml.YAMLError)
"""What reading a damaged folder can raise below us: files, YAML, JSON, safetensors, torch."""


@contextmanager
def refusing(folder: Path) -> Iterator[None]:
    """Turn any failure to read `folder` into a BarrierLoadError naming it: a published folder is
    outside input, and callers catch one error type."""
    from safetensors import SafetensorError

    try:
        yield
    except BarrierLoadError:
        raise
    except (*READ_ERRORS, SafetensorError) as error:
        raise BarrierLoadError(f"{folder}: cannot be read ({type(error).__name__}: {_first_line(error)})") from error


def _first_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else "no message"


def _require(path: Path) -> Path:
    if not path.is_file():
        raise BarrierLoadError(f"{path} is missing; a published barrier holds {WEIGHTS} and {CARD}")
    return path


def read_front_matter(card: Path) -> dict[str, Any]:
    """The card's YAML front matter, which must be a mapping."""
    text = _require(card).read_text()
    if not text.startswith("---\n") or "\n---" not in text[4:]:
        raise BarrierLoadError(f"{card}: no YAML front matter; expected the card to open with a '---' block")
    try:
        # no aliases: a few kilobytes of them expand to gigabytes (a "billion laughs")
        front = read_yaml(text[4 : text.index("\n---", 4)], f"{card}: its front matter")
    except ValueError as error:  # read_yaml's one line, which names the card and what it refused
        raise BarrierLoadError(str(error)) from None
    if not isinstance(front, dict):
        raise BarrierLoadError(f"{card}: its front matter is a {type(front).__name__}; expected a mapping")
    return front


def card_block(card: Path) -> dict[str, Any]:
    """The `dcbf` mapping of a card's front matter (`card`: a card file, or a barrier's folder)."""
    card = card / CARD if card.is_dir() else card
    block = read_front_matter(card).get("dcbf")
    if not isinstance(block, dict):
        raise BarrierLoadError(f"{card}: its front matter's 'dcbf' is {type(block).__name__}; expected a mapping")
    return block


def vouching_card(folder: Path, digest: str) -> dict[str, Any]:
    """The card block whose `weights_sha256` is the weights' `digest`: the card's own, or the
    pending card (`PENDING_CARD`) a rewrite leaves when it is killed between renaming the new
    weights into place and renaming their card after them (`publish.write_published`). That
    state is the new pair, complete on disk: reading it is rolling the rewrite forward."""
    card = card_block(folder)
    if card.get("weights_sha256") == digest:
        return card
    pending = folder / PENDING_CARD
    if pending.is_file() and card_block(pending).get("weights_sha256") == digest:
        return card_block(pending)
    raise BarrierLoadError(f"{folder / WEIGHTS}: checksum {digest} disagrees with the card's {card.get('weights_sha256')}")


def read_record(folder: Path) -> BarrierRecord:
    """The record in the weights' metadata."""
    from safetensors import SafetensorError, safe_open  # with torch behind it: loaded when a barrier is

    path = _require(folder / WEIGHTS)
    try:
        with safe_open(str(path), framework="pt") as handle:
            metadata = handle.metadata() or {}
    except (OSError, SafetensorError) as error:
        raise BarrierLoadError(f"{path}: not a readable safetensors file ({_first_line(error)})") from error
    if METADATA_KEY not in metadata:
        raise BarrierLoadError(f"{path}: no {METADATA_KEY} in its metadata; not a dcbf_zoo barrier")
    try:
        return BarrierRecord.from_json(metadata[METADATA_KEY])
    except (ValueError, TypeError) as error:
        raise BarrierLoadError(f"{path}: its {METADATA_KEY} cannot be read ({_first_line(error)})") from error


def _filter_defaults(folder: Path, whose: str, defaults: Any) -> dict[str, Any]:
    """`filter_defaults` as the filter reads them (a field left out: its default), checked."""
    if not isinstance(defaults, dict):
        raise BarrierLoadError(f"{folder}: {whose} filter_defaults is a {type(defaults).__name__}; expected a mapping")
    try:
        return FilterConfig.from_card(defaults).to_card(Deployment.from_card(defaults))
    except ValueError as error:
        raise BarrierLoadError(f"{folder}: {whose} filter_defaults are invalid ({error})") from error


def _canonical(value: Any) -> Any:
    """A value as JSON sees it (tuples are lists), so YAML and JSON copies compare equal."""
    return json.loads(json.dumps(value, sort_keys=True, default=str))


def _differing(card: Any, weights: Any) -> tuple[str, str]:
    """How two disagreeing values differ: the differing keys of two mappings, else the values."""
    if isinstance(card, dict) and isinstance(weights, dict):
        keys = sorted(k for k in set(card) | set(weights) if card.get(k, "<absent>") != weights.get(k, "<absent>"))
        show = lambda d: ", ".join(f"{k}={d.get(k, '<absent>')!r}" for k in keys)
        return show(card), show(weights)
    return repr(card), repr(weights)


def check_agreement(folder: Path, card: dict[str, Any], record: BarrierRecord) -> None:
    """The card's `dcbf` block and the weights' record must agree on what the runtime uses."""
    pairs = {
        "config": (card.get("config"), record.config),
        "dataset": (card.get("dataset"), record.dataset),
        "parameters": (card.get("parameters"), record.parameters),
        "envelope": (card.get("envelope", {}), record.envelope),  # the runtime adapts to and warns by it
        "aliases": (card.get("aliases", []), record.aliases),  # a card's text claims no alias its record does not
        # compared as the filter will read them: a field left out means its default on both sides
        "filter_defaults": tuple(
            _filter_defaults(folder, whose, value)
            for whose, value in (("the card's", card.get("filter_defaults", {})), ("the weights'", record.filter_defaults))
        ),
    }
    for field, (on_card, in_weights) in pairs.items():
        on_card, in_weights = _canonical(on_card), _canonical(in_weights)
        if on_card != in_weights:
            ours, theirs = _differing(on_card, in_weights)
            raise BarrierLoadError(f"{folder}: the card's {field} ({ours}) disagrees with the weights' ({theirs})")


def verified_record(folder: Path) -> BarrierRecord:
    """The weights' record, once the checksum and the card agree with it."""
    _require(folder / CARD)
    card = vouching_card(folder, file_sha256(_require(folder / WEIGHTS)))
    record = read_record(folder)
    check_agreement(folder, card, record)
    return record


def _build(folder: Path, record: BarrierRecord):
    """The barrier the record describes, holding the weights, once every tensor's shape fits."""
    from safetensors.torch import load_file

    barrier = build_barrier(record.barrier_config)  # of the kind the record names; torch loads with the first
    tensors = load_file(str(folder / WEIGHTS))
    expected = {k: tuple(v.shape) for k, v in barrier.state_dict().items()}
    found = {k: tuple(v.shape) for k, v in tensors.items()}
    if expected != found:
        differ = sorted(k for k in set(expected) | set(found) if expected.get(k) != found.get(k))
        raise BarrierLoadError(
            f"{folder / WEIGHTS}: tensors disagree with config {record.config}: "
            + ", ".join(f"{k} is {found.get(k)}, expected {expected.get(k)}" for k in differ[:4])
        )
    check_values(folder / WEIGHTS, tensors, barrier.state_dict())
    barrier.load_state_dict(tensors)
    barrier.eval()
    barrier.record = record
    return barrier


def check_values(path: Path, tensors: dict[str, Any], expected: dict[str, Any]) -> None:
    """Every tensor of the dtype its parameter has (float32) and finite. `load_state_dict` would
    convert float64, float16, int8 or bool silently into the float32 the config means, and a
    checksum only says the file is the one its card names, not that the card's author meant it."""
    import torch

    for key, tensor in tensors.items():
        if tensor.dtype != expected[key].dtype:
            raise BarrierLoadError(f"{path}: tensor {key} is {str(tensor.dtype).removeprefix('torch.')}; expected {str(expected[key].dtype).removeprefix('torch.')}")
        if tensor.is_floating_point() and not bool(torch.isfinite(tensor).all()):
            raise BarrierLoadError(f"{path}: tensor {key} holds non-finite values (NaN or infinity); expected finite weights")


def load_barrier(reference: str | Path, cards_dir: str | Path | None = None):
    """The barrier of that zoo name (or at that folder path), in eval mode, with `.record` attached."""
    folder = resolve(reference, cards_dir)
    with refusing(folder):
        record = verified_record(folder)
        if not is_path(reference) and record.name != folder.name:
            # a zoo name promises that barrier: folders renamed or files moved between them break it
            raise BarrierLoadError(f"{folder}: holds the barrier {record.name!r}; expected {folder.name!r}")
        return _build(folder, record)


# -- the zoo ---------------------------------------------------------------------------


def check_zoo(cards_dir: str | Path | None = None) -> tuple[list[BarrierRecord], dict[str, str]]:
    """Load every entry of the zoo: the records of those that load, by name, and for each that
    does not, its folder name -> why (one line)."""
    records, problems = [], {}
    for name, entry in zoo_entries(cards_dir).items():
        if not is_name(name):  # it could not be loaded by its name, so it is not in the zoo
            problems[name] = f"{entry}: the folder name is not a zoo name ({NAME_RULE})"
            continue
        try:
            records.append(load_barrier(name, entry.parent).record)
        except BarrierLoadError as error:
            problems[name] = str(error)
    return records, problems


def zoo_entries(cards_dir: str | Path | None = None) -> dict[str, Path]:
    """Every folder of the search path that holds weights or a card, by name, the first of each
    name (a barrier in the user's zoo hides the shipped one of the same name)."""
    found: dict[str, Path] = {}
    for cards in zoo_search_path(cards_dir):
        for entry in sorted(cards.glob("*")) if cards.is_dir() else []:
            if entry.name not in found and ((entry / WEIGHTS).exists() or (entry / CARD).exists()):
                found[entry.name] = entry
    return dict(sorted(found.items()))


def alias_entries(cards_dir: str | Path | None = None) -> dict[str, Path]:
    """Every alias a barrier of the search path claims, and the folder of the barrier that claims
    it: the first zoo folder that has a claim wins, so a user's own zoo can point `recommended`
    elsewhere; two claims in one zoo folder are refused. A name always comes before an alias of
    the same spelling.

    A claim is the weights' record's `aliases`, read as loading reads it (`verified_record`): the
    card's text alone claims nothing, a card whose aliases disagree with its record's is refused
    by `check_agreement` and so claims nothing either, and after a rewrite killed between its
    renames the claim is the pair's that loads (`vouching_card`), so resolving an alias, the
    two-claims check and loading by name read one state. Barriers that cannot be read claim nothing."""
    found: dict[str, Path] = {}
    for cards in zoo_search_path(cards_dir):
        mine: dict[str, Path] = {}
        for entry in sorted(cards.glob("*")) if cards.is_dir() else []:
            for alias in _claims(entry):
                if alias in mine:
                    raise BarrierLoadError(f"{cards}: both {mine[alias].name!r} and {entry.name!r} claim the alias {alias!r}; expected one card per alias")
                mine[alias] = entry
        for alias, entry in mine.items():
            found.setdefault(alias, entry)
    return found


def _claims(entry: Path) -> list[str]:
    """The aliases the barrier in `entry` claims: its verified record's (exact names: BarrierRecord
    checks its own), none if it would not load by its folder's name."""
    if not ((entry / WEIGHTS).is_file() and is_name(entry.name)):
        return []
    try:
        with refusing(entry):
            record = verified_record(entry)
    except BarrierLoadError:
        return []
    return record.aliases if record.name == entry.name else []


def list_barriers(cards_dir: str | Path | None = None) -> list[BarrierRecord]:
    """Every published barrier that loads and is what its folder's name says, by name (`check_zoo`
    says what is wrong with the others)."""
    return check_zoo(cards_dir)[0]
