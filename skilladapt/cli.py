"""The ``skilladapt`` command line.

The core registers the commands that need nothing but the core (``version``, ``mock-demo``).
Everything else plugs in through the ``skilladapt.commands`` entry-point group, so the core never
imports the simulator: ``skilladapt.sim`` registers ``demo`` and ``bench`` there, for instance.
An entry point names a function ``register(subparsers)`` that adds one or more sub-commands,
each with ``set_defaults(func=...)`` taking the parsed ``argparse.Namespace`` and returning an
exit code; ``set_defaults(passthrough=True)`` hands the command's own arguments over unparsed in
``args.rest``.
"""

from __future__ import annotations

import argparse
import logging
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points

import numpy as np

from skilladapt import __version__

ENTRY_POINT_GROUP = "skilladapt.commands"


def _cmd_version(args: argparse.Namespace) -> int:
    print(f"skilladapt {__version__}")
    return 0


def _cmd_mock_demo(args: argparse.Namespace) -> int:
    """Adapt a recorded skill to a new grasp on a kinematic mock rig and report the tool error."""
    from skilladapt.adaptation.adapter import GraspAdapter
    from skilladapt.adaptation.aligner import Alignment
    from skilladapt.adaptation.skills import DomeSkill, TwistSequence
    from skilladapt.geometry import se3

    rng = np.random.default_rng(args.seed)
    R_eef_obj = se3.from_xyz_rotvec([0.0, 0.0, 0.02, 0.0, 0.0, 0.0])
    held = {"grasp": R_eef_obj}

    class KnownGraspAligner:  # stands in for a trained aligner: knows the grasp held now
        def align(self, robot: object, camera: object) -> Alignment:
            return Alignment(R_eef_obj @ se3.inverse(held["grasp"]), 1.0, {"aligner": "known-grasp"})

    adapter = GraspAdapter({"hammer": KnownGraspAligner()})
    S = se3.from_xyz_rotvec([0.03, 0.0, 0.0, 0.0, 0.3, 0.0])
    D = S @ se3.random_uniform_box(rng, [0.05, 0.0, 0.01], [0.0, np.pi / 2, 0.0])
    T0 = se3.from_xyz_rotvec([0.6, 0.0, 0.3, np.pi, 0.0, 0.0])
    poses = [T0]
    for _ in range(50):
        poses.append(poses[-1] @ se3.exp(np.r_[0.002, 0.0, 0.003 * np.sin(len(poses) / 5), 0, 0.01, 0]))
    skill = DomeSkill(T0, TwistSequence.from_world_poses(np.array(poses), 0.02))

    held["grasp"] = S
    adapter.record_skill_grasp("hammer_nail", "hammer", robot=None, camera=None)  # type: ignore[arg-type]
    held["grasp"] = D
    adapter.deploy("hammer", robot=None, camera=None)  # type: ignore[arg-type]
    corr = adapter.correction("hammer_nail")
    tool_skill = skill.world_poses() @ S
    tool_plain = skill.world_poses() @ D
    tool_adapted = adapter.adapt("hammer_nail", skill).world_poses() @ D  # type: ignore[union-attr]
    err_plain = np.linalg.norm(tool_plain[:, :3, 3] - tool_skill[:, :3, 3], axis=-1).max() * 1000
    err_adapted = np.linalg.norm(tool_adapted[:, :3, 3] - tool_skill[:, :3, 3], axis=-1).max() * 1000
    print(f"corrective transform: {corr.translation_m * 1000:.1f} mm, {np.degrees(corr.rotation_rad):.1f} deg")
    print(f"tool path error without adaptation: {err_plain:.1f} mm")
    print(f"tool path error with adaptation:    {err_adapted:.2e} mm")
    return 0 if err_adapted < 1e-6 else 1


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="skilladapt", description=__doc__.splitlines()[0])
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("version", help="print the version")
    p.set_defaults(func=_cmd_version)
    p = sub.add_parser("mock-demo", help="adapt a skill to a new grasp on a kinematic mock rig (no simulator)")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_mock_demo)
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            ep.load()(sub)
        except ImportError as exc:  # an optional part (e.g. the simulator) is not installed
            p = sub.add_parser(ep.name, help=f"(unavailable: {exc})")
            p.set_defaults(func=lambda a, _e=exc, _n=ep.name: _unavailable(_n, _e))
    return parser


def _unavailable(name: str, exc: Exception) -> int:
    print(f"skilladapt {name}: unavailable because an optional dependency is missing: {exc}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if getattr(args, "passthrough", False):  # the command parses its own arguments
        args.rest = list(getattr(args, "rest", [])) + extra
    elif extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING, format="%(levelname)s %(name)s: %(message)s"
    )
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
