"""The user documentation says only what is true: every README code block runs as written.

- every ```python block of README.md runs (a fresh namespace, the working directory a temporary
  folder); a block of docs/real_rig.md runs too unless the line before it is ``<!-- template -->``
  (code for a real arm and camera): then it must compile and every name it imports, and every
  attribute it reads off an imported name, must exist;
- every ```bash block names commands that exist: scripts in the repository, ``skilladapt <cmd>``
  sub-commands registered with the arguments given (parsed, not run), ``python -m`` modules that
  import, ``python examples/<task>.py`` with the arguments its parser accepts;
- every relative link in README.md and docs/ points at a file of the repository (nothing cites a
  file outside it).
"""

from __future__ import annotations

import ast
import importlib
import importlib.util
import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
RUNNABLE_DOCS = (README, ROOT / "docs" / "real_rig.md")
TEMPLATE_MARK = "<!-- template -->"
FENCE = re.compile(r"^```(\w*)\s*$")


@dataclass(frozen=True)
class Block:
    path: Path
    line: int  # 1-based line of the opening fence
    lang: str
    code: str
    template: bool

    @property
    def where(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.line}"


def blocks(path: Path) -> list[Block]:
    """The fenced code blocks of a Markdown file, in order."""
    out: list[Block] = []
    lines = path.read_text(encoding="utf-8").splitlines()
    i = 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if m is None:
            i += 1
            continue
        start, lang = i, m.group(1)
        j = i + 1
        while j < len(lines) and not lines[j].startswith("```"):
            j += 1
        if j == len(lines):
            raise AssertionError(f"{path.name}:{start + 1}: unclosed code fence")
        prev = next((lines[k].strip() for k in range(start - 1, -1, -1) if lines[k].strip()), "")
        out.append(Block(path, start + 1, lang, "\n".join(lines[start + 1 : j]) + "\n", prev == TEMPLATE_MARK))
        i = j + 1
    return out


def _blocks(lang: str, paths: tuple[Path, ...] = RUNNABLE_DOCS) -> list[Block]:
    return [b for p in paths if p.exists() for b in blocks(p) if b.lang == lang]


PYTHON = _blocks("python")
BASH = _blocks("bash")


def test_the_readme_has_the_blocks_this_test_checks() -> None:
    readme = blocks(README)
    assert any(b.lang == "python" for b in readme), "README.md lost its quickstart"
    cmds = "\n".join(b.code for b in readme if b.lang == "bash")
    assert "bash scripts/demo.sh" in cmds and "bash scripts/test.sh" in cmds, "README.md lost its two commands"
    assert all(b.lang in ("python", "bash", "") for b in readme), "a README block in a language nobody checks"
    assert not any(b.template for b in readme), "README.md blocks run as written: no templates there"


# ------------------------------------------------------------------------------------------- python


def _imported_names(tree: ast.AST) -> dict[str, object]:
    """Every name the code binds by import -> the object it names (raises if one does not exist)."""
    names: dict[str, object] = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                mod = importlib.import_module(a.name)
                if a.asname:
                    names[a.asname] = mod
                else:
                    top = a.name.split(".")[0]
                    names[top] = importlib.import_module(top)
        elif isinstance(node, ast.ImportFrom):
            assert node.module and node.level == 0, "relative imports in documentation"
            mod = importlib.import_module(node.module)
            for a in node.names:
                if hasattr(mod, a.name):
                    names[a.asname or a.name] = getattr(mod, a.name)
                else:  # a submodule
                    names[a.asname or a.name] = importlib.import_module(f"{node.module}.{a.name}")
    return names


def _check_attributes(tree: ast.AST, names: dict[str, object], where: str) -> None:
    """``a.b.c`` with ``a`` an imported name: each attribute exists."""

    def chain(node: ast.AST) -> list[str] | None:
        parts: list[str] = []
        while isinstance(node, ast.Attribute):
            parts.append(node.attr)
            node = node.value
        if isinstance(node, ast.Name):
            return [node.id, *reversed(parts)]
        return None

    for node in ast.walk(tree):
        if not isinstance(node, ast.Attribute) or not isinstance(node.ctx, ast.Load):
            continue
        c = chain(node)
        if c is None or c[0] not in names:
            continue
        obj = names[c[0]]
        for k, attr in enumerate(c[1:], 1):
            if not hasattr(obj, attr):
                sub = f"{getattr(obj, '__name__', '')}.{attr}"
                if hasattr(obj, "__path__") and importlib.util.find_spec(sub) is not None:  # a package's submodule
                    obj = importlib.import_module(sub)
                    continue
                raise AssertionError(f"{where}: {'.'.join(c[: k + 1])} does not exist")
            obj = getattr(obj, attr)


@pytest.mark.parametrize("block", [b for b in PYTHON if not b.template], ids=lambda b: b.where)
def test_python_block_runs(block: Block, tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    monkeypatch.chdir(tmp_path)
    code = compile(block.code, block.where, "exec")
    exec(code, {"__name__": "__readme__"})  # the documentation's own code, run as a user would
    capsys.readouterr()


@pytest.mark.parametrize("block", [b for b in PYTHON if b.template], ids=lambda b: b.where)
def test_template_block_names_exist(block: Block) -> None:
    """A template's imports resolve, and so does every attribute it reads off an imported name (the
    names imported by the templates before it in the same file count: a page's templates read as one)."""
    names: dict[str, object] = {}
    for b in PYTHON:
        if b.path == block.path and b.template and b.line <= block.line:
            names.update(_imported_names(ast.parse(b.code, b.where)))
    _check_attributes(ast.parse(block.code, block.where), names, block.where)


# --------------------------------------------------------------------------------------------- bash


def _commands(block: Block) -> list[list[str]]:
    out = []
    for raw in block.code.splitlines():
        line = raw.split(" #", 1)[0].strip() if not raw.lstrip().startswith("#") else ""
        if not line:
            continue
        words = shlex.split(line)
        while words and re.match(r"^[A-Za-z_][A-Za-z0-9_]*=", words[0]):  # VAR=value prefixes
            words = words[1:]
        out.append(words)
    return out


def _skilladapt_parser():
    from skilladapt.cli import build_parser

    return build_parser()


def _check_skilladapt(argv: list[str], where: str) -> None:
    import argparse

    parser = _skilladapt_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert argv and argv[0] in sub.choices, f"{where}: `skilladapt {argv[0] if argv else ''}` is not a command"
    help_text = next((str(c.help) for c in sub._choices_actions if c.dest == argv[0]), "")
    assert not help_text.startswith("(unavailable"), f"{where}: `skilladapt {argv[0]}` is {help_text}"
    try:
        args, extra = parser.parse_known_args(argv)
    except SystemExit as exc:
        raise AssertionError(f"{where}: `skilladapt {' '.join(argv)}` does not parse") from exc
    if not getattr(args, "passthrough", False):
        assert not extra, f"{where}: `skilladapt {argv[0]}` has no options {extra}"


def _check_example(path: Path, argv: list[str], where: str) -> None:
    spec = importlib.util.spec_from_file_location(f"_example_{path.stem}", path)
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert hasattr(mod, "build_parser"), f"{where}: {path.name} has no build_parser()"
    try:
        mod.build_parser().parse_args(argv)
    except SystemExit as exc:
        raise AssertionError(f"{where}: `python {path.relative_to(ROOT)} {' '.join(argv)}` does not parse") from exc


@pytest.mark.parametrize("block", BASH, ids=lambda b: b.where)
def test_bash_block_names_commands_that_exist(block: Block) -> None:
    cmds = _commands(block)
    assert cmds, f"{block.where}: an empty bash block"
    for words in cmds:
        cmd, rest = words[0], words[1:]
        if cmd == "bash":
            assert rest and (ROOT / rest[0]).is_file(), f"{block.where}: no script {rest[:1]}"
        elif cmd == "skilladapt":
            _check_skilladapt(rest, block.where)
        elif cmd in ("python", "python3"):
            if rest[:1] == ["-m"]:
                assert importlib.util.find_spec(rest[1]) is not None, f"{block.where}: no module {rest[1]}"
            else:
                script = ROOT / rest[0]
                assert script.is_file(), f"{block.where}: no script {rest[0]}"
                if script.parent.name == "examples":
                    _check_example(script, rest[1:], block.where)
        else:
            raise AssertionError(f"{block.where}: `{cmd}` is not a command this test knows how to check")


# -------------------------------------------------------------------------------------------- links

LINK = re.compile(r"\]\(([^)\s]+)\)")
DOCS = sorted([README, *(ROOT / "docs").rglob("*.md")])


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_links_stay_inside_the_repository(doc: Path) -> None:
    for target in LINK.findall(doc.read_text(encoding="utf-8")):
        if re.match(r"^[a-z]+://", target) or target.startswith("#") or target.startswith("mailto:"):
            continue
        path = (doc.parent / target.split("#", 1)[0]).resolve()
        assert path.is_relative_to(ROOT), f"{doc.name}: {target} is outside the repository"
        assert path.exists(), f"{doc.name}: {target} does not exist"
