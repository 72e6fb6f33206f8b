"""The barrier's ONNX graphs (`barriers.onnx_graphs`) answer as the torch barrier does, on recorded inputs.

Inputs are the stored golden windows and windows of the shipped mixed-6-sample dataset (real MuJoCo
episodes), for a card in the paper's `translate` frame and for the recommended card (`canonical`
frame, geometry features). Skipped without the onnx extra."""

import numpy as np
import pytest
import torch

pytest.importorskip("onnx", reason='the ONNX graphs need the onnx extra: pip install "dcbf_zoo[onnx]"')
pytest.importorskip("onnxruntime", reason='running ONNX graphs needs the onnx extra: pip install "dcbf_zoo[onnx]"')

import dcbf_zoo  # noqa: E402
from dcbf_zoo.barriers.onnx_graphs import GRAPHS, barrier_graph  # noqa: E402
from dcbf_zoo.zoo.export_onnx import ExportCheckError, check_graphs, check_inputs, graph_values, torch_values  # noqa: E402

CARDS = ["bottles4-initial", "recommended"]
"""A translate card, and the canonical one with geometry features."""


@pytest.fixture(scope="module", params=CARDS)
def barrier(request):
    return dcbf_zoo.load_barrier(request.param)


@pytest.fixture(scope="module")
def inputs(barrier):
    return check_inputs(barrier.config, samples=256)


def graphs(barrier, lstm="op"):
    return {g: barrier_graph(barrier, g, lstm).SerializeToString() for g in GRAPHS}


@pytest.mark.parametrize("lstm", ["op", "unrolled"])
def test_every_graph_gives_torchs_b_on_recorded_inputs(barrier, inputs, lstm):
    assert set(inputs) == {"golden", "mixed-6-sample"}
    for source, values in inputs.items():
        want = torch_values(barrier, values)
        assert np.ptp(want) > 0.1 and (want > 0).any() and (want < 0).any(), source  # both signs: not a check of a constant
        for graph, got in graph_values(graphs(barrier, lstm), barrier.config, values).items():
            assert got.shape == want.shape
            assert np.max(np.abs(got - want)) <= 1e-5, (source, graph)


def test_the_frame_is_inside_the_graphs(inputs):
    """The canonical barrier's graphs turn with the robot: the same history read from another side gives another B, as torch's does."""
    barrier = dcbf_zoo.load_barrier("recommended")
    assert barrier.config.frame == "canonical"
    values = dict(inputs["mixed-6-sample"])
    values["reference"] = -values["reference"]  # the robot now on the other side of every object
    got = graph_values(graphs(barrier), barrier.config, values)["barrier"]
    want = torch_values(barrier, values)
    assert np.max(np.abs(got - want)) <= 1e-5
    assert np.max(np.abs(want - torch_values(barrier, inputs["mixed-6-sample"]))) > 0.01


def test_a_perturbed_graph_is_refused_by_the_check(barrier, inputs):
    perturbed = dcbf_zoo.load_barrier(barrier.record.name)
    with torch.no_grad():
        perturbed.head[-1].bias += 1e-4  # every B moves by 1e-4: ten times the tolerance
    with pytest.raises(ExportCheckError, match=r"\|ΔB\| = 0\.0001.* above the tolerance 1e-05; nothing written"):
        check_graphs(barrier, graphs(perturbed), inputs)
    report = check_graphs(barrier, graphs(barrier), inputs)
    assert 0 < report.largest <= 1e-5


def test_the_fused_graph_also_gives_the_encode_graphs_encodings(barrier, inputs):
    """`barrier.onnx`'s second output is what `encode.onnx` gives: a step's first call scores its
    first moves and keeps the encodings, and later moves go through `score.onnx` alone."""
    from dcbf_zoo.barriers.modeling_onnx import session

    models = graphs(barrier)
    values = inputs["mixed-6-sample"]
    names = ["history"] + (["geometry"] if barrier.config.uses_geometry else []) + (["reference"] if barrier.config.canonical else [])
    feeds = {n: np.ascontiguousarray(values[n][:64], np.float32) for n in names}
    robot = np.ascontiguousarray(values["robot"][:64], np.float32)  # (64, K, 2)
    fused = session(models["barrier"])
    assert [o.name for o in fused.get_outputs()] == ["b", "encoding"]
    b, encoding = fused.run(None, {**feeds, "robot": robot})
    np.testing.assert_allclose(encoding, session(models["encode"]).run(None, feeds)[0], atol=1e-6)
    later = session(models["score"]).run(None, {"encoding": encoding, "robot": robot})[0]
    np.testing.assert_allclose(later, b, atol=1e-6)
