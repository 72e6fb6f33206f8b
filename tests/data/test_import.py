"""Steps tables in and out: `dcbf dataset import`, `export-hf --table steps`, and parts without states."""

from __future__ import annotations

import copy
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq
import pytest

from dcbf_zoo.data import DatasetError, TransitionConfig, build_transitions, open_dataset
from dcbf_zoo.data.format import MANIFEST, UNRECORDED
from dcbf_zoo.data.importing import import_steps
from dcbf_zoo.data.relabel import HoldLabelConfig, relabel
from dcbf_zoo.data.steps import StepsTableError, check_table, parse_steps, write_steps
from dcbf_zoo.data.store import commit_part, writer_lock
from dcbf_zoo.data.validate import validate_dataset
from dcbf_zoo.refinement.round import RefineConfig, refine
from dcbf_zoo.runtime.envelope import Envelope

PROVENANCE = {"license": "cc-by-4.0", "source": "a test table written by hand"}


def rows(episodes=((0, 5, 2), (1, 4, 2), (2, 6, 3))) -> dict[str, list]:
    """A steps table as Python lists: (episode id, steps, objects) per episode; object 0 tips at the end of episode 0."""
    cols: dict[str, list] = {k: [] for k in ("episode_index", "step", "robot", "action", "objects", "object_sizes", "push_height", "control_period")}
    for episode, steps, n in episodes:
        for t in range(steps):
            cols["episode_index"].append(episode)
            cols["step"].append(t)
            cols["robot"].append([0.01 * t - 0.2, 0.05 * episode])
            cols["action"].append([0.01, 0.0])
            tilt = math.radians(20.0) if (episode == 0 and t >= steps - 2) else 0.0
            cols["objects"].append([[0.1 * i, 0.05 * episode, 0.1, tilt if i == 0 else 0.0] for i in range(n)])
            cols["object_sizes"].append([[0.04 + 0.01 * i, 0.2] for i in range(n)])
            cols["push_height"].append(0.1)
            cols["control_period"].append(0.05)
    return cols


def write_table(path: Path, cols: dict[str, list]) -> Path:
    pq.write_table(pa.table(cols), str(path))
    return path


def test_bottles4_base_round_trips_through_the_steps_table_bit_for_bit(tmp_path):
    original = open_dataset("bottles-4", "base")
    for parquet in (True, False):  # Parquet, and a datasets folder
        written, count = write_steps(original, tmp_path / f"steps-{parquet}", parquet=parquet)
        assert count == original.parts[0].n_steps
        import_steps(written, tmp_path / f"imported-{parquet}", **PROVENANCE)
        imported = open_dataset(tmp_path / f"imported-{parquet}")
        a, b = build_transitions(original), build_transitions(imported)
        assert np.array_equal(a.tracks, b.tracks) and np.array_equal(a.robot, b.robot)
        assert all(np.array_equal(getattr(a.index, k), getattr(b.index, k)) for k in vars(a.index))
        which = np.arange(len(a))
        assert all(np.array_equal(v, b.windows(which)[k]) for k, v in a.windows(which).items())
        for name in ("steps/robot", "steps/action", "steps/objects", "steps/push_height", "episodes/radius", "episodes/height"):
            assert np.array_equal(original.parts[0].read(name), imported.parts[0].read(name)), name


def test_a_relabelled_refined_version_round_trips_its_samples_and_labels(tmp_path):
    """Every part and label override of bottles-4's newest version: the same samples (as a set: the
    import puts them in one part) and the same labels, from the table's labels and history_only columns."""
    original = open_dataset("bottles-4")
    written, _ = write_steps(original, tmp_path / "steps", parquet=True)
    import_steps(written, tmp_path / "imported", **PROVENANCE)
    config = TransitionConfig(free_space_keep=1.0)
    a, b = (build_transitions(v, config) for v in (original, open_dataset(tmp_path / "imported")))

    def samples(t):
        w = t.windows(np.arange(len(t)))
        flat = np.concatenate([w[k].reshape(len(t), -1).astype(np.float64) for k in sorted(w)], axis=1)
        return flat[np.lexsort(flat.T[::-1])]

    assert len(a) == len(b) and np.array_equal(samples(a), samples(b))
    assert original.counts()["overrides"] > 0 and a.balance == b.balance


def test_an_import_writes_a_valid_dataset_with_its_provenance_and_one_part_per_object_count(tmp_path):
    src = write_table(tmp_path / "steps.parquet", rows())
    entries = import_steps(src, tmp_path / "ds", name="hand-made", **PROVENANCE)
    assert [(e["id"], e["kind"], e["n_objects"]) for e in entries] == [("base", "base", 2), ("r001", "import", 3)]
    assert validate_dataset(tmp_path / "ds") == []
    version = open_dataset(tmp_path / "ds")
    assert version.name == "hand-made" and not version.parts[0].restorable
    assert version.parts[0].read("steps/sim_state").shape == (9, 0)
    assert np.isnan(version.parts[0].read("episodes/mass")).all()
    assert build_transitions(version, TransitionConfig(history=3)).balance["unsafe"] == 2  # object 0 of episode 0 at steps 3 and 4
    card = (tmp_path / "ds" / "README.md").read_text()
    assert "## Imported steps" in card and "a test table written by hand" in card and "cannot be restored" in card
    assert Envelope.of_dataset(version) == Envelope(
        control_period=0.05, max_step=0.01, radius=(0.04, 0.06), height=(0.2, 0.2), push_height=(0.1, 0.1), objects=(2, 3), mass=None
    )
    # the same import again writes nothing; --append to a missing dataset, or a second base, is refused
    assert all(e.get("already_committed") for e in import_steps(src, tmp_path / "ds", append=True, **PROVENANCE))
    with pytest.raises(DatasetError, match="a dataset is already here; pass --append"):
        import_steps(src, tmp_path / "ds", **PROVENANCE)
    with pytest.raises(DatasetError, match="--append adds deltas to an existing dataset, and there is none here"):
        import_steps(src, tmp_path / "none", append=True, **PROVENANCE)


def test_the_tables_own_labels_become_overrides_of_its_part(tmp_path):
    cols = rows(((0, 5, 2),))
    cols["labels"] = [[0, 1] if t == 1 else [0, 0] for t in range(5)]  # object 1 unsafe at step 1; object 0 safe at 2 and 3
    import_steps(write_table(tmp_path / "steps.parquet", cols), tmp_path / "ds", **PROVENANCE)
    version = open_dataset(tmp_path / "ds")
    ov = version.overrides()
    assert sorted(zip(ov["step"].tolist(), ov["object"].tolist(), ov["label"].tolist())) == [(1, 1, 1), (2, 0, 0), (3, 0, 0)]
    assert validate_dataset(tmp_path / "ds") == []


def mutated(change) -> dict[str, list]:
    cols = copy.deepcopy(rows())
    change(cols)
    return cols


def set_cell(column, row, value):
    return lambda cols: cols[column].__setitem__(row, value)


BAD_ROWS = {
    "NaN": (set_cell("objects", 3, [[0.0, 0.0, float("nan"), 0.0], [0.1, 0.0, 0.1, 0.0]]), r"row 3, column objects: object 0 is \[0.0, 0.0, nan, 0.0\], expected finite"),
    "robot width": (set_cell("robot", 2, [0.0, 0.0, 0.0]), r"row 2, column robot: 3 values, expected 2"),
    "object width": (set_cell("object_sizes", 6, [[0.04, 0.2], [0.05]]), r"row 6, column object_sizes: object 1 has 1 values, expected 2"),
    "steps out of order": (set_cell("step", 2, 3), r"row 2, column step: step 3 in episode 0, expected 2"),
    "N changes": (lambda cols: [set_cell("objects", 7, [[0.0, 0.0, 0.1, 0.0]] * 3)(cols), set_cell("object_sizes", 7, [[0.04, 0.2]] * 3)(cols)], r"row 7, column objects: 3 objects, but its episode began with 2 at row 5; expected N fixed"),
    "episode split": (set_cell("episode_index", 12, 0), r"row 12, column episode_index: episode 0 again after other episodes"),
    "size changes": (set_cell("object_sizes", 3, [[0.04, 0.25], [0.05, 0.2]]), r"row 3, column object_sizes: object 0 is \[0.04, 0.25\], but \[0.04, 0.2\] at its episode's first row 0"),
    "tilt": (set_cell("objects", 1, [[0.0, 0.0, 0.1, -0.2], [0.1, 0.0, 0.1, 0.0]]), r"row 1, column objects: object 0 has tilt -0.2000 rad, expected radians in \[0, pi\]"),
    "period": (set_cell("control_period", 8, 0.04), r"row 8, column control_period: 0.04 s, but 0.05 s at row 0; expected one control period"),
    "missing column": (lambda cols: cols.pop("action"), r"no column action; expected the columns episode_index, step, robot, action"),
    "one-step episode": (lambda cols: [cols[k].pop(9) for k in cols] and [cols[k].pop(5) for k in cols], r"row 5, column step: step 1 in episode 1, expected 0"),
}


@pytest.mark.parametrize("case", sorted(BAD_ROWS))
def test_bad_rows_are_refused_with_the_row_and_column_named_and_nothing_is_written(case, tmp_path):
    change, message = BAD_ROWS[case]
    src = write_table(tmp_path / "bad.parquet", mutated(change))
    with pytest.raises(StepsTableError, match=message):
        import_steps(src, tmp_path / "new", **PROVENANCE)
    assert not (tmp_path / "new").exists()
    # appended to an existing dataset: its manifest and card are untouched
    import_steps(write_table(tmp_path / "good.parquet", rows()), tmp_path / "ds", **PROVENANCE)
    before = {p: (tmp_path / "ds" / p).read_bytes() for p in (MANIFEST, "README.md")}
    with pytest.raises(StepsTableError, match=message):
        import_steps(src, tmp_path / "ds", append=True, **PROVENANCE)
    assert before == {p: (tmp_path / "ds" / p).read_bytes() for p in (MANIFEST, "README.md")}


def test_an_episode_of_one_step_and_misplaced_history_rows_are_refused():
    single = rows(((0, 1, 2), (1, 3, 2)))
    with pytest.raises(StepsTableError, match=r"row 0, column step: episode 0 has 1 step, expected at least 2"):
        check_table(pa.table(single))
    late = rows(((0, 4, 2),))
    late["history_only"] = [False, True, False, False]
    with pytest.raises(StepsTableError, match=r"row 1, column history_only: true after a row that was not"):
        check_table(pa.table(late))


def test_imported_steps_append_to_our_dataset_and_what_needs_states_refuses_them(dataset, tmp_path):
    ours = open_dataset(dataset)
    theirs = rows(((0, 6, 4), (1, 5, 4)))
    theirs["control_period"] = [ours.parts[0].control_period] * 11
    entries = import_steps(write_table(tmp_path / "steps.parquet", theirs), dataset, append=True, **PROVENANCE)
    assert [e["id"] for e in entries] == ["r001"] and validate_dataset(dataset) == []
    with pytest.raises(DatasetError, match=r"part r001 was imported from a test table written by hand: its steps carry no simulator state"):
        relabel(dataset, HoldLabelConfig(hold=3), progress=False)
    with pytest.raises(DatasetError, match=r"part r001 was imported .* so a refinement round cannot run on tiny@r001"):
        refine(dataset, "bottles4-initial", RefineConfig(samples=2), progress=False)
    result = subprocess.run(
        [sys.executable, "-m", "dcbf_zoo.cli", "relabel", "--dataset", str(dataset), "--hold", "3", "--quiet"], capture_output=True, text=True
    )
    assert result.returncode == 2 and len(result.stderr.strip().splitlines()) == 1
    assert "carry no simulator state, so relabelling by hold cannot run" in result.stderr


def test_validate_checks_an_imported_part_as_strictly_as_ours(tmp_path):
    """NaN is "not recorded" only in the arrays an import may not know (masses, frictions, push
    height); anywhere else, and in a part we simulated, it is a problem."""
    table = check_table(pa.table(rows(((0, 5, 2),))))
    (part,) = parse_steps(table, first_part=0)
    part.arrays["steps/objects"][2, 1, 0] = np.nan
    part.arrays["steps/push_height"][:] = np.nan  # allowed: not recorded
    root = tmp_path / "ds"
    with writer_lock(root):
        commit_part(root, part, kind="base", producer={"type": "import", "name": "x", "source": PROVENANCE}, config=None,
                    imported={"control_period": 0.04, "source": PROVENANCE})
    assert validate_dataset(root) == ["part base, array steps/objects: 1 non-finite values, expected all finite"]
    assert "steps/push_height" in UNRECORDED


def test_the_import_and_export_commands(tmp_path):
    src = write_table(tmp_path / "steps.parquet", rows())
    run = lambda *args: subprocess.run([sys.executable, "-m", "dcbf_zoo.cli", *args], capture_output=True, text=True, cwd=tmp_path)  # noqa: E731
    result = run("dataset", "import", "--steps", "steps.parquet", "--out", "ds", "--license", "cc-by-4.0", "--source", "hand-made table")
    assert result.returncode == 0, result.stderr
    assert "wrote part base (base): 2 episodes, 9 steps, 2 objects each" in result.stdout
    assert "hold labels not computed" in result.stdout
    assert "valid" in run("dataset", "validate", "--dataset", "ds").stdout
    result = run("dataset", "export-hf", "--dataset", "./ds", "--table", "steps", "--out", "again")
    assert result.returncode == 0 and "15 steps (datasets.load_from_disk)" in result.stdout, result.stderr
    bad = mutated(set_cell("robot", 4, [0.0]))
    write_table(tmp_path / "bad.parquet", bad)
    result = run("dataset", "import", "--steps", "bad.parquet", "--out", "ds2", "--license", "cc-by-4.0", "--source", "x")
    assert result.returncode == 2 and "row 4, column robot: 1 values, expected 2" in result.stderr
    assert not (tmp_path / "ds2").exists() and src.exists()
