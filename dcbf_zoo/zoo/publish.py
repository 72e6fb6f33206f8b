"""`dcbf publish --checkpoint CHECKPOINT --barrier NAME`: a Lightning checkpoint becomes a published barrier.

The checkpoint is read with `torch.load(weights_only=True)` (no arbitrary objects) and must come
from a whole fit (no fast_dev_run, every batch of every epoch), the barrier is re-measured on
its validation split, and `NAME/model.safetensors` and `NAME/README.md` are written from one
`BarrierRecord`, each to a temporary file first, into the user's own zoo folder unless another
`cards_dir` is given (`dcbf_zoo.places`: that folder comes before the shipped zoo, so the new
barrier loads by its name at once). Every refusal is a `PublishError` of
one line that says what was wrong and what was expected.
"""

from __future__ import annotations

import os
import shutil
from dataclasses import replace
from pathlib import Path
from typing import Any

from dcbf_zoo._version import __version__, stack_versions
from dcbf_zoo.data.dataset import open_dataset
from dcbf_zoo.data.format import DatasetError
from dcbf_zoo.files import atomic_write_text, crash_point, file_sha256
from dcbf_zoo.places import SHIPPED
from dcbf_zoo.runtime.envelope import Envelope
from dcbf_zoo.runtime.filter import FilterConfig
from dcbf_zoo.training.checkpoints import barrier_from_checkpoint, module_from_checkpoint, public, read_checkpoint
from dcbf_zoo.zoo.load import BarrierLoadError, card_block, load_barrier, resolve, user_cards_dir
from dcbf_zoo.zoo.names import NAME_RULE, alias_problem, is_name
from dcbf_zoo.zoo.record import CARD, PENDING_CARD, WEIGHTS, BarrierRecord

FULL = 1.0
"""Lightning's limit_train_batches / limit_val_batches for "every batch"."""


class PublishError(ValueError):
    """A checkpoint, name or setting that publish refuses."""


def _one_line(error: BaseException) -> str:
    text = str(error).strip()
    return text.splitlines()[0] if text else type(error).__name__


def read_publishable(checkpoint_path: str | Path) -> dict[str, Any]:
    """The checkpoint, if it is one of BarrierModule's and records the data it was fitted on."""
    expected = "expected a Lightning checkpoint written by recipes/train.py"
    try:
        checkpoint = read_checkpoint(checkpoint_path)
    except ValueError as error:  # read_checkpoint's own refusal, which names the file
        raise PublishError(f"{_one_line(error)}; {expected}") from error
    except Exception as error:  # torch.load raises many types (unpickling, zip, OS); each is one refusal
        raise PublishError(f"{checkpoint_path}: cannot be read ({type(error).__name__}: {_one_line(error)}); {expected}") from error
    dataset = checkpoint["dcbf"].get("data", {}).get("dataset") if isinstance(checkpoint["dcbf"], dict) else None
    if not isinstance(dataset, dict):
        raise PublishError(f"{checkpoint_path}: records no training dataset; expected a checkpoint of a fit with BarrierDataModule")
    return checkpoint


def check_full_fit(checkpoint: dict[str, Any], path: str | Path) -> None:
    """Refuse checkpoints of debugging runs: a card's numbers must come from a whole fit."""
    fit = checkpoint["dcbf"].get("fit")
    if not isinstance(fit, dict):
        raise PublishError(f"{path}: records no fit settings (saved outside trainer.fit, or by an older dcbf_zoo); expected a checkpoint of a full fit")
    if fit.get("fast_dev_run"):
        raise PublishError(f"{path}: saved by a fit with fast_dev_run={fit['fast_dev_run']!r}; expected a full fit (fast_dev_run off)")
    if fit.get("sanity_checking"):
        raise PublishError(f"{path}: saved during the sanity check before training; expected a checkpoint saved by the fit itself")
    for key in ("limit_train_batches", "limit_val_batches"):
        value = fit.get(key)
        # Lightning reads the int 1 as one batch and the float 1.0 as every batch
        if not (isinstance(value, float) and value == FULL):
            raise PublishError(f"{path}: fitted with {key}={value!r}; expected a full fit ({key}={FULL}, every batch)")


def validate_checkpoint(checkpoint: dict[str, Any]) -> dict[str, float]:
    """Re-measure the checkpoint's barrier on the validation split of the data it was trained on."""
    import lightning as L

    from dcbf_zoo.training.datamodule import BarrierDataModule  # lightning: loaded when publishing

    module, data_hp = module_from_checkpoint(checkpoint)
    sources = trained_on(checkpoint)
    data_hp["version"] = sources[0]["version"] if len(sources) == 1 else [r["version"] for r in sources]
    datamodule = BarrierDataModule(**data_hp)
    trainer = L.Trainer(accelerator="cpu", devices=1, logger=False, enable_progress_bar=False, enable_model_summary=False)
    datamodule.setup("validate")
    for recorded, found in zip(sources, datamodule.dataset_refs):
        if found["checksum"] != recorded["checksum"]:
            raise PublishError(
                f"dataset {recorded['path']} version {recorded['version']} now has checksum {found['checksum']}; "
                f"expected {recorded['checksum']}, the data the barrier was trained on"
            )
    (metrics,) = trainer.validate(module, datamodule=datamodule, verbose=False)
    return {k.removeprefix("val/"): float(v) for k, v in metrics.items()}


def remeasure(checkpoint: dict[str, Any], path: str | Path) -> dict[str, float]:
    """`validate_checkpoint`, its failures as one-line refusals."""
    try:
        return validate_checkpoint(checkpoint)
    except PublishError:
        raise
    except (DatasetError, OSError, ValueError, KeyError) as error:
        where = checkpoint.get("datamodule_hyper_parameters", {}).get("dataset")  # where the data module reads
        version = checkpoint["dcbf"]["data"]["dataset"].get("version")
        raise PublishError(
            f"{path}: cannot be re-measured on {where}@{version} ({type(error).__name__}: {_one_line(error)}); "
            "expected the dataset it was trained on, readable where the checkpoint says"
        ) from error


def trained_on(checkpoint: dict[str, Any]) -> list[dict[str, Any]]:
    """Every dataset (name, path, version, checksum) a checkpoint was trained on, in order."""
    data = checkpoint["dcbf"]["data"]
    return list(data.get("datasets") or [data["dataset"]])


def training_envelope(checkpoint: dict[str, Any]) -> dict[str, Any]:
    """The envelope of the data a checkpoint was trained on (the versions it records)."""
    where = checkpoint["datamodule_hyper_parameters"]["dataset"]
    paths = [where] if isinstance(where, str) else list(where)
    versions = [open_dataset(path, r["version"]) for path, r in zip(paths, trained_on(checkpoint))]
    envelope = Envelope.of_datasets(versions).to_dict()
    seen = checkpoint["dcbf"]["data"].get("perception")  # the noise and delay its batches were shown (training.augment)
    if seen:
        envelope.update(noise_pos=seen["noise_pos"], noise_tilt_deg=seen["noise_tilt_deg"], delay_steps=seen["delay_steps"])
    return envelope


def _filter_defaults(margin: Any) -> dict[str, Any]:
    try:
        return FilterConfig(margin=float(margin)).to_card()
    except (TypeError, ValueError) as error:
        raise PublishError(f"margin {margin!r}: expected a non-negative number ({_one_line(error)})") from error


def publish(
    checkpoint_path: str | Path,
    name: str,
    cards_dir: str | Path | None = None,
    command: str | None = None,
    summary: str = "",
    limitations: list[str] | None = None,
    extra_training: dict[str, Any] | None = None,
    results: list[dict[str, Any]] | None = None,
    figures: list[dict[str, str]] | None = None,
    margin: float = 0.0,
    aliases: list[str] | None = None,
) -> Path:
    """Write `cards_dir/name/` (default: the user's own zoo folder) from a checkpoint and return the
    folder. `aliases`: short names the zoo also resolves to it (`recommended`)."""
    if not is_name(name):
        raise PublishError(f"barrier name {name!r} is not a zoo name; expected {NAME_RULE}")
    filter_defaults = _filter_defaults(margin)  # before the checkpoint: a bad setting costs no re-measuring
    problem = alias_problem(name, list(aliases or []))
    if problem:
        raise PublishError(problem)
    checkpoint = read_publishable(checkpoint_path)
    check_full_fit(checkpoint, checkpoint_path)
    barrier = barrier_from_checkpoint(checkpoint)
    config = barrier.config
    metrics = remeasure(checkpoint, checkpoint_path)
    data = checkpoint["dcbf"]["data"]
    hyper = public(checkpoint["hyper_parameters"])
    training = {
        "command": command or f"python recipes/train.py fit --config <config>  # then: dcbf publish --checkpoint <ckpt> --barrier {name}",
        "hyperparameters": hyper,
        "data_hyperparameters": public(checkpoint["datamodule_hyper_parameters"]),
        "transitions": data["transitions"],
        "epochs": int(checkpoint["epoch"]) + 1,
        "train_samples": data["train_samples"],
        "val_samples": data["val_samples"],
        **_throughput(checkpoint["dcbf"].get("throughput", {})),
        **(extra_training or {}),
    }
    record = BarrierRecord(
        name=name,
        config=config.to_dict(),
        dataset={k: data["dataset"][k] for k in ("name", "path", "version", "checksum")},
        datasets=[{k: r[k] for k in ("name", "path", "version", "checksum")} for r in data.get("datasets", [])],
        training=training,
        metrics=metrics,
        parameters=sum(p.numel() for p in barrier.parameters()),
        code_version=__version__,
        summary=summary,
        limitations=list(limitations or []),
        results=list(results or []),
        figures=list(figures or []),
        filter_defaults=filter_defaults,
        envelope=training_envelope(checkpoint),
        versions=checkpoint["dcbf"].get("versions") or stack_versions(),
        aliases=list(aliases or []),
    )
    return write_published(barrier, record, Path(cards_dir or user_cards_dir()) / name)


def _throughput(values: dict[str, Any]) -> dict[str, Any]:
    """Training wall time and samples per second (one process, training epochs only)."""
    seconds, samples = values.get("train_seconds", 0.0), values.get("train_samples", 0)
    if not seconds:
        return {}
    return {"wall_time_s": round(seconds, 1), "samples_per_s": round(samples / seconds)}


def rewrite_record(name: str, cards_dir: str | Path | None = None, **changes: Any) -> Path:
    """Rewrite a published barrier's card and metadata with some record fields changed (weights unchanged)."""
    barrier = load_barrier(name, cards_dir)
    folder = resolve(name, cards_dir)
    try:  # before anything is written: the record checks its own name and aliases
        record = replace(barrier.record, **changes)
    except ValueError as error:
        raise PublishError(f"cannot rewrite {name!r}: {_one_line(error)}") from None
    if cards_dir is None and folder.is_relative_to(SHIPPED):
        # an installed wheel's zoo is package data: the changed card goes into the user's own zoo,
        # which comes first, and the wheel stays as it was installed
        folder = copy_into_user_zoo(folder)
    return write_published(barrier, record, folder)


def copy_into_user_zoo(folder: Path) -> Path:
    """A copy of a shipped barrier's folder in the user's own zoo, whole or not at all: copied
    under `.staging/` first (not a zoo entry: not a name, no weights), then renamed into place, so
    a copy killed part way leaves no folder of weights without a card to hide the shipped barrier.
    A folder already there (hidden behind the shipped one, or holding no barrier) is replaced."""
    copy = user_cards_dir() / folder.name
    staging, old = (user_cards_dir() / ".staging" / f"{folder.name}{suffix}" for suffix in ("", ".old"))
    for left in (staging, old):  # what a killed copy left
        shutil.rmtree(left, ignore_errors=True)
    shutil.copytree(folder, staging)
    crash_point("barrier-copy-staged")
    if copy.exists():
        copy.replace(old)
    staging.replace(copy)
    shutil.rmtree(old, ignore_errors=True)
    return copy


def write_published(barrier, record: BarrierRecord, folder: Path) -> Path:
    """Write the weights and their card as one pair: both or neither, whenever the writer is killed.

    Two files cannot be renamed at once, so the pair is staged first: the new weights and the
    new card are written in full, and fsync'd, under temporary names (the card as PENDING_CARD);
    then the weights are renamed into place, then the card. Killed before the first rename, the
    old pair is untouched; killed between the two, the weights on disk are the new ones and
    PENDING_CARD is their card, which the loader reads when the card's checksum is the old one
    (`load.vouching_card`), so the barrier loads, as the new pair, and the same command, rerun,
    rewrites it whole. A rewrite of such a folder first renames that pending card into place
    (`finish_interrupted`): staging its own would otherwise overwrite the one card that vouches
    for the weights on disk, and a second kill would leave a barrier nothing loads. Keeping the old weights instead would need a third file and a rule for
    which pair wins; rolling forward needs neither.

    The card is written from the record as the weights' metadata will give it back (JSON with
    sorted keys), so that a card regenerated from a loaded barrier is the same text."""
    from safetensors.torch import save_file

    record = BarrierRecord.from_json(record.to_json())
    folder.mkdir(parents=True, exist_ok=True)
    finish_interrupted(folder)  # staging overwrites PENDING_CARD, which may be all that vouches for the weights
    tensors = {k: v.detach().contiguous().clone() for k, v in barrier.state_dict().items()}
    weights = folder / f".{WEIGHTS}.tmp"
    save_file(tensors, str(weights), metadata=record.metadata())
    weights.chmod(0o644)  # safetensors writes owner-only files; published weights are for everyone
    _fsync(weights)
    atomic_write_text(folder / PENDING_CARD, record.card(file_sha256(weights)))
    crash_point("barrier-pair-staged")
    weights.replace(folder / WEIGHTS)
    crash_point("barrier-weights-renamed")
    (folder / PENDING_CARD).replace(folder / CARD)
    return folder


def finish_interrupted(folder: Path) -> None:
    """Finish a rewrite killed between its two renames: when PENDING_CARD vouches for the weights
    on disk and the card does not, rename it over the card, as that rewrite would have (the
    state the loader already reads, `load.vouching_card`). Anything else is left as it is."""
    weights, card, pending = folder / WEIGHTS, folder / CARD, folder / PENDING_CARD
    if not (weights.is_file() and pending.is_file()):
        return
    digest = file_sha256(weights)
    try:
        vouches = card_block(pending).get("weights_sha256") == digest
        stale = not card.is_file() or card_block(card).get("weights_sha256") != digest
    except BarrierLoadError:  # a pending card that cannot be read vouches for nothing
        return
    if vouches and stale:
        pending.replace(card)


def _fsync(path: Path) -> None:
    """Flush a written file to disk, so that a power cut after its rename cannot leave it empty."""
    with open(path, "rb") as handle:
        os.fsync(handle.fileno())
