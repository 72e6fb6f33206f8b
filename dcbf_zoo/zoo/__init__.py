"""The model zoo: publishing barriers as safetensors + model cards, and loading them back."""

from dcbf_zoo.zoo.load import BarrierLoadError, list_barriers, load_barrier
from dcbf_zoo.zoo.publish import publish
from dcbf_zoo.zoo.record import BarrierRecord
from dcbf_zoo.zoo.reference import BarrierReference

__all__ = ["BarrierLoadError", "BarrierRecord", "BarrierReference", "list_barriers", "load_barrier", "publish"]
