"""BarrierModule: trains a barrier of any registered kind (`barriers.register_barrier`; the paper's
DenseContactBarrier by default) with the paper's losses (Sec. V-B).

    L_s = mean over safe samples of [-B(x)]_+
    L_u = mean over unsafe samples of [B(x)]_+
    L_d = mean over pairs (x_t, x_{t+1}) of [(1 - gamma) B(x_t) - B(x_{t+1}) + sigma]_+
    L   = eta_s L_s + eta_u L_u + eta_d L_d

Logged per epoch: each term, accuracy on safe and on unsafe validation samples, and the rate
at which validation pairs violate the discrete CBF condition B(x_{t+1}) >= (1 - gamma) B(x_t).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from typing import Any

import lightning as L
import torch
from torch.nn import functional as F

from dcbf_zoo._version import stack_versions
from dcbf_zoo.barriers import BarrierConfig, barrier_config, build_barrier


VAL_METRICS = ("loss", "loss_s", "loss_u", "loss_d", "acc_safe", "acc_unsafe", "cbf_violation_rate")


LEGACY_FIELDS = ("history", "lstm_hidden", "lstm_layers", "robot_hidden", "head_hidden", "object_features")
"""The barrier's settings as this module once took them, flat beside the losses' (checkpoints and
cards written before it took the config itself hold them so)."""


DEFAULT_BARRIER = BarrierConfig()
"""The paper's barrier at its default sizes. Frozen, so one instance can be every module's default;
a default and not None because LightningCLI links the data's history into the config's own field."""


def module_config(barrier: Any, legacy: dict[str, Any]):
    """The barrier's config from what `BarrierModule` was given: a config of any registered kind,
    its dict (a checkpoint's), or the flat settings of older checkpoints and cards."""
    unknown = sorted(set(legacy) - set(LEGACY_FIELDS))
    if unknown:
        raise TypeError(f"BarrierModule got unexpected arguments {unknown}; the barrier's settings go in `barrier`")
    if legacy:
        if barrier is not DEFAULT_BARRIER:
            raise TypeError(f"BarrierModule got {sorted(legacy)} beside `barrier`; give the barrier's settings in `barrier` only")
        return BarrierConfig.from_dict(legacy)
    return barrier_config(barrier) if isinstance(barrier, Mapping) else barrier


class BarrierModule(L.LightningModule):
    def __init__(
        self,
        barrier: BarrierConfig = DEFAULT_BARRIER,
        eta_s: float = 1.0,
        eta_u: float = 1.0,
        eta_d: float = 1.0,
        gamma: float = 0.1,
        sigma: float = 0.01,
        lr: float = 1e-3,
        weight_decay: float = 0.0,
        fit_normalisation: bool = True,
        free_margin: float = 0.0,
        **legacy: Any,
    ) -> None:
        """
        Args:
            barrier: the barrier's config (its `history` linked to the data's in the recipe): the
                paper's LSTM barrier (`BarrierConfig`, the default), or any kind registered with
                `dcbf_zoo.barriers.register_barrier` (a config, or its dict with its `type`).
            eta_s: weight of L_s.
            eta_u: weight of L_u.
            eta_d: weight of L_d.
            gamma: class-K rate of the discrete CBF condition, in (0, 1].
            sigma: robustness margin of L_d (the paper uses 0.01 and 0.02).
            lr: Adam learning rate.
            weight_decay: AdamW weight decay.
            fit_normalisation: fit the input statistics on the training data at the start of fit
                (off when fine-tuning a barrier whose statistics must stay as they are).
            free_margin: on safe samples in free space (the robot's next position at least
                `data.transitions.FREE_DISTANCE` from a still object) L_s asks B >= this instead of
                B >= 0, so that a filter whose margin is below it keeps the nominal there (0: the paper's L_s).
            legacy: the barrier's settings given flat (`LEGACY_FIELDS`), as checkpoints and cards
                written before `barrier` hold them.
        """
        super().__init__()
        if not 0.0 < gamma <= 1.0:
            raise ValueError(f"gamma={gamma}: expected a rate in (0, 1]")
        if sigma < 0:
            raise ValueError(f"sigma={sigma}: expected a margin >= 0")
        if not 0.0 <= free_margin <= 10.0:
            raise ValueError(f"free_margin={free_margin}: expected a value of B in [0, 10]")
        self.barrier_config = module_config(barrier, legacy)
        barrier = self.barrier_config.to_dict()  # saved as its dict: plain types load with torch.load(weights_only=True)
        self.save_hyperparameters(ignore=list(LEGACY_FIELDS))  # Lightning spreads **legacy flat: they live in `barrier`
        self.barrier = build_barrier(self.barrier_config)
        self.data_record: dict = {}
        self.throughput = {"train_seconds": 0.0, "train_samples": 0}
        self._val_sums: dict[str, list[float]] = {}

    # -- the losses ----------------------------------------------------------------------

    def terms(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        hp = self.hparams
        geometry, next_geometry = self._geometry(batch, "geometry"), self._geometry(batch, "next_geometry")
        reference, next_reference = self._reference(batch, "reference"), self._reference(batch, "next_reference")
        b = self.barrier(batch["robot"], batch["history"], geometry, *reference)
        b_next = self.barrier(batch["next_robot"], batch["next_history"], next_geometry, *next_reference)
        unsafe = batch["label"].bool()
        pairs = batch["has_next"]
        zero = b.sum() * 0.0
        target = hp.free_margin * batch["free"].float() if hp.free_margin > 0 and "free" in batch else 0.0
        loss_s = F.relu(target - b)[~unsafe].mean() if (~unsafe).any() else zero
        loss_u = F.relu(b[unsafe]).mean() if unsafe.any() else zero
        decrease = (1 - hp.gamma) * b[pairs] - b_next[pairs]
        loss_d = F.relu(decrease + hp.sigma).mean() if pairs.any() else zero
        loss = hp.eta_s * loss_s + hp.eta_u * loss_u + hp.eta_d * loss_d
        return {"loss": loss, "loss_s": loss_s, "loss_u": loss_u, "loss_d": loss_d, "b": b, "unsafe": unsafe, "decrease": decrease}

    def _geometry(self, batch: dict[str, torch.Tensor], key: str) -> torch.Tensor | None:
        """The batch's object geometry when the barrier reads it; refused where the data did not
        record it (an imported part without push heights)."""
        if not self.barrier_config.uses_geometry:
            return None
        geometry = batch.get(key)
        if geometry is None or torch.isnan(geometry).any():
            raise ValueError(
                f"object_features {self.barrier_config.object_features} use each object's geometry and the push height, "
                "but some samples do not record them (an imported dataset without push_height?): train those on the paper's features"
            )
        return geometry

    def _reference(self, batch: dict[str, torch.Tensor], key: str) -> tuple[torch.Tensor, ...]:
        """(the robot now,) for a barrier in the canonical frame, else (): the extra argument it takes."""
        return (batch[key],) if getattr(self.barrier_config, "canonical", False) else ()

    # -- Lightning hooks -----------------------------------------------------------------

    def on_fit_start(self) -> None:
        datamodule = getattr(self.trainer, "datamodule", None)
        if datamodule is None:
            return
        self.data_record = datamodule.record()
        if self.hparams.fit_normalisation and hasattr(self.barrier, "fit_normalisation"):
            history, robot, geometry, reference = datamodule.normalisation_sample()
            geometry = self._geometry({"geometry": geometry}, "geometry")
            extra = tuple(r.to(self.device) for r in self._reference({"reference": reference}, "reference"))
            self.barrier.fit_normalisation(
                history.to(self.device), robot.to(self.device), None if geometry is None else geometry.to(self.device), *extra
            )

    def on_train_epoch_start(self) -> None:
        datamodule = getattr(self.trainer, "datamodule", None)
        if datamodule is not None:
            datamodule.train_batches.set_epoch(self.current_epoch)
        self._epoch_started, self._epoch_samples = time.perf_counter(), 0

    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        t = self.terms(batch)
        n = len(batch["label"])
        self._epoch_samples += n
        for name in ("loss", "loss_s", "loss_u", "loss_d"):
            self.log(f"train/{name}", t[name], on_step=False, on_epoch=True, batch_size=n, sync_dist=True)
        return t["loss"]

    def on_train_epoch_end(self) -> None:
        elapsed = time.perf_counter() - self._epoch_started
        self.throughput["train_seconds"] += elapsed
        self.throughput["train_samples"] += self._epoch_samples
        self.log("train/samples_per_s", self._epoch_samples / max(elapsed, 1e-9), sync_dist=True)

    def on_validation_epoch_start(self) -> None:
        self._val_sums = {name: [0.0, 0.0] for name in VAL_METRICS}

    def _accumulate(self, name: str, total: torch.Tensor, count: int) -> None:
        if count:
            self._val_sums[name][0] += float(total)
            self._val_sums[name][1] += count

    def validation_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> None:
        t = self.terms(batch)
        n = len(batch["label"])
        for name in ("loss", "loss_s", "loss_u", "loss_d"):
            self._accumulate(name, t[name] * n, n)
        safe, unsafe = ~t["unsafe"], t["unsafe"]
        self._accumulate("acc_safe", (t["b"][safe] >= 0).sum(), int(safe.sum()))
        self._accumulate("acc_unsafe", (t["b"][unsafe] < 0).sum(), int(unsafe.sum()))
        self._accumulate("cbf_violation_rate", (t["decrease"] > 0).sum(), len(t["decrease"]))

    def on_validation_epoch_end(self) -> None:
        # Sums and counts are reduced over processes before dividing, so DDP gives the same numbers.
        sums = torch.tensor([self._val_sums[n] for n in VAL_METRICS], dtype=torch.float64, device=self.device)
        sums = self.trainer.strategy.reduce(sums, reduce_op="sum") if self.trainer.world_size > 1 else sums
        values = {n: (sums[i, 0] / sums[i, 1]).item() if sums[i, 1] > 0 else float("nan") for i, n in enumerate(VAL_METRICS)}
        for name, value in values.items():
            self.log(f"val/{name}", value, sync_dist=True)  # already reduced: equal on every rank
        self.log("val/balanced_acc", 0.5 * (values["acc_safe"] + values["acc_unsafe"]), sync_dist=True)

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        # What publishing needs besides the weights; plain types only, so the checkpoint
        # loads with torch.load(weights_only=True).
        checkpoint["dcbf"] = {
            "barrier_config": self.barrier_config.to_dict(),
            "data": self.data_record,
            "throughput": dict(self.throughput),
            "fit": self.fit_record(),
            "versions": stack_versions(),  # what trained it, for the card
        }

    def fit_record(self) -> dict | None:
        """How the trainer ran, so that publishing can refuse checkpoints of debugging runs."""
        trainer = self._trainer  # the `trainer` property raises when none is attached
        if trainer is None:
            return None
        return {
            "stage": trainer.state.fn.value if trainer.state.fn else None,
            "fast_dev_run": trainer.fast_dev_run,  # False, or the number of batches it ran
            "limit_train_batches": trainer.limit_train_batches,  # 1.0 is every batch, the int 1 one batch
            "limit_val_batches": trainer.limit_val_batches,
            "max_epochs": trainer.max_epochs,
            "sanity_checking": trainer.sanity_checking,
        }

    def on_load_checkpoint(self, checkpoint: dict) -> None:
        record = checkpoint.get("dcbf", {})
        self.data_record = record.get("data", {})
        self.throughput = dict(record.get("throughput", self.throughput))

    def configure_optimizers(self):
        return torch.optim.AdamW(self.parameters(), lr=self.hparams.lr, weight_decay=self.hparams.weight_decay)
