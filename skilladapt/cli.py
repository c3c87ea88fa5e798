"""The skilladapt command line (reference: docs/cli.md).

The core provides the commands that need nothing but the core: ``collect``, ``train``, ``align`` and
``calibrate`` on any rig (``--rig MODULE:FACTORY``, :mod:`skilladapt.commands.rig`), ``models``,
``version`` and ``mock-demo``. Everything else plugs in through the ``skilladapt.commands``
entry-point group, so the core never imports the simulator: ``skilladapt.sim`` adds ``demo``,
``bench``, ``sim-bench`` and ``task-eval`` there, and registers its rig as the default. An entry
point names a function ``register(subparsers)`` that adds one or more sub-commands, each with
``set_defaults(func=...)`` taking the parsed ``argparse.Namespace`` and returning an exit code;
``set_defaults(passthrough=True)`` hands the command's own arguments over unparsed in ``args.rest``.
"""

from __future__ import annotations

import argparse
import logging
import re
import sys
from collections.abc import Sequence
from importlib.metadata import entry_points
from typing import Any

import numpy as np

from skilladapt import __version__
from skilladapt.commands import learn, models
from skilladapt.commands import rig as rigs
from skilladapt.errors import SkillAdaptError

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


_RST = (
    (re.compile(r":[a-z]+:`~?(?:[\w.]*\.)?([^`<]+?)(?: <[^>]+>)?`"), r"\1"),  # :mod:`a.b` -> b, :func:`~a.f` -> f
    (re.compile(r"``([^`]+)``"), r"\1"),
    (re.compile(r"`([^`]+)`_?"), r"\1"),
)


def plain(text: str) -> str:
    """Help text without reStructuredText markup (roles and literals become their plain words)."""
    for pattern, repl in _RST:
        text = pattern.sub(repl, text)
    return text


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """Plain help: no reStructuredText, descriptions kept as written, choices and defaults listed."""

    def _format_text(self, text: str) -> str:
        return super()._format_text(plain(text))

    def _expand_help(self, action: argparse.Action) -> str:
        return plain(super()._expand_help(action))

    def _get_help_string(self, action: argparse.Action) -> str:
        h = action.help or ""
        if action.choices is not None and not isinstance(action, argparse._SubParsersAction):
            listed = all(str(c) in h for c in action.choices)
            if not listed:
                h += f" (choices: {', '.join(map(str, action.choices))})"
        return h


def _subparsers(parser: argparse.ArgumentParser) -> Any:
    """``add_subparsers`` whose parsers all use :class:`HelpFormatter`."""
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    add = sub.add_parser

    def add_parser(name: str, **kw: Any) -> argparse.ArgumentParser:
        kw.setdefault("formatter_class", HelpFormatter)
        if "help" in kw and "description" not in kw and kw.get("add_help", True):
            kw["description"] = kw["help"]
        p = add(name, **kw)
        _nest(p)
        return p

    sub.add_parser = add_parser  # type: ignore[method-assign]
    return sub


def _nest(parser: argparse.ArgumentParser) -> None:
    """Nested sub-command groups (``bench``, ``models``) get the plain formatter too."""
    orig = parser.add_subparsers

    def add_subparsers(**kw: Any) -> Any:
        group = orig(**kw)
        add = group.add_parser

        def add_parser(name: str, **k: Any) -> argparse.ArgumentParser:
            k.setdefault("formatter_class", HelpFormatter)
            if "help" in k and "description" not in k:
                k["description"] = k["help"]
            p = add(name, **k)
            _nest(p)
            return p

        group.add_parser = add_parser  # type: ignore[method-assign]
        return group

    parser.add_subparsers = add_subparsers  # type: ignore[method-assign]


def _command_and_rig(argv: Sequence[str]) -> tuple[str | None, str | None]:
    """The sub-command named in ``argv`` and its ``--rig`` value (before the full parse)."""
    command = next((a for a in argv if not a.startswith("-")), None)
    spec = None
    for i, a in enumerate(argv):
        if a == "--rig" and i + 1 < len(argv):
            spec = argv[i + 1]
        elif a.startswith("--rig="):
            spec = a.split("=", 1)[1]
    return command, spec


def _add_learning_command(sub: Any, name: str, rig_spec: str | None, with_rig_flags: bool) -> None:
    text, fn = learn.COMMANDS[name]
    p = sub.add_parser(name, help=text)
    p.add_argument(
        "--rig",
        default=None,
        metavar="MODULE:FACTORY",
        help="the rig: FACTORY(**options) returns a Rig (docs/cli.md), or a registered name "
        f"({', '.join(sorted(rigs.registered_rigs())) or 'none registered'}); default: "
        f"{rigs.default_rig() or 'none (the simulator is not installed)'}",
    )
    p.add_argument(
        "--rig-option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="an option passed to the rig factory (repeatable)",
    )
    learn.add_arguments(p, name)
    dests: list[str] = []
    problem: Exception | None = None
    if with_rig_flags:
        try:
            spec = rigs.resolve_spec(rig_spec)
            dests = rigs.add_rig_arguments(spec, p, name)
        except SkillAdaptError as exc:
            problem = exc

    def run(args: argparse.Namespace) -> int:
        if problem is not None:
            raise problem
        spec = rigs.resolve_spec(args.rig)
        options: dict[str, Any] = {d: getattr(args, d) for d in dests}
        options |= rigs.parse_rig_options(args.rig_option)
        return int(fn(rigs.make_rig(spec, options), args))

    p.set_defaults(func=run)


def build_parser(argv: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The parser; ``argv`` (when known) says which rig's own flags the learning commands take
    (all of the default rig's when None)."""
    parser = argparse.ArgumentParser(
        prog="skilladapt", description=plain(__doc__.splitlines()[0]), formatter_class=HelpFormatter
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log at INFO level")
    sub = _subparsers(parser)
    plugins: list[tuple[str, Exception]] = []
    later: list[Any] = []
    for ep in sorted(entry_points(group=ENTRY_POINT_GROUP), key=lambda e: e.name):
        try:
            later.append(ep.load())  # importing a plug-in may register rigs (rigs.register_rig)
        except ImportError as exc:  # an optional part (e.g. the simulator) is not installed
            plugins.append((ep.name, exc))
    command, rig_spec = _command_and_rig(list(argv) if argv is not None else [])
    for name in learn.COMMANDS:
        _add_learning_command(sub, name, rig_spec, with_rig_flags=argv is None or command == name)
    models.register(sub, learn.DEFAULT_MODELS_ROOT)
    p = sub.add_parser("version", help="print the version")
    p.set_defaults(func=_cmd_version)
    p = sub.add_parser("mock-demo", help="adapt a skill to a new grasp on a kinematic mock rig (no simulator)")
    p.add_argument("--seed", type=int, default=0, help="seed of the random grasps (default 0)")
    p.set_defaults(func=_cmd_mock_demo)
    for register in later:
        register(sub)
    for name, exc in plugins:
        p = sub.add_parser(name, help=f"(unavailable: {exc})")
        p.set_defaults(func=lambda a, _e=exc, _n=name: _unavailable(_n, _e))
    return parser


def _unavailable(name: str, exc: Exception) -> int:
    print(f"skilladapt {name}: unavailable because an optional dependency is missing: {exc}", file=sys.stderr)
    return 2


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser(argv)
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
    try:
        return int(args.func(args))
    except SkillAdaptError as exc:
        print(f"skilladapt {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
