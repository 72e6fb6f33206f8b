"""A published barrier's files as an attacker or a crash leaves them: loading refuses in one
`BarrierLoadError` line, quickly, or (after a killed rewrite) loads a whole pair."""

import os
import shutil
import subprocess
import sys
import time

import pytest
import torch
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from dcbf_zoo.files import CRASH_ENV, file_sha256
from dcbf_zoo.zoo import BarrierLoadError, load_barrier
from dcbf_zoo.zoo.load import default_cards_dir
from dcbf_zoo.zoo.record import CARD, PENDING_CARD, WEIGHTS

NAME = "bottles4-initial"


@pytest.fixture
def cards(tmp_path):
    """A copy of one shipped barrier, in a zoo folder of its own (the shipped zoo stays as it is)."""
    shutil.copytree(default_cards_dir() / NAME, tmp_path / "cards" / NAME)
    return tmp_path / "cards"


def reseal(folder, tensors):
    """New tensors under the same metadata, and the card's checksum rewritten to theirs: what an
    attacker who edits both files leaves."""
    path = folder / WEIGHTS
    old = file_sha256(path)
    with safe_open(str(path), framework="pt") as handle:
        metadata = handle.metadata()
    save_file(tensors, str(path), metadata=metadata)
    card = folder / CARD
    card.write_text(card.read_text().replace(old, file_sha256(path)))


# -- 3: weights of another dtype, or not finite ------------------------------------------


@pytest.mark.parametrize("dtype", [torch.float64, torch.float16, torch.int8, torch.bool])
def test_weights_of_another_dtype_are_refused_naming_the_tensor(cards, dtype):
    folder = cards / NAME
    tensors = load_file(str(folder / WEIGHTS))
    key = sorted(tensors)[0]
    tensors[key] = tensors[key].to(dtype)
    reseal(folder, tensors)
    with pytest.raises(BarrierLoadError, match=rf"tensor {key} is {str(dtype)[6:]}; expected float32"):
        load_barrier(NAME, cards)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_weights_that_are_not_finite_are_refused_naming_the_tensor(cards, value):
    folder = cards / NAME
    tensors = load_file(str(folder / WEIGHTS))
    key = sorted(tensors)[-1]
    tensors[key].view(-1)[0] = value
    reseal(folder, tensors)
    with pytest.raises(BarrierLoadError, match=rf"tensor {key} holds non-finite values"):
        load_barrier(NAME, cards)


# -- 2: YAML aliases -------------------------------------------------------------------


def with_front_matter_lines(folder, lines: str) -> None:
    """Put YAML lines at the top of the card's front matter, keeping the rest."""
    card = folder / CARD
    card.write_text("---\n" + lines + card.read_text()[4:])


def billion_laughs(levels: int) -> str:
    lines = ['lol0: &lol0 "lol"']
    for k in range(1, levels + 1):
        lines.append(f"lol{k}: &lol{k} [" + ", ".join([f"*lol{k - 1}"] * 10) + "]")
    return "\n".join(lines) + "\n"


def test_a_card_with_a_yaml_alias_is_refused(cards):
    with_front_matter_lines(cards / NAME, billion_laughs(2))  # small: expands to 100 strings
    with pytest.raises(BarrierLoadError, match=r"YAML alias \*lol0 at line 2; cards may not use aliases"):
        load_barrier(NAME, cards)


def test_a_billion_laughs_card_is_refused_at_once(cards):
    with_front_matter_lines(cards / NAME, billion_laughs(9))  # 10^9 strings once expanded
    started = time.perf_counter()
    with pytest.raises(BarrierLoadError, match=r"cards may not use aliases") as refused:
        load_barrier(NAME, cards)
    assert time.perf_counter() - started < 5
    assert str(cards / NAME / CARD) in str(refused.value) and "\n" not in str(refused.value)


def test_a_card_nested_too_deeply_is_refused(cards):
    with_front_matter_lines(cards / NAME, "deep: " + "[" * 20000 + "]" * 20000 + "\n")
    with pytest.raises(BarrierLoadError, match=r"nested too deeply|not valid YAML"):
        load_barrier(NAME, cards)


# -- 1: a rewrite killed between its two renames ---------------------------------------


def rewrite(cards, summary: str, crash_at: str | None = None) -> subprocess.CompletedProcess:
    """`rewrite_record` in a real process of its own (the path of `benchmark --update-cards` and
    `calibrate --write`), killed at `crash_at` when given."""
    env = {k: v for k, v in os.environ.items() if k != CRASH_ENV}
    if crash_at:
        env[CRASH_ENV] = crash_at
    code = f"from dcbf_zoo.zoo.publish import rewrite_record; rewrite_record({NAME!r}, {str(cards)!r}, summary={summary!r})"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)


@pytest.mark.parametrize("point", ["barrier-pair-staged", "barrier-weights-renamed"])
def test_a_rewrite_killed_between_its_renames_leaves_a_barrier_that_loads_and_a_rerun_finishes(cards, point):
    before = load_barrier(NAME, cards).record.summary
    killed = rewrite(cards, "rewritten", crash_at=point)
    assert killed.returncode == 75, killed.stderr[-2000:]

    # old or new, the pair on disk loads as one barrier
    assert load_barrier(NAME, cards).record.summary == (before if point == "barrier-pair-staged" else "rewritten")

    finished = rewrite(cards, "rewritten")
    assert finished.returncode == 0, finished.stderr[-2000:]
    folder = cards / NAME
    assert load_barrier(NAME, cards).record.summary == "rewritten"
    assert not (folder / PENDING_CARD).exists()
    assert sorted(p.name for p in folder.iterdir()) == [CARD, WEIGHTS]


def test_a_pending_card_that_does_not_vouch_for_the_weights_does_not_hide_a_mismatch(cards):
    folder = cards / NAME
    (folder / PENDING_CARD).write_text((folder / CARD).read_text())  # the old card's checksum
    tensors = load_file(str(folder / WEIGHTS))
    with safe_open(str(folder / WEIGHTS), framework="pt") as handle:
        save_file(tensors, str(folder / WEIGHTS), metadata={**handle.metadata(), "extra": "x"})
    with pytest.raises(BarrierLoadError, match=r"disagrees with the card's"):
        load_barrier(NAME, cards)
