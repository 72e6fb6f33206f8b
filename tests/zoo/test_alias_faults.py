"""Zoo names and aliases under attack or a crash (issue 35, rows 7 to 9): a name or alias is an
exact ASCII identifier wherever it is written or looked up; an alias is what the weights' record
claims, never the card's text alone; and a rewrite killed at any of its crash points leaves one
alias state that loading by name, resolving an alias and the two-claims check all agree on."""

import importlib
import inspect
import json
import os
import re
import shutil
import subprocess
import sys

import pytest
from safetensors import safe_open
from safetensors.torch import load_file, save_file

from dcbf_zoo.files import CRASH_ENV, file_sha256
from dcbf_zoo.zoo.load import BarrierLoadError, alias_entries, check_zoo, default_cards_dir, load_barrier, zoo_entries
from dcbf_zoo.zoo.publish import PublishError, publish, rewrite_record
from dcbf_zoo.zoo.record import CARD, METADATA_KEY, PENDING_CARD, WEIGHTS

A, B = "bottles4-initial", "bottles4-refined-s0.01"
CYRILLIC = "re\u0441ommended"  # a Cyrillic es where the Latin c should be: looks like "recommended"
NOT_NAMES = ["recommended\n", "../x", CYRILLIC, "", "x/y", "Recommended", " recommended", "recommended ", "a", "x" * 82, "caf\u00e9"]


@pytest.fixture
def zoo(tmp_path):
    """Two shipped barriers copied into a zoo folder of their own (the shipped zoo stays as it is)."""
    for name in (A, B):
        shutil.copytree(default_cards_dir() / name, tmp_path / "zoo" / name)
    return tmp_path / "zoo"


def one_line_naming(error: BaseException, value) -> str:
    message = str(error)
    assert "\n" not in message and repr(value) in message and "expected" in message, message
    return message


# -- 7: names and aliases are exact identifiers ----------------------------------------


@pytest.mark.parametrize("alias", NOT_NAMES)
def test_a_rewrite_refuses_an_alias_that_is_not_exactly_a_zoo_name_and_writes_nothing(zoo, alias):
    before = {p.name: p.read_bytes() for p in (zoo / A).iterdir()}
    with pytest.raises(PublishError) as refused:
        rewrite_record(A, zoo, aliases=[alias])
    assert "[a-z0-9][a-z0-9._-]{1,80}" in one_line_naming(refused.value, alias)  # the pattern expected
    assert {p.name: p.read_bytes() for p in (zoo / A).iterdir()} == before


@pytest.mark.parametrize("aliases", [[None], [3], "recommended", [A], ["recommended", "recommended"]])
def test_a_rewrite_refuses_aliases_that_are_not_a_list_of_other_distinct_names(zoo, aliases):
    with pytest.raises(PublishError, match="expected") as refused:
        rewrite_record(A, zoo, aliases=aliases)
    assert "\n" not in str(refused.value)
    assert load_barrier(A, zoo).record.aliases == []


@pytest.mark.parametrize("name", ["test-tiny\n", "test-" + CYRILLIC, "", "x/y"])
def test_publish_refuses_a_name_that_is_not_exactly_a_zoo_name_before_reading_anything(tmp_path, name):
    with pytest.raises(PublishError) as refused:
        publish(tmp_path / "never-read.ckpt", name, cards_dir=tmp_path / "cards")
    one_line_naming(refused.value, name)
    assert not (tmp_path / "cards").exists()


@pytest.mark.parametrize("alias", ["recommended\n", CYRILLIC])
def test_publish_refuses_an_alias_that_is_not_exactly_a_zoo_name(tmp_path, alias):
    with pytest.raises(PublishError) as refused:
        publish(tmp_path / "never-read.ckpt", "test-tiny", cards_dir=tmp_path / "cards", aliases=[alias])
    one_line_naming(refused.value, alias)


@pytest.mark.parametrize("reference", ["recommended\n", CYRILLIC, "", "recommended ", "bottles4-initial\n"])
def test_load_barrier_refuses_a_reference_that_is_not_exactly_a_zoo_name(zoo, reference):
    with pytest.raises(BarrierLoadError, match="is not a zoo name") as refused:
        load_barrier(reference, zoo)
    assert "[a-z0-9][a-z0-9._-]{1,80}" in one_line_naming(refused.value, reference)


def forge_aliases(folder, aliases: list) -> None:
    """Give the weights' record and the card these aliases, the checksum resealed: what someone who
    edits the files by hand, past `rewrite_record`'s checks, leaves."""
    path = folder / WEIGHTS
    old = file_sha256(path)
    with safe_open(str(path), framework="pt") as handle:
        metadata = handle.metadata()
    record = json.loads(metadata[METADATA_KEY])
    record["aliases"] = aliases
    save_file(load_file(str(path)), str(path), metadata={**metadata, METADATA_KEY: json.dumps(record, sort_keys=True)})
    card = (folder / CARD).read_text().replace(old, file_sha256(path))
    claims = "".join(f"  - {json.dumps(a)}\n" for a in aliases)
    (folder / CARD).write_text(card.replace("\ndcbf:\n", f"\ndcbf:\n  aliases:\n{claims}", 1))


def test_a_forged_record_claiming_recommended_and_a_newline_is_refused_and_claims_nothing(zoo):
    rewrite_record(A, zoo, aliases=["recommended"])
    forge_aliases(zoo / B, ["recommended\n"])
    assert alias_entries(zoo) == {"recommended": zoo / A}
    assert load_barrier("recommended", zoo).record.name == A
    with pytest.raises(BarrierLoadError, match="is not a zoo name"):
        load_barrier("recommended\n", zoo)
    with pytest.raises(BarrierLoadError, match=r"alias 'recommended\\n' of 'bottles4-refined-s0.01': not a zoo name; expected"):
        load_barrier(B, zoo)


# -- 8: an alias is what the weights' record claims ------------------------------------


def claim_in_card_text(folder, where: str) -> None:
    """Add `aliases: [recommended]` to the card's front matter only; the weights are untouched."""
    card = (folder / CARD).read_text()
    if where == "dcbf":
        card = card.replace("\ndcbf:\n", "\ndcbf:\n  aliases:\n  - recommended\n", 1)
    else:
        card = "---\naliases:\n- recommended\n" + card[4:]
    (folder / CARD).write_text(card)


@pytest.mark.parametrize("where", ["dcbf", "top"])
def test_an_alias_claimed_in_a_cards_text_alone_is_not_honoured(zoo, where):
    claim_in_card_text(zoo / A, where)
    assert alias_entries(zoo) == {}
    with pytest.raises(BarrierLoadError, match="no published barrier 'recommended'"):
        load_barrier("recommended", zoo)


def test_an_alias_claimed_in_a_cards_text_alone_does_not_hide_the_shipped_recommended(zoo, monkeypatch, tmp_path):
    monkeypatch.setenv("DCBF_ZOO_CARDS", str(zoo))
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path / "xdg"))
    shipped = alias_entries(default_cards_dir())["recommended"].name
    claim_in_card_text(zoo / A, "dcbf")
    assert load_barrier("recommended").record.name == shipped


def test_a_card_whose_aliases_disagree_with_its_weights_record_is_refused_saying_so(zoo):
    claim_in_card_text(zoo / A, "dcbf")
    message = r"the card's aliases \(\['recommended'\]\) disagrees with the weights' \(\[\]\)"
    with pytest.raises(BarrierLoadError, match=message):
        load_barrier(A, zoo)
    assert re.search(message, check_zoo(zoo)[1][A])


def test_a_card_that_drops_its_records_alias_is_refused_and_the_record_still_decides(zoo):
    rewrite_record(A, zoo, aliases=["recommended"])
    card = zoo / A / CARD
    card.write_text(card.read_text().replace("  aliases:\n  - recommended\n", "", 1))
    with pytest.raises(BarrierLoadError, match=r"the card's aliases \(\[\]\) disagrees with the weights' \(\['recommended'\]\)"):
        load_barrier(A, zoo)
    assert alias_entries(zoo) == {}  # a barrier that does not load claims nothing


# -- 9: a rewrite killed at any of its crash points ------------------------------------

PUBLISH = importlib.import_module("dcbf_zoo.zoo.publish")


def crash_points(code) -> list[str]:
    return re.findall(r'crash_point\("([^"]+)"\)', inspect.getsource(code))


CRASH_POINTS = crash_points(PUBLISH.write_published)
"""Where a rewrite of the pair can be killed; a rewrite of a shipped card copies it first (`COPY_POINTS`)."""
COPY_POINTS = crash_points(PUBLISH.copy_into_user_zoo)


def test_the_rewrite_has_the_crash_points_this_file_kills_it_at():
    assert CRASH_POINTS == ["barrier-pair-staged", "barrier-weights-renamed"] and COPY_POINTS == ["barrier-copy-staged"]
    assert sorted(crash_points(PUBLISH)) == sorted(COPY_POINTS + CRASH_POINTS)  # no other in the module


def rewrite_aliases(zoo, name: str, aliases: list[str], crash_at: str | None) -> subprocess.CompletedProcess:
    """`rewrite_record(name, zoo, aliases=...)` in a real process of its own, killed at `crash_at`."""
    env = {k: v for k, v in os.environ.items() if k != CRASH_ENV}
    if crash_at:
        env[CRASH_ENV] = crash_at
    code = f"from dcbf_zoo.zoo.publish import rewrite_record; rewrite_record({name!r}, {str(zoo)!r}, aliases={aliases!r})"
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=300)


def claims_by_name(zoo) -> dict[str, list[str]]:
    """Who claims `recommended`, as the barriers loaded by their names say."""
    claims: dict[str, list[str]] = {}
    for name in zoo_entries(zoo):
        for alias in load_barrier(name, zoo).record.aliases:
            claims.setdefault(alias, []).append(name)
    return claims


def assert_one_alias_state(zoo) -> dict[str, list[str]]:
    """Loading by name, resolving `recommended` and the two-claims check agree."""
    claims = claims_by_name(zoo)
    claimants = claims.get("recommended", [])
    if len(claimants) > 1:
        with pytest.raises(BarrierLoadError, match=f"both {claimants[0]!r} and {claimants[1]!r} claim the alias 'recommended'"):
            load_barrier("recommended", zoo)
    elif claimants:
        assert alias_entries(zoo) == {"recommended": zoo / claimants[0]}
        assert load_barrier("recommended", zoo).record.name == claimants[0]
    else:
        assert alias_entries(zoo) == {}
        with pytest.raises(BarrierLoadError, match="no published barrier 'recommended'"):
            load_barrier("recommended", zoo)
    return claims


SCENARIOS = {
    "claim": ([], A, ["recommended"]),  # nobody claims it; A's rewrite claims it
    "second-claim": ([A], B, ["recommended"]),  # A claims it; B's rewrite claims it too
    "give-up": ([A], A, []),  # A claims it; A's rewrite gives it up
}


@pytest.mark.parametrize("point", CRASH_POINTS)
@pytest.mark.parametrize("scenario", sorted(SCENARIOS))
def test_a_rewrite_of_aliases_killed_at_a_crash_point_leaves_one_alias_state(zoo, scenario, point):
    claimed_before, name, aliases = SCENARIOS[scenario]
    for claimant in claimed_before:
        rewrite_record(claimant, zoo, aliases=["recommended"])
    before = assert_one_alias_state(zoo)

    killed = rewrite_aliases(zoo, name, aliases, crash_at=point)
    assert killed.returncode == 75, killed.stderr[-2000:]

    after = assert_one_alias_state(zoo)
    new = load_barrier(name, zoo).record.aliases == aliases
    assert after == before or new, (before, after)  # the old state, or the new one rolled forward


def test_a_rewrite_of_aliases_rerun_after_a_crash_finishes_it(zoo):
    rewrite_record(A, zoo, aliases=["recommended"])
    assert rewrite_aliases(zoo, B, ["recommended"], crash_at=CRASH_POINTS[-1]).returncode == 75
    assert rewrite_aliases(zoo, B, [], crash_at=None).returncode == 0  # B gives it back up
    assert assert_one_alias_state(zoo) == {"recommended": [A]}
    assert not [p.name for p in (zoo / B).iterdir() if p.name.startswith(".")]  # no pending card, no staged weights
    assert PENDING_CARD.startswith(".")


def test_a_rewrite_killed_again_after_a_rewrite_killed_between_its_renames_keeps_one_loadable_state(zoo):
    # the first kill leaves the new weights vouched for by the pending card alone; the second
    # rewrite's staging must not overwrite that card before the first is finished
    assert rewrite_aliases(zoo, A, ["recommended"], crash_at="barrier-weights-renamed").returncode == 75
    assert rewrite_aliases(zoo, A, [], crash_at="barrier-pair-staged").returncode == 75
    assert assert_one_alias_state(zoo) == {"recommended": [A]}  # the first rewrite's state, rolled forward
    assert rewrite_aliases(zoo, A, [], crash_at=None).returncode == 0  # and a rerun finishes
    assert assert_one_alias_state(zoo) == {}


@pytest.mark.parametrize("point", COPY_POINTS + CRASH_POINTS)
def test_a_rewrite_of_an_installed_wheels_card_killed_at_a_crash_point_leaves_the_users_zoo_whole(tmp_path, point):
    wheel = tmp_path / "site-packages" / "dcbf_zoo" / "_shipped"  # an installed wheel's zoo, which a rewrite copies
    shutil.copytree(default_cards_dir() / A, wheel / "cards" / A)
    own = tmp_path / "xdg" / "dcbf_zoo" / "cards"
    env = {k: v for k, v in os.environ.items() if k != CRASH_ENV}
    env.update(DCBF_ZOO_CARDS=str(wheel / "cards"), XDG_DATA_HOME=str(tmp_path / "xdg"))
    code = f"import importlib, pathlib; p = importlib.import_module('dcbf_zoo.zoo.publish'); p.SHIPPED = pathlib.Path({str(wheel)!r}); p.rewrite_record({A!r}, aliases=['recommended'])"
    run = lambda crash_at: subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={**env, **({CRASH_ENV: crash_at} if crash_at else {})}, timeout=300)

    killed = run(point)
    assert killed.returncode == 75, killed.stderr[-2000:]
    entries = zoo_entries(own)
    assert list(entries) == ([] if point in COPY_POINTS else [A])  # the copy is whole, or not in the zoo
    assert assert_one_alias_state(own) in ({}, {"recommended": [A]})
    assert run(None).returncode == 0
    assert assert_one_alias_state(own) == {"recommended": [A]}
