"""The C++ barrier's B are torch's: on recorded windows (the golden inputs) and drawn ones, for a
barrier of each layout (the paper's features in the translate frame; geometry in the canonical
frame), opened from the torch barrier's tensors and from an exported folder, whose checksums the
library checks itself."""

import json
from pathlib import Path
import shutil

import numpy as np
import pytest
import torch
from safetensors.torch import load_file

import dcbf_zoo
from dcbf_zoo.barriers.modeling_onnx import NATIVE_WEIGHTS, load_onnx_barrier
from dcbf_zoo.runtime.native import NativeBarrier
from dcbf_zoo.zoo.export_onnx import export_onnx, sha256_of

ROOT = Path(__file__).resolve().parents[2]

TOLERANCE = 1e-5
"""|ΔB| the golden tests allow between CPUs: the same here between torch's kernels and the library's."""
CARDS = ("bottles4-initial", "mixed-canonical-refined")


def drawn_inputs(barrier, m: int = 24, c: int = 17, seed: int = 0) -> dict[str, np.ndarray]:
    """Histories in their own frames (moving and tilting), geometry, the robot now and moves about it."""
    rng = np.random.default_rng(seed)
    t = barrier.config.history
    hist = np.cumsum(rng.normal(0, 0.004, (m, t, 4)), axis=1).astype(np.float32)
    hist[:, :, :2] -= hist[:, :1, :2]
    hist[:, :, 2] += rng.uniform(0.06, 0.15, (m, 1)).astype(np.float32)
    hist[:, :, 3] = np.abs(hist[:, :, 3]) * 10  # some tilting fast (B < 0), some still upright
    geometry = np.stack([rng.uniform(0.03, 0.06, m), rng.uniform(0.12, 0.3, m), rng.uniform(0.08, 0.12, m)], 1).astype(np.float32)
    turn = rng.uniform(0, 2 * np.pi, m)
    reference = (np.stack([np.cos(turn), np.sin(turn)], 1) * rng.uniform(0.04, 0.3, (m, 1))).astype(np.float32)  # at contact to afar
    robot = (reference[:, None, :] + rng.uniform(-0.01, 0.01, (m, c, 2))).astype(np.float32)
    return {"history": hist, "geometry": geometry, "reference": reference, "robot": robot}


def torch_b(barrier, inputs: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """torch's encodings and B of `inputs` (the barrier's modules, one thread)."""
    args = [torch.from_numpy(inputs["history"]), torch.from_numpy(inputs["geometry"]) if barrier.config.uses_geometry else None]
    if barrier.config.canonical:
        args.append(torch.from_numpy(inputs["reference"]))
    with torch.inference_mode():
        encoding = barrier.encode(*args)
        return encoding.numpy(), barrier.score(encoding, torch.from_numpy(inputs["robot"])).numpy()


def native_b(native: NativeBarrier, inputs: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    encoding = native.encode(inputs["history"], inputs["geometry"], inputs["reference"])
    return encoding, native.score(encoding, inputs["robot"])


@pytest.mark.parametrize("name", CARDS)
def test_the_native_barrier_gives_torchs_b_on_drawn_inputs(name, native_build):
    barrier = dcbf_zoo.load_barrier(name)
    inputs = drawn_inputs(barrier)
    want_encoding, want = torch_b(barrier, inputs)
    encoding, got = native_b(NativeBarrier(barrier), inputs)
    assert np.abs(encoding - want_encoding).max() <= TOLERANCE
    assert np.abs(got - want).max() <= TOLERANCE, np.abs(got - want).max()
    assert (want > 0).any() and (want < 0).any()  # both sides of the barrier are compared


def test_the_native_barrier_gives_the_golden_b(native_build):
    """The stored golden inputs (256 recorded windows) and B of the shipped paper's barrier."""
    stored = load_file(str(ROOT / "tests" / "golden" / "bottles4-initial.safetensors"))
    native = NativeBarrier(dcbf_zoo.load_barrier("bottles4-initial"))
    encoding = native.encode(stored["history"].numpy())
    for robot, b in (("robot", "b"), ("candidates", "b_candidates")):
        positions = stored[robot].numpy()
        positions = positions[:, None, :] if positions.ndim == 2 else positions
        got = native.score(encoding, positions).reshape(stored[b].shape)
        assert np.abs(got - stored[b].numpy()).max() <= TOLERANCE


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    out = tmp_path_factory.mktemp("export") / "mixed-canonical-refined"
    export_onnx("mixed-canonical-refined", out)
    return out


def test_an_exported_folder_opens_in_the_library_with_torchs_b(exported, native_build):
    manifest = json.loads((exported / "export.json").read_text())
    assert manifest["files"][NATIVE_WEIGHTS]["sha256"] == manifest["weights_sha256"]  # the card's weights, byte for byte
    onnx_barrier = load_onnx_barrier(exported)  # the Python loader accepts the new file
    inputs = drawn_inputs(onnx_barrier, seed=3)
    _, want = torch_b(dcbf_zoo.load_barrier("mixed-canonical-refined"), inputs)
    _, got = native_b(NativeBarrier(onnx_barrier), inputs)
    assert np.abs(got - want).max() <= TOLERANCE


def test_the_library_refuses_a_changed_weights_file(exported, tmp_path, native_build):
    changed = tmp_path / "changed"
    shutil.copytree(exported, changed)
    onnx_barrier = load_onnx_barrier(changed)  # checked and loaded before the change
    data = bytearray((changed / NATIVE_WEIGHTS).read_bytes())
    data[-1] ^= 1
    (changed / NATIVE_WEIGHTS).write_bytes(bytes(data))
    with pytest.raises(ValueError, match=f"{NATIVE_WEIGHTS}: checksum .* is not the one export.json lists"):
        NativeBarrier(onnx_barrier)


def test_an_export_without_the_weights_file_says_to_export_again(exported, tmp_path, native_build):
    older = tmp_path / "older"
    shutil.copytree(exported, older)
    onnx_barrier = load_onnx_barrier(older)
    manifest = json.loads((older / "export.json").read_text())
    del manifest["files"][NATIVE_WEIGHTS]
    (older / "export.json").write_text(json.dumps(manifest))
    (older / NATIVE_WEIGHTS).unlink()
    with pytest.raises(ValueError, match="lists no weights.safetensors .*export the barrier again"):
        NativeBarrier(onnx_barrier)


def test_the_python_loader_refuses_weights_listed_under_another_checksum(exported, tmp_path):
    from dcbf_zoo.barriers.modeling_onnx import OnnxFolderError

    other = tmp_path / "other"
    shutil.copytree(exported, other)
    manifest = json.loads((other / "export.json").read_text())
    (other / NATIVE_WEIGHTS).write_bytes(b"not the weights")
    manifest["files"][NATIVE_WEIGHTS]["sha256"] = sha256_of(b"not the weights")
    (other / "export.json").write_text(json.dumps(manifest))
    with pytest.raises(OnnxFolderError, match="expected weights_sha256"):
        load_onnx_barrier(other)


def test_without_a_built_library_the_native_backend_says_why_and_torch_still_runs(tmp_path, monkeypatch):
    from dcbf_zoo.runtime import SafetyFilter
    from dcbf_zoo.runtime.native import LIBRARY_ENV, NativeUnavailable, unavailable_reason

    monkeypatch.setenv(LIBRARY_ENV, str(tmp_path / "libdcbf_native.so"))
    assert "is not built; build it with make setup" in unavailable_reason()
    barrier = dcbf_zoo.load_barrier("bottles4-initial")
    with pytest.raises(NativeUnavailable, match="is not built; build it with make setup .*needs cmake >= 3.16 and a C\\+\\+17 compiler"):
        SafetyFilter(barrier, backend="native")
    u, info = SafetyFilter(barrier).step([0.0, 0.0], [[0.2, 0.0, 0.1, 0.0]], [0.01, 0.0])
    assert info["untrusted"] is None and np.isfinite(u).all()
