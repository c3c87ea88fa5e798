"""docs/cli.md, the CLI reference, stays true: every command has a section naming each of its
options, and every example command parses."""

from __future__ import annotations

import argparse
import importlib
import re
import shlex
from pathlib import Path

import pytest

from skilladapt import cli

DOC = Path(__file__).resolve().parents[2] / "docs" / "cli.md"
#: commands that parse their own arguments, and the module whose parser they hand them to
PASSTHROUGH = {
    "sim-bench": "skilladapt.sim.bench",
    "task-eval": "skilladapt.sim.tasks.evaluate",
    "bench confidence": "skilladapt.sim.confidence",
    "bench rig-check": "skilladapt.sim.rig_check",
}


def _sections() -> dict[str, str]:
    """``{command: section text}``; a heading ``skilladapt bench accuracy | peg | tasks`` names three."""
    out: dict[str, str] = {}
    parts = re.split(r"^## skilladapt (.+)$", DOC.read_text(encoding="utf-8"), flags=re.M)
    for head, body in zip(parts[1::2], parts[2::2], strict=True):
        words = head.split(" | ")
        prefix = words[0].rsplit(" ", 1)[0] + " " if " " in words[0] else ""
        for i, w in enumerate(words):
            out[w if i == 0 else prefix + w] = body
    return out


def _leaf_parsers(parser: argparse.ArgumentParser, name: str = ""):
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs and name:
        yield name, parser
    for action in subs:
        for sub_name, sub in action.choices.items():
            yield from _leaf_parsers(sub, f"{name} {sub_name}".strip())


def _passthrough_parser(module: str) -> argparse.ArgumentParser:
    """The parser a passthrough module builds (captured from its main)."""
    captured: list[argparse.ArgumentParser] = []
    real = argparse.ArgumentParser.parse_args

    def grab(self, *a, **k):
        captured.append(self)
        raise SystemExit(0)

    argparse.ArgumentParser.parse_args = grab  # type: ignore[method-assign]
    try:
        with pytest.raises(SystemExit):
            importlib.import_module(module).main([])
    finally:
        argparse.ArgumentParser.parse_args = real  # type: ignore[method-assign]
    return captured[0]


def test_every_command_has_a_section_naming_its_options():
    sections = _sections()
    for name, p in _leaf_parsers(cli.build_parser()):
        assert name in sections, f"docs/cli.md has no section for skilladapt {name}"
        if name in PASSTHROUGH:
            p = _passthrough_parser(PASSTHROUGH[name])
        for action in p._actions:
            for opt in action.option_strings:
                if opt in ("-h", "--help"):
                    continue
                assert f"`{opt}" in sections[name], f"docs/cli.md, skilladapt {name}: {opt} is not described"


def test_every_example_parses():
    parser = cli.build_parser()
    blocks = re.findall(r"```bash\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.S)
    examples = [ln for block in blocks for ln in block.splitlines()]
    assert len(examples) >= 15
    for line in examples:
        words = shlex.split(line)
        assert words[0] == "skilladapt", line
        name = next((k for k in PASSTHROUGH if " ".join(words[1:]).startswith(k)), None)
        if name is not None:
            p = _passthrough_parser(PASSTHROUGH[name])
            p.parse_args(words[1 + len(name.split()) :])
            continue
        args, extra = parser.parse_known_args(words[1:])
        assert not extra and callable(args.func), line
