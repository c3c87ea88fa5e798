"""Study: what the arm does between servo steps: each command, the pose the arm reached, and the
simulator's contacts at that moment.

A study, not shipped (research/README.md). It explained the bread's cascade failures at 72-80° of
grasp change (``the EEF left the servo workspace`` with the EEF 2.5-5.5 cm along E y although every
commanded pose lay in the grasp family): the Sawyer's upper arm (``right_l2``) strikes the bread's
fixture under the reference pose, and near joint 2's limit a change of IK branch swings the arm
through it.

``record`` is a model provider for the experiments (``skilladapt bench tasks|peg|accuracy --provider
research.servo_trace:record``); ``TRACE_PRESET`` (default ``default``) picks the model preset (a
provider does not receive ``--preset``) and ``TRACE_LOG`` the JSON-lines file (default
``out/servo_trace.jsonl``), one line per alignment: every ``move``/``servo`` command's target and
reached pose (x, y, z m, rotation vector rad, relative to the reference pose), and the bodies in
contact after it. The contacts are simulator ground truth, read here for diagnosis only, through the
protocol wall's private slot (sim/proxies.py): the aligner never sees them. ::

    TRACE_PRESET=cascade skilladapt bench tasks --tasks bread --methods rgb --trials 20 --split test \\
        --seed 0 --workers 1 --grasp-family planar --provider research.servo_trace:record --out out/trace
    PYTHONPATH=. python -m research.servo_trace out/servo_trace.jsonl
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any

import numpy as np

from skilladapt.geometry import se3
from skilladapt.sim.experiments.methods import learned_provider


def _log_path() -> str:
    return os.environ.get("TRACE_LOG", "out/servo_trace.jsonl")


class _Traced:
    """The robot the aligner is handed, recording what it is told and where it goes."""

    def __init__(self, robot: Any, R_inv: Any, log: list[dict[str, Any]]) -> None:
        self._robot, self._R_inv, self._log = robot, R_inv, log

    def __getattr__(self, name: str) -> Any:
        return getattr(self._robot, name)

    def _rel(self, T: Any) -> list[float]:
        return [round(float(v), 4) for v in se3.to_xyz_rotvec(self._R_inv @ T)]

    def _contacts(self) -> list[str]:
        import mujoco

        world = self._robot._ProtocolRobot__robot.world  # diagnosis only: see the module docstring
        m, d = world.model, world.data
        body = lambda g: mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, int(m.geom_bodyid[g]))  # noqa: E731
        return sorted({f"{body(c.geom1)}|{body(c.geom2)}" for c in d.contact[: d.ncon]})

    def _record(self, cmd: str, T: Any, t0: float) -> None:
        self._log.append(
            {
                "cmd": cmd,
                "t": round(t0, 3),
                "target": self._rel(T),
                "reached": self._rel(self._robot.eef_pose()),
                "contacts": self._contacts(),
            }
        )

    def move_eef_to(self, T: Any, **kw: Any) -> None:
        t0 = self._robot.now()
        self._robot.move_eef_to(T, **kw)
        self._record("move", T, t0)

    def servo_eef(self, T: Any) -> None:
        t0 = self._robot.now()
        self._robot.servo_eef(T)
        self._record("servo", T, t0)


def _traced(aligner: Any) -> Any:
    align, R_inv = aligner.align, se3.inverse(aligner.R_world_eef)

    def traced_align(robot: Any, camera: Any, **kw: Any) -> Any:
        log: list[dict[str, Any]] = []
        try:
            return align(_Traced(robot, R_inv, log), camera, **kw)
        except Exception as e:
            log.append({"error": str(e)})
            raise
        finally:
            with open(_log_path(), "a") as f:
                f.write(json.dumps(log) + "\n")

    aligner.align = traced_align
    return aligner


def record(object_name: str, modality: str) -> Any:
    aligner, segment = learned_provider(object_name, modality, preset=os.environ.get("TRACE_PRESET", "default"))
    return _traced(aligner), segment


def summary(path: str) -> dict[str, Any]:
    """Of a ``record`` log: how far the arm ended from each commanded pose (percentiles over moves
    without a contact), and every alignment with a contact or an error."""
    free, flagged = [], []
    from pathlib import Path

    for i, line in enumerate(Path(path).read_text().splitlines()):
        log = json.loads(line)
        steps = [e for e in log if "cmd" in e]
        for e in steps[1:]:  # the first move is to the start pose, from wherever the arm was
            m, r = se3.pose_distance(se3.from_xyz_rotvec(e["target"]), se3.from_xyz_rotvec(e["reached"]))
            if not e["contacts"]:
                free.append((1e3 * m, float(np.degrees(r))))
        contacts = sorted({c for e in steps for c in e["contacts"]})
        errors = [e["error"] for e in log if "error" in e]
        if contacts or errors:
            flagged.append({"alignment": i, "contacts": contacts, "error": errors[0] if errors else None})
    a = np.array(free) if free else np.zeros((0, 2))
    pct = {str(q): np.percentile(a, q, axis=0).round(2).tolist() for q in (50, 90, 99, 100)} if free else {}
    return {"log": path, "moves_without_contact": len(free), "reached_off_mm_deg_percentiles": pct, "flagged": flagged}


if __name__ == "__main__":
    print(json.dumps(summary(sys.argv[1] if len(sys.argv) > 1 else _log_path()), indent=1))
