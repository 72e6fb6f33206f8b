"""BarrierDataModule: a dataset version cut into transitions, split by episode, balanced.

No episode is in two splits. Each training epoch visits every safe sample once and as many
unsafe ones, cycling through the unsafe samples (reshuffled each pass) as often as needed, so
an epoch is never silently cut down to the smaller class.
"""

from __future__ import annotations

import math

import lightning as L
import numpy as np
import torch
from torch.utils.data import DataLoader, Dataset

from dcbf_zoo.data.dataset import open_dataset
from dcbf_zoo.data.transitions import TransitionConfig, TransitionSet, build_transitions, concat_transitions
from dcbf_zoo.training.augment import Perturbation
from dcbf_zoo.training.geometry_inputs import ExtendedTransitionSet, version_extras


def episode_keys(transitions: TransitionSet, version) -> np.ndarray:
    """(B,) an id per sample unique to its (part, episode). A re-simulated episode takes the id of
    the episode it was restored from, so it always lands in the same split as its source."""
    resolved: dict[int, np.ndarray] = {}  # part index -> (E,) key of each of its episodes
    for part in version.parts:
        own = (np.int64(part.index) << 32) + np.arange(part.n_episodes, dtype=np.int64)
        origin_part, origin_step = part.read("episodes/origin_part"), part.read("episodes/origin_step")
        for e in np.flatnonzero(origin_part >= 0):
            source = version.parts[int(origin_part[e])]
            own[e] = resolved[source.index][source.episode_of_row(int(origin_step[e]))]
        resolved[part.index] = own
    keys = np.empty(len(transitions), np.int64)
    for part in version.parts:
        mine = transitions.index.part == part.index
        if np.any(mine):
            keys[mine] = resolved[part.index][np.searchsorted(part.ends, transitions.index.step[mine], side="right")]
    return keys


def _unit_hash(keys: np.ndarray, seed: int) -> np.ndarray:
    """A fixed pseudo-random number in [0, 1) per key (splitmix64), independent of the other keys."""
    with np.errstate(over="ignore"):
        z = keys.astype(np.uint64) + np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15)
        z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
        z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
        z = z ^ (z >> np.uint64(31))
    return (z >> np.uint64(11)).astype(np.float64) / float(2**53)


def split_by_episode(keys: np.ndarray, val_fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Sample indices of the training and validation splits; whole episodes go to one side.

    Each episode's side depends only on its own id and the seed, so adding episodes (a delta)
    never moves an existing episode to the other split."""
    episodes = np.unique(keys)
    if val_fraction <= 0:
        return np.arange(len(keys)), np.zeros(0, np.int64)
    u = _unit_hash(episodes, seed)
    val_episodes = episodes[u < val_fraction]
    if len(val_episodes) == 0:
        val_episodes = episodes[[int(np.argmin(u))]]
    if len(val_episodes) == len(episodes):
        raise ValueError(f"val_fraction={val_fraction} leaves no training episode (the version has {len(episodes)})")
    is_val = np.isin(keys, val_episodes)
    return np.flatnonzero(~is_val), np.flatnonzero(is_val)


def balanced_order(labels: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Positions into `labels` for one epoch: every sample of the larger class once, the smaller
    class cycled (each pass reshuffled) to the same count, all shuffled together."""
    pos, neg = np.flatnonzero(labels == 1), np.flatnonzero(labels == 0)
    if len(pos) == 0 or len(neg) == 0:
        return rng.permutation(len(labels))
    big, small = (neg, pos) if len(neg) >= len(pos) else (pos, neg)
    passes = math.ceil(len(big) / len(small))
    cycled = np.concatenate([rng.permutation(small) for _ in range(passes)])[: len(big)]
    return rng.permutation(np.concatenate([big, cycled]))


class TransitionBatches(Dataset):
    """Map-style dataset whose item i is batch i of the current epoch (DataLoader batch_size=None)."""

    def __init__(
        self,
        transitions: TransitionSet,
        which: np.ndarray,
        batch_size: int,
        balance: bool,
        shuffle: bool,
        seed: int,
        perturbation: Perturbation | None = None,
    ) -> None:
        self.transitions = transitions
        self.perturbation = perturbation if perturbation is not None and perturbation.active else None
        self.which = which
        self.batch_size = batch_size
        self.balance = balance
        self.shuffle = shuffle
        self.seed = seed
        self.set_epoch(0)

    def set_epoch(self, epoch: int) -> None:
        rng = np.random.default_rng([self.seed, epoch])
        if self.balance:
            order = self.which[balanced_order(self.transitions.index.label[self.which], rng)]
        else:
            order = rng.permutation(self.which) if self.shuffle else self.which
        self.order = order
        self.epoch = epoch

    def __len__(self) -> int:
        return math.ceil(len(self.order) / self.batch_size)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        rows = self.order[i * self.batch_size : (i + 1) * self.batch_size]
        if self.perturbation is None:
            batch = self.transitions.windows(rows)
        else:  # the same perturbation of batch i in every run of the same epoch
            rng = np.random.default_rng([self.seed, self.epoch, i, 7])
            delay, chosen = self.perturbation.delays(len(rows), rng)
            batch = self.perturbation.apply(self.transitions.windows(rows, delay), chosen, rng)
        return {k: torch.from_numpy(v) for k, v in batch.items()}


def dataset_sources(dataset: str | list[str], version: str | list[str | None] | None) -> list[tuple[str, str | None]]:
    """(dataset, version) pairs of a data config: one dataset, or a list trained on together, with
    one version for all (None: each one's newest) or a list of one version per dataset."""
    datasets = [dataset] if isinstance(dataset, str) else list(dataset)
    if not datasets or not all(isinstance(d, str) and d for d in datasets):
        raise ValueError(f"dataset={dataset!r}: expected a dataset folder or name, or a non-empty list of them")
    if isinstance(version, list):
        if len(version) != len(datasets):
            raise ValueError(f"version={version!r}: {len(version)} versions for {len(datasets)} datasets; expected one per dataset (null: the newest)")
        return list(zip(datasets, version))
    if version is not None and len(datasets) > 1:
        raise ValueError(f"version={version!r} with {len(datasets)} datasets: expected a list of one version per dataset (null: the newest)")
    return [(d, version) for d in datasets]


class BarrierDataModule(L.LightningDataModule):
    def __init__(
        self,
        dataset: str | list[str] = "datasets/bottles-4",
        version: str | list[str | None] | None = None,
        history: int = 10,
        free_space_keep: float = 0.1,
        val_fraction: float = 0.15,
        batch_size: int = 1024,
        balance: bool = True,
        seed: int = 0,
        noise_pos: float = 0.0,
        noise_tilt_deg: float = 0.0,
        delay_steps: int = 0,
        perturb_fraction: float = 0.5,
        turn: bool = False,
        extra_geometry: bool = False,
    ) -> None:
        """
        Args:
            dataset: dataset folder (or name), or a list of them trained on together (ours and imported ones).
            version: dataset version (a part id); default the newest; with several datasets, a list of one per dataset.
            history: T, shared with the model (linked in the recipe).
            free_space_keep: fraction of free-space samples kept.
            val_fraction: fraction of episodes held out for validation.
            batch_size: samples per batch.
            balance: give each epoch as many unsafe as safe samples.
            seed: seed of the split, the subsampling and the epoch order.
            noise_pos: training batches see object positions through Gaussian noise of a std drawn up to this, m (`training.augment`).
            noise_tilt_deg: ... and tilts through noise of a std drawn up to this, degrees.
            delay_steps: ... and object histories late by up to this many steps.
            perturb_fraction: share of training samples seen through that noise and delay (the others exact).
            turn: turn and mirror every training sample by a random angle (exact; a no-op for a barrier in the canonical frame).
            extra_geometry: give each sample's geometry mass, footprint extent along the push and
                centre-of-mass height after radius, height and push height (B, 6), for a barrier that reads
                `barriers.features.EXTRA`; rebuilds every episode's scene once (`training.geometry_inputs`).
        """
        super().__init__()
        self.save_hyperparameters()
        self.perturbation = Perturbation(noise_pos, noise_tilt_deg, delay_steps, perturb_fraction, turn)
        self.transitions: TransitionSet | None = None

    def setup(self, stage: str | None = None) -> None:
        if self.transitions is not None:
            return
        hp = self.hparams
        sources = dataset_sources(hp.dataset, hp.version)
        config = TransitionConfig(history=hp.history, free_space_keep=hp.free_space_keep, seed=hp.seed)
        self.versions = [open_dataset(dataset, version) for dataset, version in sources]
        sets = [build_transitions(version, config) for version in self.versions]
        self.transitions = sets[0] if len(sets) == 1 else concat_transitions(sets)
        if hp.extra_geometry:
            self.transitions = ExtendedTransitionSet(self.transitions, np.concatenate([version_extras(v) for v in self.versions]))
        # each dataset's episodes keep their own ids, apart from the others' (their split never depends on the mix)
        keys = np.concatenate([episode_keys(t, v) + (np.int64(k) << 48) for k, (t, v) in enumerate(zip(sets, self.versions))])
        self.train_idx, self.val_idx = split_by_episode(keys, hp.val_fraction, hp.seed)
        self.dataset_refs = [
            {"name": v.name, "path": str(path), "version": v.version, "checksum": v.checksum} for v, (path, _) in zip(self.versions, sources)
        ]
        self.dataset_ref = self.dataset_refs[0]
        self.train_batches = TransitionBatches(self.transitions, self.train_idx, hp.batch_size, hp.balance, True, hp.seed, self.perturbation)

    def record(self) -> dict:
        """What a trained barrier must remember of its data: the dataset id and how samples were cut."""
        labels = self.transitions.index.label
        return {
            "dataset": self.dataset_ref,
            **({"datasets": self.dataset_refs} if len(self.dataset_refs) > 1 else {}),
            "transitions": self.transitions.config.to_dict(),
            "free_space": self.transitions.stats["free_space"],
            "free_space_kept": self.transitions.stats["free_space_kept"],
            "train_samples": int(len(self.train_idx)),
            "val_samples": int(len(self.val_idx)),
            "train_unsafe": int(labels[self.train_idx].sum()),
            "val_unsafe": int(labels[self.val_idx].sum()),
            **({"perception": self.perturbation.to_dict()} if self.perturbation.active else {}),
        }

    def normalisation_sample(self, n: int = 65536) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Training windows for fitting input statistics: history (n, T, 4), robot (n, 2), geometry
        (n, 3), reference (n, 2) the robot now."""
        rng = np.random.default_rng(self.hparams.seed)
        rows = rng.choice(self.train_idx, size=min(n, len(self.train_idx)), replace=False)
        w = self.transitions.windows(rows)
        return torch.from_numpy(w["history"]), torch.from_numpy(w["robot"]), torch.from_numpy(w["geometry"]), torch.from_numpy(w["reference"])

    def train_dataloader(self) -> DataLoader:
        return DataLoader(self.train_batches, batch_size=None, shuffle=False)

    def val_dataloader(self) -> DataLoader:
        return DataLoader(
            TransitionBatches(self.transitions, self.val_idx, self.hparams.batch_size, balance=False, shuffle=False, seed=0),
            batch_size=None,
            shuffle=False,
        )
