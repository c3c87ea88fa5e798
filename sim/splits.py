"""Seed splits: ``tune`` for choosing parameters, ``test`` for the published figures.

Every benchmark (``skilladapt bench accuracy|peg|tasks|confidence|rig-check``) takes
``--split tune|test`` and ``--seed K``; the run seed
is ``split_seed(split, K)``, so the two splits draw disjoint seed ranges (``tune``: ``[0, SPAN)``,
``test``: ``[SPAN, 2·SPAN)``) and a trial of one can never be a trial of the other. Before the
splits existed every figure was made with seed 0, i.e. on the ``tune`` split: the servo gains,
switch points, crop sizes, the calibration rule and the presets were chosen on those seeds.

The benchmarks default to ``test``: what a reader sees is held out. Tune with ``--split tune``.
"""

from __future__ import annotations

import argparse

from skilladapt.errors import InvalidInputError

SPLITS: tuple[str, ...] = ("tune", "test")
#: seeds per split
SPAN = 1_000_000
_BASE = {"tune": 0, "test": SPAN}
DEFAULT_SPLIT = "test"


def split_seed(split: str, seed: int) -> int:
    """The run seed of seed index ``seed`` (``0 <= seed < SPAN``) within ``split``."""
    if split not in _BASE:
        raise InvalidInputError(f"split must be one of {SPLITS}; got {split!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < SPAN:
        raise InvalidInputError(f"seed must be an integer in [0, {SPAN}) within a split; got {seed!r}")
    return _BASE[split] + seed


def split_of(run_seed: int) -> str:
    """The split a run seed belongs to (inverse of :func:`split_seed`)."""
    for name, base in _BASE.items():
        if base <= int(run_seed) < base + SPAN:
            return name
    raise InvalidInputError(f"run seed {run_seed} lies in no split (0 <= seed < {len(_BASE) * SPAN})")


def add_split_arguments(p: argparse.ArgumentParser, *, default_seed: int = 0) -> None:
    """``--split`` and ``--seed`` on a benchmark's parser (read back with :func:`run_seed_of`)."""
    p.add_argument(
        "--split",
        choices=SPLITS,
        default=DEFAULT_SPLIT,
        help=f"seed split (default {DEFAULT_SPLIT}): 'tune' to choose parameters, 'test' for reported figures",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=default_seed,
        help=f"seed index within the split (default {default_seed}); the run seed is split base + index",
    )


def run_seed_of(args: argparse.Namespace) -> int:
    return split_seed(args.split, args.seed)
