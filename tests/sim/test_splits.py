"""The tune and test seed splits are disjoint, and bad input is a typed error."""

from __future__ import annotations

import argparse

import pytest
from hypothesis import given
from hypothesis import strategies as st

from skilladapt.errors import InvalidInputError
from skilladapt.sim import splits


@given(st.integers(0, splits.SPAN - 1), st.integers(0, splits.SPAN - 1))
def test_splits_never_share_a_run_seed(a: int, b: int) -> None:
    assert splits.split_seed("tune", a) != splits.split_seed("test", b)
    assert splits.split_of(splits.split_seed("tune", a)) == "tune"
    assert splits.split_of(splits.split_seed("test", b)) == "test"


@pytest.mark.parametrize(
    "split,seed", [("train", 0), ("test", -1), ("test", splits.SPAN), ("tune", 1.5), ("tune", True)]
)
def test_bad_split_or_seed_is_refused(split: str, seed: object) -> None:
    with pytest.raises(InvalidInputError):
        splits.split_seed(split, seed)  # type: ignore[arg-type]


def test_parser_defaults_to_the_held_out_split() -> None:
    p = argparse.ArgumentParser()
    splits.add_split_arguments(p)
    assert splits.run_seed_of(p.parse_args([])) == splits.SPAN
    assert splits.run_seed_of(p.parse_args(["--split", "tune", "--seed", "3"])) == 3
