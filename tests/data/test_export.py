import datasets
import numpy as np
import pandas as pd

from dcbf_zoo.cli import main
from dcbf_zoo.data import TransitionConfig, build_transitions, open_dataset
from dcbf_zoo.data.export import export_hf


def test_export_round_trips_through_load_from_disk(dataset, tmp_path):
    config = TransitionConfig(history=6, free_space_keep=0.5)
    written = export_hf(dataset, tmp_path / "hf", config=config)
    loaded = datasets.load_from_disk(str(tmp_path / "hf"))
    assert loaded.features == written.features
    assert loaded.features["label"].names == ["safe", "unsafe"]
    ts = build_transitions(open_dataset(dataset), config)
    assert len(loaded) == len(ts)
    loaded = loaded.with_format("numpy")
    w = ts.windows(np.arange(len(ts)))
    np.testing.assert_array_equal(loaded["history"], w["history"])
    np.testing.assert_array_equal(loaded["next_robot"], w["next_robot"])
    np.testing.assert_array_equal(loaded["label"], w["label"])
    np.testing.assert_array_equal(loaded["step"], ts.index.step)
    assert set(loaded["part"]) == {"base"}


def test_export_as_parquet_and_the_cli(dataset, tmp_path, capsys):
    assert main(["dataset", "export-hf", "--dataset", str(dataset), "--out", str(tmp_path / "pq"), "--parquet", "--version", "base"]) == 0
    frame = pd.read_parquet(tmp_path / "pq" / "transitions.parquet")
    assert {"robot", "history", "label", "has_next"} <= set(frame.columns)
    assert f"{len(frame)} transitions" in capsys.readouterr().out


def test_info_lists_versions_counts_and_balance(dataset, capsys):
    assert main(["dataset", "info", "--dataset", str(dataset)]) == 0
    out = capsys.readouterr().out
    assert "| base | base | backstep policy, seed 0 | 4 | 8 |" in out and "unsafe share" in out
