"""The barrier model: configuration (light) and modeling (torch)."""

from dcbf_zoo.barriers.configuration_dcbf import BarrierConfig

__all__ = ["BarrierConfig", "DenseContactBarrier"]


def __getattr__(name: str):
    if name == "DenseContactBarrier":  # torch loads only when the model is used
        from dcbf_zoo.barriers.modeling_dcbf import DenseContactBarrier

        return DenseContactBarrier
    raise AttributeError(name)
