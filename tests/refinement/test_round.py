import shutil

import numpy as np
import pytest
from toy_barriers import DiscBarrier

from dcbf_zoo.data import TransitionConfig, build_transitions, open_dataset
from dcbf_zoo.data.validate import validate_dataset
from dcbf_zoo.refinement import RefineConfig, refine, resimulate
from dcbf_zoo.barriers.inference import global_barrier
from dcbf_zoo.runtime.candidates import candidate_actions
from dcbf_zoo.sim import ClutterWorld


def test_restoring_a_recorded_step_and_replaying_its_action_gives_the_recorded_next_step(dataset):
    """What every re-simulation stands on: a stored state and action give the stored next state
    and object states to the bit, at the start, inside and at the end of an episode."""
    part = open_dataset(dataset).part("base")
    actions, objects = part.read("steps/action"), part.read("steps/objects")
    starts = {episode: part.episode_rows(episode) for episode in (0, 5)}
    steps = [(e, t) for e, rows in starts.items() for t in (rows.start, rows.start + 7, rows.stop - 2)]
    for episode, t in steps:
        world = ClutterWorld(part.scene_spec(episode), part.scene_config)  # a fresh world: nothing carried over
        world.set_state(part.sim_state(t))
        world.step(actions[t])
        assert np.array_equal(world.get_state(), part.sim_state(t + 1)), (episode, t)
        assert np.array_equal(world.object_states(), objects[t + 1]), (episode, t)


def test_the_safest_control_is_the_argmax_of_the_global_barrier_over_the_candidates(dataset):
    barrier = DiscBarrier(clearance=0.1, history=4)
    part = open_dataset(dataset).part("base")
    row = part.episode_rows(1).start + 12
    record, context = resimulate(part, row, barrier, RefineConfig(steps=1))
    assert context == 3
    window = part.read("steps/objects")[row - 3 : row + 1]
    robot = part.read("steps/robot")[row]
    candidates = candidate_actions(np.zeros(2), 16, 4, 0.01)
    b = global_barrier(barrier, window, robot, candidates)
    np.testing.assert_allclose(record.actions[-1], candidates[int(np.argmax(b))])
    # by hand: the toy barrier's value is the distance to the nearest object minus the clearance
    ends = robot + candidates
    by_hand = np.min(np.linalg.norm(ends[:, None, :] - window[-1, None, :, :2], axis=2), axis=1) - 0.1
    assert int(np.argmax(by_hand)) == int(np.argmax(b))


def test_a_round_writes_one_delta_that_validates_and_an_interrupted_rerun_gives_the_same_delta(dataset, tmp_path, monkeypatch):
    import dcbf_zoo.refinement.round as round_module

    barrier_ref = "bottles4-initial"
    config = RefineConfig(band=0.5, steps=2, samples=6, seed=1)
    twin = tmp_path / "twin"
    shutil.copytree(dataset, twin)

    entry = refine(dataset, barrier_ref, config, progress=False)
    assert entry["kind"] == "refinement" and entry["producer"]["name"] == "bottles4-initial"
    assert entry["producer"]["checksum"].startswith("sha256:") and entry["producer"]["settings"]["band"] == 0.5
    assert validate_dataset(dataset) == []
    part = open_dataset(dataset).part("r001")
    assert part.n_episodes == 6 and np.all(part.read("episodes/origin_part") == 0)
    assert np.all(part.read("episodes/context") >= 0)

    calls = {"n": 0}
    real_job = round_module._job

    def dies_after_three(args):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt
        return real_job(args)

    monkeypatch.setattr(round_module, "_job", dies_after_three)
    with pytest.raises(KeyboardInterrupt):
        refine(twin, barrier_ref, config, progress=False)
    monkeypatch.setattr(round_module, "_job", real_job)
    assert open_dataset(twin).versions == ["base"]
    again = refine(twin, barrier_ref, config, progress=False)
    assert again["counts"] == entry["counts"]
    a, b = open_dataset(dataset).part("r001"), open_dataset(twin).part("r001")
    for name in ("steps/objects", "steps/sim_state", "steps/action", "episodes/origin_step", "episodes/context"):
        np.testing.assert_array_equal(a.read(name), b.read(name))


def test_context_rows_give_history_but_start_no_transition(dataset):
    refine(dataset, "bottles4-initial", RefineConfig(band=0.5, steps=3, samples=4, seed=2), progress=False)
    version = open_dataset(dataset)
    ts = build_transitions(version, TransitionConfig(history=10, free_space_keep=1.0))
    delta = version.part("r001")
    mine = ts.index.part == delta.index
    assert mine.sum() == 4 * 3 * 4  # samples x steps x objects: nothing from the context rows
    context, ends = delta.read("episodes/context"), delta.ends
    starts = np.concatenate([[0], ends[:-1]])
    first_rows = starts + context
    assert set(np.unique(ts.index.step[mine])) == {int(s + c + k) for s, c in zip(starts, context) for k in range(3)}
    # the window of a delta's first transition reaches back into its context rows
    k = np.flatnonzero(mine & np.isin(ts.index.step, first_rows[context >= 3]))[0]
    assert ts.windows(np.array([k]))["mask"][0].sum() >= 4


def test_refine_names_bad_settings():
    with pytest.raises(ValueError, match="mode='sideways'"):
        RefineConfig(mode="sideways")
    with pytest.raises(ValueError, match="band=0"):
        RefineConfig(band=0)


def test_refine_and_value_map_commands(dataset, tmp_path, capsys):
    from dcbf_zoo.cli import main

    assert main(["refine", "--dataset", str(dataset), "--barrier", "bottles4-initial", "--band", "0.5", "--steps", "2",
                 "--samples", "3", "--quiet"]) == 0
    assert "wrote delta r001: 3 states re-simulated" in capsys.readouterr().out
    out = tmp_path / "vm.png"
    assert main(["value-map", "--barrier", "bottles4-initial", "bottles4-initial", "--objects", "10",
                 "--seed", "2", "--push-steps", "5", "--out", str(out)]) == 0
    assert out.read_bytes()[:4] == b"\x89PNG" and out.stat().st_size > 20_000
    assert main(["refine", "--dataset", str(dataset), "--barrier", "nope", "--quiet"]) == 2
    assert "no published barrier 'nope'" in capsys.readouterr().err


def test_value_map_is_the_min_over_objects():
    from dcbf_zoo.evaluation.value_map import value_map

    barrier = DiscBarrier(clearance=0.1, history=2)
    window = np.zeros((2, 2, 4))
    window[:, 0, :2] = [0.2, 0.0]
    window[:, 1, :2] = [-0.2, 0.0]
    xs, ys, values = value_map(barrier, window, (1.0, 1.0), grid=11)
    x, y = np.meshgrid(xs, ys)
    by_hand = np.minimum(np.hypot(x - 0.2, y), np.hypot(x + 0.2, y)) - 0.1
    np.testing.assert_allclose(values, by_hand, atol=1e-6)


def test_branches_restart_each_state_with_counterfactual_first_moves(dataset):
    config = RefineConfig(band=0.5, steps=2, samples=2, seed=3, branches=3)
    refine(dataset, "bottles4-initial", config, progress=False)
    version = open_dataset(dataset)
    delta, base = version.part("r001"), version.part("base")
    assert delta.n_episodes == 2 * 3
    origins = delta.read("episodes/origin_step")
    grouped = origins.reshape(2, 3)
    assert (grouped == grouped[:, :1]).all()  # the three branches of a state share its origin
    robot, actions, objects = delta.read("steps/robot"), delta.read("steps/action"), base.read("steps/objects")
    context = delta.read("episodes/context")
    starts = np.concatenate([[0], delta.ends[:-1]])
    first_moves = [actions[s + c] for s, c in zip(starts, context)]
    # branch 1 of each state steps a full centimetre straight at a bottle; branches differ
    for k in range(0, 6, 3):
        assert np.linalg.norm(first_moves[k + 1]) == pytest.approx(0.01)
        assert not np.allclose(first_moves[k + 1], first_moves[k + 2])
        restored = robot[starts[k + 1] + context[k + 1]]
        np.testing.assert_allclose(restored, robot[starts[k] + context[k]])  # same restored state
    assert validate_dataset(dataset) == []


def test_a_hold_round_labels_its_new_steps_by_the_hold_rule_and_keeps_no_state_on_context_rows(dataset):
    from dcbf_zoo.data.relabel import current_labels

    config = RefineConfig(band=0.5, steps=2, samples=3, seed=4, branches=2, hold=6)
    refine(dataset, "bottles4-initial", config, progress=False)
    assert validate_dataset(dataset) == []
    version = open_dataset(dataset)
    delta = version.part("r001")
    overrides = version.overrides()
    assert np.all(overrides["part"] == delta.index)
    labels = current_labels(version)[delta.index]
    context, ends = delta.read("episodes/context"), delta.ends
    starts = np.concatenate([[0], ends[:-1]])
    states = delta.read("steps/sim_state")
    transitions = []
    for start, c, end in zip(starts, context, ends):
        assert not states[start : start + c].any()  # context rows: history only
        assert np.all(states[start + c : end].any(axis=1))  # every other row can be restored
        transitions += list(range(start + c, end - 1))
    assert sorted(set(overrides["step"].tolist())) == transitions  # every new transition, and only those
    for row in transitions:
        world = ClutterWorld(delta.scene_spec(delta.episode_of_row(row)), delta.scene_config)
        world.set_state(states[row + 1])
        peak = world.tilts()
        for _ in range(6):
            world.step(np.zeros(2))
            peak = np.maximum(peak, world.tilts())
        np.testing.assert_array_equal(labels[row], (peak >= np.radians(15.0)).astype(np.int8))
