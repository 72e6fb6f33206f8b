"""The native backend (issue 37): the barrier's encode and score run by the C++ library of `native/`
(C++17, the standard library only), loaded with ctypes; the step's rules stay the Python filter's.

`Deployment(backend="native")` runs the Python step on a `NativeScorer`: `barriers.scoring.StepScorer`
(each evaluated object's history put in its own frame in float64 and rounded after, the encodings of
objects at rest kept), the library computing B in float32 as torch does, to float error
(`tests/native`). `NativeFilter` runs the whole step in the library.

The library is built by `make setup` when cmake and a C++ compiler are present (`native/build/`),
or by hand: `cmake -S native -B native/build && cmake --build native/build`. `DCBF_NATIVE_LIB` names
another build. Where there is none, `native_library` raises `NativeUnavailable` saying why and how to
build it; the package works as before on the other backends.

A torch barrier is handed to the library as the bytes of its state dict in a safetensors file with
its config in the metadata, the layout of a card's model.safetensors; an exported folder
(`load_onnx_barrier`) is opened by the library itself, which checks every checksum export.json lists
(its own SHA-256) and reads `weights.safetensors`.
"""

from __future__ import annotations

import ctypes
import json
import os
from dataclasses import asdict
from functools import lru_cache
from pathlib import Path

import numpy as np

from dcbf_zoo.barriers.inference import Barrier
from dcbf_zoo.barriers.modeling_onnx import OnnxBarrier
from dcbf_zoo.barriers.scoring import StepScorer
from dcbf_zoo.places import checkout_root
from dcbf_zoo.runtime.envelope import Envelope
from dcbf_zoo.runtime.reach import Reach
from dcbf_zoo.runtime.settings import settings

LIBRARY_ENV = "DCBF_NATIVE_LIB"
"""An environment variable naming the shared library to load instead of the checkout's build."""
LIBRARY_NAME = "libdcbf_native.so"
ABI_VERSION = 1
"""`DCBF_ABI_VERSION` of native/include/dcbf_native.h this module speaks."""
BUILD_HINT = "make setup (or: cmake -S native -B native/build && cmake --build native/build)"

_FLOATS = ctypes.POINTER(ctypes.c_float)


class NativeUnavailable(RuntimeError):
    """The native backend cannot run here: no library built, or one this module cannot speak to."""


def library_path() -> Path | None:
    """Where the library is looked for: `DCBF_NATIVE_LIB`, else native/build of the source checkout."""
    named = os.environ.get(LIBRARY_ENV)
    if named:
        return Path(named)
    root = checkout_root()
    return None if root is None else root / "native" / "build" / LIBRARY_NAME


@lru_cache(maxsize=4)
def _load(path: str) -> ctypes.CDLL:
    lib = ctypes.CDLL(path)
    lib.dcbf_abi_version.restype = ctypes.c_int
    lib.dcbf_open_export.restype = ctypes.c_void_p
    lib.dcbf_open_export.argtypes = [ctypes.c_char_p, ctypes.c_char_p, ctypes.c_size_t]
    lib.dcbf_open_safetensors.restype = ctypes.c_void_p
    lib.dcbf_open_safetensors.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_size_t]
    lib.dcbf_close.argtypes = [ctypes.c_void_p]
    lib.dcbf_last_error.restype = ctypes.c_char_p
    lib.dcbf_last_error.argtypes = [ctypes.c_void_p]
    lib.dcbf_shape.argtypes = [ctypes.c_void_p] + [ctypes.POINTER(ctypes.c_int)] * 5
    lib.dcbf_reserve.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_int]
    lib.dcbf_encode.argtypes = [ctypes.c_void_p, _FLOATS, ctypes.c_int, _FLOATS, ctypes.c_int, _FLOATS, _FLOATS]
    lib.dcbf_score.argtypes = [ctypes.c_void_p, _FLOATS, ctypes.c_int, _FLOATS, ctypes.c_int, _FLOATS]
    return lib


def native_library() -> ctypes.CDLL:
    """The loaded library, or `NativeUnavailable` saying why not and how to build it."""
    path = library_path()
    if path is None:
        raise NativeUnavailable(f"the native backend: no library ({LIBRARY_ENV} is not set and this is not a source checkout); set {LIBRARY_ENV}")
    if not path.is_file():
        raise NativeUnavailable(f"the native backend: {path} is not built; build it with {BUILD_HINT} (needs cmake >= 3.16 and a C++17 compiler)")
    try:
        lib = _load(str(path))
    except OSError as error:
        raise NativeUnavailable(f"the native backend: {path} cannot be loaded ({error}); rebuild it with {BUILD_HINT}") from None
    if lib.dcbf_abi_version() != ABI_VERSION:
        raise NativeUnavailable(f"the native backend: {path} speaks ABI {lib.dcbf_abi_version()}, expected {ABI_VERSION}; rebuild it with {BUILD_HINT}")
    return lib


def unavailable_reason() -> str | None:
    """Why the native backend cannot run here, or None when it can."""
    try:
        native_library()
    except NativeUnavailable as error:
        return str(error)
    return None


def _pointer(array: np.ndarray | None):
    return None if array is None else array.ctypes.data_as(_FLOATS)


def state_bytes(barrier) -> bytes:
    """A torch `DenseContactBarrier`'s tensors and config as the bytes of a safetensors file (a card's
    model.safetensors layout: the config as JSON under `dcbf.config`)."""
    from safetensors.torch import save

    tensors = {k: v.detach().float().contiguous() for k, v in barrier.state_dict().items()}
    config = {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(barrier.config).items()}
    return save(tensors, metadata={"dcbf.config": json.dumps(config)})


class NativeBarrier:
    """A barrier's encode and score in the C++ library: (M, T, 4) float32 histories in their own
    frames -> (M, E) encodings; encodings and (M, C, 2) robot positions -> (M, C) B."""

    def __init__(self, barrier: Barrier) -> None:
        self._lib = native_library()
        error = ctypes.create_string_buffer(1024)
        if isinstance(barrier, OnnxBarrier):
            handle = self._lib.dcbf_open_export(str(barrier.folder).encode(), error, len(error))
        elif hasattr(barrier, "history_encoder") and getattr(barrier.config, "type", None) == "dcbf-lstm":
            data = state_bytes(barrier)
            handle = self._lib.dcbf_open_safetensors(data, len(data), None, error, len(error))
        else:
            raise ValueError(f"barrier kind {getattr(barrier.config, 'type', None)!r}: the native backend runs dcbf-lstm barriers and their exports")
        if not handle:
            raise ValueError(f"the native backend could not open the barrier: {error.value.decode(errors='replace')}")
        self._handle = handle
        sizes = [ctypes.c_int() for _ in range(5)]
        self._lib.dcbf_shape(handle, *[ctypes.byref(s) for s in sizes])
        self.history, self.hidden, self.width, self.columns, canonical = (s.value for s in sizes)
        self.canonical = bool(canonical)

    def __del__(self) -> None:
        handle, self._handle = getattr(self, "_handle", None), None
        if handle:
            self._lib.dcbf_close(handle)

    def _check(self, code: int) -> None:
        if code != 0:
            raise ValueError(f"the native backend: {self._lib.dcbf_last_error(self._handle).decode(errors='replace')}")

    def encode(self, hist: np.ndarray, geometry: np.ndarray | None = None, reference: np.ndarray | None = None) -> np.ndarray:
        """(M, T, 4) float32 histories, (M, G) geometry, (M, 2) the robot now (canonical) -> (M, E) float32."""
        hist = np.ascontiguousarray(hist, np.float32)
        geometry = None if geometry is None or not self.columns else np.ascontiguousarray(geometry, np.float32)
        reference = None if reference is None or not self.canonical else np.ascontiguousarray(reference, np.float32)
        out = np.empty((len(hist), self.width), np.float32)
        columns = 0 if geometry is None else geometry.shape[1]
        self._check(self._lib.dcbf_encode(self._handle, _pointer(hist), len(hist), _pointer(geometry), columns, _pointer(reference), _pointer(out)))
        return out

    def score(self, encoding: np.ndarray, robot: np.ndarray) -> np.ndarray:
        """(M, E) encodings and (M, C, 2) robot positions in each object's frame -> (M, C) float32 B."""
        encoding = np.ascontiguousarray(encoding, np.float32)
        robot = np.ascontiguousarray(robot, np.float32)
        out = np.empty(robot.shape[:2], np.float32)
        self._check(self._lib.dcbf_score(self._handle, _pointer(encoding), len(encoding), _pointer(robot), robot.shape[1], _pointer(out)))
        return out


class NativeScorer(StepScorer):
    """`barriers.scoring.StepScorer` on the native library: the same steps (each object put in its
    own frame in float64, the encodings of objects at rest kept from step to step), the library
    answering each encode and score. B (M, C) float64 of moves (C, 2) from the robot of `begin`."""

    def __init__(self, barrier: Barrier, keep_still: bool = True) -> None:
        self.native = NativeBarrier(barrier)  # first: a library that is not there is said before anything else
        super().__init__(barrier, "torch", threads=1, keep_still=keep_still, traced=False)
        self.backend = "native"

    def __getstate__(self) -> dict:
        """A scorer pickles (a filter sent to another process) without the library's handle: opened again where unpickled."""
        return {k: v for k, v in super().__getstate__().items() if k != "native"}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._graphs = None
        self.native = NativeBarrier(self.barrier)

    def _encode(self, hist: np.ndarray, geometry: np.ndarray | None, reference: np.ndarray | None) -> np.ndarray:
        return self.native.encode(hist, geometry, reference)

    def score(self, moves: np.ndarray) -> np.ndarray:
        robots = (self._robot[None, None, :] + moves[None, :, :] - self._origin[:, None, :]).astype(np.float32)
        return self.native.score(self._encoding, robots).astype(np.float64)

INFO_COUNTS = ("nominal_kept", "fallback", "binding_object", "n_objects_evaluated", "n_out_of_reach", "n_candidates")
INFO_COUNTS += ("history_reset", "n_missing", "n_unknown", "n_unseen")
"""The integer fields of `dcbf_info`, in order (after b_global, b_nominal and control_period)."""
FLAGS = ("nominal_kept", "fallback", "history_reset")


class _Info(ctypes.Structure):
    """`dcbf_info` of native/include/dcbf_native.h."""

    _fields_ = [
        ("b_global", ctypes.c_double),
        ("b_nominal", ctypes.c_double),
        ("control_period", ctypes.c_double),
        *((name, ctypes.c_int) for name in INFO_COUNTS),
        ("untrusted", ctypes.c_int),
        ("reason", ctypes.c_char * 256),
    ]


def _filter_functions(lib: ctypes.CDLL) -> ctypes.CDLL:
    """The filter half of the library's functions, typed (once per library)."""
    if getattr(lib, "_dcbf_filter_typed", False):
        return lib
    doubles = ctypes.POINTER(ctypes.c_double)
    lib.dcbf_filter_new.restype = ctypes.c_void_p
    lib.dcbf_filter_new.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_char_p, ctypes.c_size_t]
    lib.dcbf_filter_close.argtypes = [ctypes.c_void_p]
    lib.dcbf_filter_reset.argtypes = [ctypes.c_void_p]
    lib.dcbf_filter_reserve.argtypes = [ctypes.c_void_p, ctypes.c_int]
    lib.dcbf_filter_step.argtypes = [ctypes.c_void_p, ctypes.c_double, doubles, doubles, ctypes.c_int, doubles, doubles, ctypes.c_double, doubles, ctypes.POINTER(_Info)]
    lib._dcbf_filter_typed = True
    return lib


def native_settings(barrier: Barrier, **overrides) -> dict:
    """The settings the library's step takes (`dcbf_filter_new`): the card's filter settings with
    `overrides` (`runtime.settings`), the barrier's envelope, and the reach they give (`runtime.reach`)."""
    record = getattr(barrier, "record", None)
    config, _ = settings(None if record is None else record.filter_defaults, **overrides)
    envelope = Envelope.from_dict(getattr(record, "envelope", None))
    reach = Reach.of(config.max_step, None if envelope.radius is None else envelope.radius[1])
    return {
        "filter": asdict(config),
        "envelope": {"control_period": envelope.control_period},
        "reach": {"distance": reach.distance, "ee_radius": reach.ee_radius, "object_radius": reach.object_radius},
    }


def _doubles(array: np.ndarray | None):
    return None if array is None else array.ctypes.data_as(ctypes.POINTER(ctypes.c_double))


class NativeFilter:
    """The whole filter step in the C++ library (`dcbf_filter_step`): `SafetyFilter.step`'s arguments
    and its move, with its `info` (the keys the library computes; `envelope` is [] and the noise
    estimates 0: the envelope's warnings and the noise meter are the Python filter's). On exact
    states, objects missing or not, at any call period, it takes the Python filter's decisions
    (`tests/native`); under measured noise it reads the states as exact, where the Python filter
    looks for motion above the noise and smooths objects at rest. For a control loop in C or C++,
    `native/include/dcbf_native.h` is the same step without Python."""

    def __init__(self, barrier: Barrier, **overrides) -> None:
        self.native = NativeBarrier(barrier)
        self._lib = _filter_functions(self.native._lib)
        error = ctypes.create_string_buffer(1024)
        values = json.dumps(native_settings(barrier, **overrides)).encode()
        handle = self._lib.dcbf_filter_new(self.native._handle, values, error, len(error))
        if not handle:
            raise ValueError(f"the native filter: {error.value.decode(errors='replace')}")
        self._handle = handle
        self._u, self._info = np.zeros(2), _Info()

    def __del__(self) -> None:
        handle, self._handle = getattr(self, "_handle", None), None
        if handle:
            self._lib.dcbf_filter_close(handle)

    def reset(self) -> None:
        """Forget every object's history (an episode's start)."""
        self._lib.dcbf_filter_reset(self._handle)

    def step(self, robot_xy, objects, u_nom, time=None, sizes=None, push_height=None) -> tuple[np.ndarray, dict]:
        """u_safe (2,) and info, as `SafetyFilter.step` (without `explain`)."""
        robot = np.ascontiguousarray(robot_xy, np.float64).reshape(-1)[:2] if np.size(robot_xy) >= 2 else np.full(2, np.nan)
        table = np.ascontiguousarray(objects, np.float64).reshape(-1, 4)
        u = np.ascontiguousarray(u_nom, np.float64).reshape(-1)[:2] if np.size(u_nom) >= 2 else np.full(2, np.nan)
        table_sizes = None if sizes is None else np.ascontiguousarray(sizes, np.float64).reshape(len(table), 2)
        when = np.nan if time is None else float(time)
        push = np.nan if push_height is None else float(push_height)
        code = self._lib.dcbf_filter_step(self._handle, when, _doubles(robot), _doubles(table), len(table), _doubles(u), _doubles(table_sizes), push, _doubles(self._u), ctypes.byref(self._info))
        if code != 0:
            raise RuntimeError(f"the native filter: {self._lib.dcbf_filter_last_error(self._handle).decode(errors='replace')}")
        return self._u.copy(), self.info()

    def info(self) -> dict:
        """The last step's info as `SafetyFilter.step` gives it."""
        got = self._info
        info = {"b_global": got.b_global, "b_nominal": got.b_nominal, "control_period": got.control_period}
        info.update({name: (bool(getattr(got, name)) if name in FLAGS else int(getattr(got, name))) for name in INFO_COUNTS})
        info.update(untrusted=got.reason.decode(errors="replace") if got.untrusted else None, envelope=[], noise_pos_estimate=0.0, noise_tilt_estimate_deg=0.0)
        return info
