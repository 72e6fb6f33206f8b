"""Train a Dense Contact Barrier.

    python recipes/train.py fit --config recipes/configs/bottles4_initial.yaml [--trainer.max_epochs=5 ...]
    python recipes/train.py fit --config ... --trainer.strategy=ddp --trainer.devices=2 --trainer.accelerator=cpu
"""

from lightning.pytorch.cli import LightningCLI

from dcbf_zoo.training import BarrierDataModule, BarrierModule


class BarrierCLI(LightningCLI):
    def add_arguments_to_parser(self, parser) -> None:
        # One setting for the history length: the data's, handed to the model.
        parser.link_arguments("data.history", "model.barrier.history")


def main(args=None) -> None:
    BarrierCLI(BarrierModule, BarrierDataModule, save_config_kwargs={"overwrite": True}, args=args)


if __name__ == "__main__":
    main()
