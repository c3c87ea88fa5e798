"""The paper's three experiments in simulation, against baselines (docs/design.md §5; paper §V, appendix II).

* ``accuracy`` (:mod:`.accuracy`) — corrective-transform error per object, 4 skill × 5 deployment
  grasps, two protocols: the paper's (EEF displaced by ``M``, the kinematics "lie", true ``C = M⁻¹``)
  and a true regrasp in the gripper;
* ``peg`` and ``tasks`` (:mod:`.tasks`) — success rates of the adapted skills: peg-in-hole at
  2/4/8/12 mm and the six everyday DOME-style tasks, under sampled deployment grasps and fixture poses.

Methods (:mod:`.methods`): the learned ``rgb``/``depth``/``rgbd`` aligners, the ``icp``,
``colored_icp`` and ``correspondence`` baselines (same segmentation, same 5 s servo budget,
calibration from the oracle), ``none`` (C = I) and ``oracle`` (the true C).

Run ``python -m skilladapt.sim.experiments accuracy|peg|tasks --help``; :func:`.cli.register`
plugs the same commands into another CLI. Trials are cached in ``trials.jsonl`` (:mod:`.runner`).
"""

from skilladapt.sim.experiments.methods import METHODS, DisplacedRobot

__all__ = ["METHODS", "DisplacedRobot"]
