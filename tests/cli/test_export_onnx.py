"""`dcbf export-onnx --barrier NAME --out DIR`: checked graphs with the card's metadata, or nothing written."""

import json

import numpy as np
import pytest
import torch

pytest.importorskip("onnx", reason='`dcbf export-onnx` needs the onnx extra: pip install "dcbf_zoo[onnx]"')
pytest.importorskip("onnxruntime", reason='`dcbf export-onnx` needs the onnx extra: pip install "dcbf_zoo[onnx]"')

import dcbf_zoo  # noqa: E402
from dcbf_zoo.barriers.modeling_onnx import FILES, load_onnx_barrier  # noqa: E402
from dcbf_zoo.cli import main  # noqa: E402
from dcbf_zoo.files import file_sha256  # noqa: E402
from dcbf_zoo.runtime import SafetyFilter  # noqa: E402
from dcbf_zoo.zoo import export_onnx as exporting  # noqa: E402
from dcbf_zoo.zoo.load import resolve  # noqa: E402


def test_the_export_writes_checked_graphs_with_the_cards_metadata(tmp_path, capsys):
    out = tmp_path / "onnx"
    assert main(["export-onnx", "--barrier", "recommended", "--out", str(out), "--samples", "300"]) == 0
    printed = capsys.readouterr().out
    assert "| golden | 4352 |" in printed and "| mixed-6-sample | 5100 |" in printed
    largest = float(printed.split("largest |ΔB| = ")[1].split()[0])
    assert 0 < largest <= 1e-5
    assert sorted(p.name for p in out.iterdir()) == sorted([*FILES.values(), "RUNTIME.md", "weights.safetensors", "export.json"])
    barrier = dcbf_zoo.load_barrier("recommended")
    digest = file_sha256(resolve("recommended") / "model.safetensors")
    for role, name in FILES.items():
        meta = exporting.exported_metadata(out / name)
        assert meta["name"] == "mixed-canonical-refined" and meta["graph"] == role and meta["weights_sha256"] == digest
        assert meta["frame"] == "canonical" and meta["object_features"] == list(barrier.config.object_features)
        assert meta["envelope"] == barrier.record.envelope and meta["envelope"]["control_period"] == 0.04
        assert float(meta["check_max_abs_delta_b"]) == pytest.approx(largest, rel=0.01)
    manifest = json.loads((out / "export.json").read_text())
    assert manifest["name"] == "mixed-canonical-refined" and manifest["weights_sha256"] == digest
    assert {f: v["sha256"] for f, v in manifest["files"].items()} == {f: file_sha256(out / f) for f in [*FILES.values(), "RUNTIME.md", "weights.safetensors"]}
    assert manifest["filter_defaults"] == barrier.record.filter_defaults and manifest["envelope"] == barrier.record.envelope


def test_an_exported_folder_loads_as_a_barrier_kind_and_filters(tmp_path):
    exporting.export_onnx("bottles4-initial", tmp_path, samples=100)
    loaded = load_onnx_barrier(tmp_path)
    assert loaded.config.type == "dcbf-onnx" and loaded.config.frame == "translate"
    torch_barrier = dcbf_zoo.load_barrier("bottles4-initial")
    inputs = exporting.check_inputs(torch_barrier.config, samples=64)["golden"]
    history, robot = torch.from_numpy(inputs["history"]), torch.from_numpy(inputs["robot"])
    with torch.inference_mode():
        want = torch_barrier.score(torch_barrier.encode(history), robot).numpy()
    assert np.max(np.abs(loaded.score(loaded.encode(history), robot).numpy() - want)) <= 1e-5
    objects = np.array([[0.105, 0.0, 0.1, 0.0], [0.5, 0.5, 0.1, 0.0]])
    for backend in ("torch", "onnxruntime"):  # the exported kind on either path of the filter
        u, info = SafetyFilter(loaded, backend=backend).step(np.zeros(2), objects, np.array([0.01, 0.0]))
        assert info["untrusted"] is None and info["n_objects_evaluated"] == 1


def test_graphs_that_differ_from_torch_are_refused_and_nothing_is_written(tmp_path, monkeypatch, capsys):
    build = exporting.barrier_graph

    def perturbed(barrier, graph, lstm, metadata):
        copy = dcbf_zoo.load_barrier(barrier.record.name)
        with torch.no_grad():
            copy.robot_encoder[0].weight.mul_(1.001)
        return build(copy, graph, lstm, metadata)

    monkeypatch.setattr(exporting, "barrier_graph", perturbed)
    out = tmp_path / "onnx"
    assert main(["export-onnx", "--barrier", "bottles4-initial", "--out", str(out), "--samples", "100"]) == 2
    (line,) = capsys.readouterr().err.splitlines()
    assert line.startswith("dcbf export-onnx: error: the ONNX graphs differ from torch by |ΔB| = ") and line.endswith("nothing written")
    assert not out.exists() or not any(out.iterdir())


def test_a_tighter_tolerance_than_float_error_is_refused(tmp_path, capsys):
    assert main(["export-onnx", "--barrier", "bottles4-initial", "--out", str(tmp_path / "x"), "--samples", "50", "--tolerance", "1e-12"]) == 2
    assert "above the tolerance 1e-12; nothing written" in capsys.readouterr().err
