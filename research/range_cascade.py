"""The range cascade (issue 17): the ``wide`` models' f brings the grasp into the ``default`` models' range.

A study, not shipped (research/README.md). Bench providers (``--provider research.range_cascade:NAME``)
over the cached learned models (trained if missing): ``default`` and ``wide`` are the two presets'
aligners unchanged; ``cascade`` is :class:`skilladapt.learning.align.cascade.CascadeAligner` with
the wide set as the outer stage (f alone, at most 3 s) and the default set as the inner one (from
the outer's estimate, the rest of the paper's 5 s). Run each into its own ``--out`` folder (the
result cache does not key trials by provider), on the ``tune`` split to choose::

    skilladapt bench peg --methods rgb --tasks peg_2mm peg_12mm --trials 20 --split tune --seed 0 \\
        --workers 2 --provider research.range_cascade:cascade --out out/cascade/cascade
"""

from __future__ import annotations

from typing import Any

from skilladapt.learning.align.cascade import CascadeAligner
from skilladapt.sim.experiments.methods import BUDGET_S, learned_provider


def default(object_name: str, modality: str) -> Any:
    return learned_provider(object_name, modality, preset="default")


def wide(object_name: str, modality: str) -> Any:
    return learned_provider(object_name, modality, preset="wide")


def _cascade(object_name: str, modality: str, outer_budget_s: float, inner_budget_s: float | None = None) -> Any:
    outer, _ = learned_provider(object_name, modality, preset="wide")
    inner, segment = learned_provider(object_name, modality, preset="default")
    cascade = CascadeAligner(
        outer,  # type: ignore[arg-type]
        inner,  # type: ignore[arg-type]
        time_budget_s=BUDGET_S,
        outer_budget_s=outer_budget_s,
        inner_budget_s=inner_budget_s,
    )
    return cascade, segment


def cascade(object_name: str, modality: str) -> Any:
    """The outer stage at most 3 s, the inner one what is left, at most its own 2 s."""
    return _cascade(object_name, modality, 3.0)


def cascade2(object_name: str, modality: str) -> Any:
    """The outer stage at most 2 s, the inner one what is left, at most its own 2 s."""
    return _cascade(object_name, modality, 2.0)


def cascade2_3(object_name: str, modality: str) -> Any:
    """The outer stage at most 2 s, the inner one all that is left (about 3 s)."""
    return _cascade(object_name, modality, 2.0, 3.0)
