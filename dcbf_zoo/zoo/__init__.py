"""The model zoo: publishing barriers as safetensors + model cards, and loading them back."""

from dcbf_zoo.zoo.load import BarrierLoadError, check_zoo, list_barriers, load_barrier
from dcbf_zoo.zoo.publish import PublishError, publish
from dcbf_zoo.zoo.record import BarrierRecord
from dcbf_zoo.zoo.reference import BarrierReference

__all__ = ["BarrierLoadError", "BarrierRecord", "BarrierReference", "PublishError", "check_zoo", "list_barriers", "load_barrier", "publish"]
