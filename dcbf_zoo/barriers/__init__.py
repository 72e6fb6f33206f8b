"""The barrier: one inference interface (`inference`), kinds registered by the `type` their
configs carry (`register_barrier`, `build_barrier`), and the paper's kind: configuration (light)
and modeling (torch)."""

from dcbf_zoo.barriers._registry import DEFAULT_TYPE, barrier_config, barrier_types, build_barrier, register_barrier
from dcbf_zoo.barriers.configuration_dcbf import BarrierConfig
from dcbf_zoo.barriers.inference import Barrier, BarrierSpec

__all__ = [
    "DEFAULT_TYPE",
    "Barrier",
    "BarrierConfig",
    "BarrierSpec",
    "DenseContactBarrier",
    "barrier_config",
    "barrier_types",
    "build_barrier",
    "register_barrier",
]


def __getattr__(name: str):
    if name == "DenseContactBarrier":  # torch loads only when the model is used
        from dcbf_zoo.barriers.modeling_dcbf import DenseContactBarrier

        return DenseContactBarrier
    raise AttributeError(name)
