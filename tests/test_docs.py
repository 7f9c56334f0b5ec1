"""The docs describe the system as it is: every ``cograsp`` command in README.md and docs/ parses as written, the
cheap ones run, the paths they read exist, and no lab-notebook wording (work sessions, issue letters, scratch
output paths) is left in the docs or the code."""

from __future__ import annotations

import argparse
import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
CODE_DIRS = ("cograsp", "runtime", "drivers", "export", "sim_twin", "learning", "bench", "tests")
#: the handbook's done-when check, as written there
NOTEBOOK = re.compile(r"(first|second|third|[a-z]+th|[0-9]+(st|nd|rd|th)) session|issue [A-H]\b|out/s[0-9]",
                      re.IGNORECASE)
#: commands cheap enough to run here (seconds each): they read configs and write one file
CHEAP = (("--help",), ("scene", "show"), ("candidates",))


def _blocks(text: str) -> list[str]:
    """The contents of the fenced code blocks of a markdown text."""
    return re.findall(r"^```[a-z]*\n(.*?)^```", text, flags=re.MULTILINE | re.DOTALL)


def doc_commands() -> list[tuple[str, list[str]]]:
    """(doc, argv after ``cograsp``) of every ``cograsp`` command line in a code block, continuations joined and
    trailing comments dropped."""
    found = []
    for doc in DOCS:
        for block in _blocks(doc.read_text()):
            for line in block.replace("\\\n", " ").splitlines():
                line = line.strip()
                if line.startswith("$ "):
                    line = line[2:]
                if not line.startswith("cograsp "):
                    continue
                line = line.split(" # ")[0].split("&&")[0]
                argv = shlex.split(line)[1:]
                found.append((doc.relative_to(ROOT).as_posix(), argv))
    return found


COMMANDS = doc_commands()


def _placeholder(argv: list[str]) -> bool:
    """A command written with a placeholder (TASK.yaml, HOST, [--release], ...) is a pattern, not a command."""
    return any(re.search(r"\[|\]|\.\.\.|\bHOST\b|\bDIR\d?\b|\bTASK\b|CONFIG|FOLDER|FILE|NAME|\bI\b", a) for a in argv)


def _parser() -> argparse.ArgumentParser:
    from cograsp.runtime.cli.main import build_parser

    return build_parser()


def test_docs_have_commands():
    assert len(COMMANDS) > 30
    assert ("README.md", ["--help"]) in COMMANDS


@pytest.mark.parametrize("doc,argv", [c for c in COMMANDS if not _placeholder(c[1])],
                         ids=lambda v: " ".join(v) if isinstance(v, list) else v)
def test_doc_command_parses(doc, argv):
    """Every concrete command in the docs names a real subcommand with real options."""
    if argv == ["--help"]:
        return
    _parser().parse_args(argv)


@pytest.mark.parametrize("doc,argv", [c for c in COMMANDS if not _placeholder(c[1])],
                         ids=lambda v: " ".join(v) if isinstance(v, list) else v)
def test_doc_command_inputs_exist(doc, argv):
    """The configs, models and data folders a command reads are in the repository (outputs are not checked)."""
    outputs = {argv[i + 1] for i, a in enumerate(argv[:-1]) if a in ("--out", "--plot", "--json")}
    for a in argv:
        if a in outputs or a.startswith("-"):
            continue
        if re.match(r"^(configs|models|data)/", a) and not a.startswith("data/synthetic"):
            generated = any(a.startswith(o) or o.startswith(a) for o in outputs)
            written_by_docs = any(f"--out {a}" in " ".join(c[1]) for c in COMMANDS)
            assert (ROOT / a).exists() or generated or written_by_docs, f"{doc}: cograsp {' '.join(argv)}: {a}"


def _cheap(argv: list[str]) -> bool:
    return any(tuple(argv[:len(c)]) == c for c in CHEAP) and not _placeholder(argv)


CHEAP_COMMANDS = sorted({tuple(a) for _, a in COMMANDS if _cheap(a)})


def test_cheap_commands_found():
    assert ("--help",) in CHEAP_COMMANDS
    assert any(c[:2] == ("scene", "show") for c in CHEAP_COMMANDS)
    assert any(c[:1] == ("candidates",) for c in CHEAP_COMMANDS)


@pytest.mark.parametrize("argv", CHEAP_COMMANDS, ids=" ".join)
def test_cheap_command_runs(argv, tmp_path):
    """The cheap commands run as written, from the repository root, their outputs redirected to a scratch folder."""
    argv = list(argv)
    outs = []
    for i, a in enumerate(argv[:-1]):
        if a == "--out":
            argv[i + 1] = str(tmp_path / Path(argv[i + 1]).name)
            outs.append(Path(argv[i + 1]))
    cmd = [sys.executable, "-c", "import sys; from cograsp.runtime.cli.main import main; sys.exit(main(sys.argv[1:]))",
           *argv]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    for out in outs:
        assert out.exists() and out.stat().st_size > 0


def _text_files():
    yield from DOCS
    for d in CODE_DIRS:
        for p in sorted((ROOT / d).rglob("*")):
            if p.is_file() and p.suffix in (".py", ".md", ".yaml", ".yml", ".txt", ".toml") \
                    and "__pycache__" not in p.parts:
                yield p


def test_no_notebook_wording():
    """No work sessions, issue letters or scratch output paths in README.md, docs/ or the code."""
    hits = []
    for p in _text_files():
        for n, line in enumerate(p.read_text(errors="replace").splitlines(), 1):
            if NOTEBOOK.search(line):
                hits.append(f"{p.relative_to(ROOT)}:{n}: {line.strip()[:100]}")
    assert not hits, "\n".join(hits)


def test_no_missing_design_notes():
    """The design notes are docs/architecture.md; nothing cites a design file that is not in the repository."""
    name = "DESIGN" + ".md"  # spelt apart so that this file does not cite it
    hits = [str(p.relative_to(ROOT)) for p in _text_files() if name in p.read_text(errors="replace")]
    assert not hits, hits


def test_doc_links_resolve():
    """Relative links between the docs point at files that exist."""
    missing = []
    for doc in DOCS:
        for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", doc.read_text()):
            if re.match(r"^[a-z]+:", target):
                continue
            if not (doc.parent / target).exists():
                missing.append(f"{doc.relative_to(ROOT)}: {target}")
    assert not missing, "\n".join(missing)


def test_the_benchmarks_page_holds_the_current_runs_only():
    """docs/benchmarks.md is the current figures, not their history (that is git's and CHANGELOG.md's)."""
    lines = len((ROOT / "docs/benchmarks.md").read_text().splitlines())
    assert lines < 400, f"docs/benchmarks.md has {lines} lines: keep the current runs only"


def test_data_and_models_hold_only_what_the_readme_ships():
    """Every folder under data/ and every model under models/ is in README.md's "What is shipped" table."""
    readme = (ROOT / "README.md").read_text()
    shipped = readme[readme.index("What is shipped:"):]
    shipped = shipped[:shipped.index("\n\n", shipped.index("| path"))]
    listed = set(re.findall(r"`((?:data|models)/[^`\s]+)`", shipped))
    present = {f"data/{p.name}" for p in (ROOT / "data").iterdir() if p.is_dir()}
    present |= {f"models/{p.name}" for p in (ROOT / "models").glob("*.onnx")}
    assert present - listed == set(), f"not in README.md's table of what is shipped: {sorted(present - listed)}"
    assert {p for p in listed if not (ROOT / p).exists()} == set()
