"""Study: a range cascade whose inner stage starts at the reference pose when the outer stage's
estimate already lies inside the inner models' trained range.

A study, not shipped (research/README.md). On the test split the hammer's cascade lost three trials
at 13-33° of grasp change that its default set alone, started at the reference, had won (7-13 mm off
against 4-5 mm; docs/results/honest_rig.md, *Five of the six tasks as range cascades*). Here the
product cascade (``--preset cascade``, as loaded) runs its outer stage as usual; when that estimate
lies inside ``MARGIN`` x the inner set's range box, the inner stage servos from the reference with
no prior (the default set's own alignment, in the time left); otherwise it servos from the prior as
the product does. ``INNER_AT_REFERENCE_MARGIN`` (default 1.0) sets the margin. ::

    skilladapt bench tasks --methods rgb --tasks hammer bread spoon wrench glass --trials 20 \\
        --split tune --seed 0 --workers 2 --grasp-family planar \\
        --provider research.inner_at_reference:cascade --out out/inner_ref/tune
"""

from __future__ import annotations

import os
from typing import Any

from skilladapt.adaptation.aligner import Alignment
from skilladapt.errors import AlignmentError
from skilladapt.learning.align.cascade import CascadeAligner
from skilladapt.learning.align.servo import DECLARED
from skilladapt.protocols import Camera, Robot
from skilladapt.sim.experiments.methods import learned_provider


class InnerAtReference(CascadeAligner):
    """:class:`CascadeAligner` whose inner stage drops the prior when it is inside the inner range."""

    margin: float = 1.0

    def align(
        self, robot: Robot, camera: Camera, *, start_offset: Any = None, grasp_family: Any = DECLARED
    ) -> Alignment:
        family = self.grasp_family if grasp_family is DECLARED else grasp_family
        t0 = robot.now()
        first = self.outer.align(robot, camera, start_offset=start_offset, grasp_family=family)
        left = min(self.inner_budget_s, self.time_budget_s - (robot.now() - t0))
        inside = bool(self.inner.coarse.ranges.contains(first.X_eef[None], self.margin)[0])
        info: dict[str, Any] = {"aligner": "cascade", "inner_at_reference": inside}
        if left <= 0:
            return Alignment(first.X_eef, first.confidence, {**first.info, **info, "inner_failure": "no time left"})
        try:
            second = self.inner.with_time_budget(float(left)).align(
                robot, camera, prior=None if inside else first.X_eef, grasp_family=family
            )
        except AlignmentError as e:
            return Alignment(first.X_eef, first.confidence, {**first.info, **info, "inner_failure": str(e)})
        out = {**second.info, **info, "robot_seconds": round(robot.now() - t0, 4)}
        conf = second.confidence
        if self.confidence_model is not None:
            signals = second.info.get("signals", {})
            conf, out["flags"] = self.confidence_model.score(signals if isinstance(signals, dict) else {})
        return Alignment(second.X_eef, conf, out)


def cascade(object_name: str, modality: str) -> Any:
    product, segment = learned_provider(object_name, modality, preset="cascade")
    if not isinstance(product, CascadeAligner):
        raise TypeError(f"{object_name}: the cascade preset did not load a CascadeAligner ({type(product).__name__})")
    study = InnerAtReference.__new__(InnerAtReference)
    study.__dict__.update(product.__dict__)
    study.margin = float(os.environ.get("INNER_AT_REFERENCE_MARGIN", "1.0"))
    return study, segment
