# SPDX-License-Identifier: Apache-2.0
"""Docs that run as written (issue 16, item 6). Every command in a code block of README.md and docs/*.md is
checked against the real thing: ``mofeas ...`` lines parse with the real command-line parser (``cli.parse``,
nothing runs), every flag of a ``mofeas-label ...`` line is one of mofeas-label's options, every ``python
tools/...`` script exists and answers ``--help``, every ``make`` target exists, and README's Python snippet
runs. README's C++ snippet is examples/embed_cascade, which tests/python/test_cascade_embed.py builds
against an install prefix and runs."""

from __future__ import annotations

import pathlib
import re
import shlex
import subprocess
import sys

import pytest
from mofeas import cli, labelling

REPO = pathlib.Path(__file__).resolve().parents[2]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def code_lines(prefixes: tuple[str, ...]) -> list[tuple[str, str]]:
    out = []
    for doc in DOCS:
        for _, body in re.findall(r"```(\w*)\n(.*?)```", doc.read_text(), re.S):
            for line in body.replace("\\\n", " ").splitlines():
                if line.strip().startswith(prefixes):
                    out.append((doc.name, line.strip()))
    return out


def tokens(line: str) -> list[str]:
    """The command's words: comments dropped, optional [--flag] kept as --flag, <placeholders> and ... as one
    placeholder value."""
    line = re.sub(r"<[^>]*>", "PLACEHOLDER", line)
    return [t.strip("[]") for t in shlex.split(line, comments=True) if t != "..."]


MOFEAS_LINES = code_lines(("mofeas ",))
LABEL_LINES = code_lines(("mofeas-label ",))
TOOL_LINES = code_lines(("python tools/", "python experiments/", "python examples/"))
MAKE_LINES = code_lines(("make ",))


def test_the_docs_have_commands_to_check():
    assert len(MOFEAS_LINES) >= 15 and LABEL_LINES and TOOL_LINES and MAKE_LINES


@pytest.mark.parametrize("doc,line", MOFEAS_LINES, ids=[f"{d}:{line[:60]}" for d, line in MOFEAS_LINES])
def test_documented_mofeas_commands_parse(doc, line):
    words = tokens(line)
    assert words[0] == "mofeas"
    try:
        args = cli.parse(words[1:])
    except SystemExit as e:  # argparse has printed why
        pytest.fail(f"{doc}: `{line}` does not parse (exit {e.code})")
    assert args.command == words[1]


@pytest.mark.parametrize("doc,line", LABEL_LINES)
def test_documented_mofeas_label_flags_exist(doc, line):
    known = {o["name"] for o in labelling.labeller_options()} | {"--help", "--version"}
    flags = [w for w in tokens(line) if w.startswith("--")]
    assert flags and not set(flags) - known, f"{doc}: unknown {sorted(set(flags) - known)}"


@pytest.mark.parametrize("doc,line", TOOL_LINES)
def test_documented_tools_exist_and_answer_help(doc, line):
    script = REPO / tokens(line)[1]
    assert script.is_file(), f"{doc}: {script} does not exist"
    r = subprocess.run(
        [sys.executable, str(script), "--help"], capture_output=True, text=True, timeout=120, cwd=REPO
    )
    assert r.returncode == 0, r.stderr[-1000:]


def test_documented_make_targets_exist():
    makefile = (REPO / "Makefile").read_text()
    for doc, line in MAKE_LINES:
        target = tokens(line)[1]
        assert re.search(rf"^{re.escape(target)}:", makefile, re.M), f"{doc}: make {target}"


def test_readme_python_snippet_runs(tmp_path):
    readme = (REPO / "README.md").read_text()
    snippet = re.findall(r"```python\n(.*?)```", readme, re.S)[0]
    r = subprocess.run(
        [sys.executable, "-c", snippet], capture_output=True, text=True, timeout=300, cwd=tmp_path
    )
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip(), "the snippet prints its result"


def test_mofeas_io_is_there_after_a_bare_import():
    r = subprocess.run(
        [sys.executable, "-c", "import mofeas; print(mofeas.io.read_labels.__name__)"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0 and r.stdout.strip() == "read_labels", r.stderr


def test_readme_apt_line_lists_what_setup_installs():
    """The README's pip route names the same Debian packages tools/setup.sh installs (gtest is for the tests)."""
    setup = (REPO / "tools" / "setup.sh").read_text()
    debs = set(re.search(r"debs=\((.*?)\)", setup, re.S).group(1).split()) - {"libgtest-dev"}
    line = next(line for _, line in code_lines(("sudo apt-get install",)))
    assert debs <= set(line.split()), sorted(debs - set(line.split()))


def test_readme_pip_route_takes_the_pinned_cpu_torch():
    """The README's pip command names PyTorch's CPU index, and the torch pin is one exact version, the same for the
    isolated build and at run time, so that index serves the build the cascade links against."""
    import tomllib

    meta = tomllib.loads((REPO / "pyproject.toml").read_text())
    build = [r for r in meta["build-system"]["requires"] if r.startswith("torch")]
    run = [r for r in meta["project"]["dependencies"] if r.startswith("torch")]
    assert len(build) == 1 and build == run and re.fullmatch(r"torch==\d+\.\d+\.\d+", build[0]), (build, run)
    line = next(line for _, line in code_lines(("python3 -m venv",)))
    assert "pip install --extra-index-url https://download.pytorch.org/whl/cpu ." in line, line


def test_the_python_api_section_lists_every_public_name():
    import mofeas

    text = (REPO / "docs" / "architecture.md").read_text()
    section = text.split("## The Python API", 1)[1].split("\n## ", 1)[0]
    listed = set(re.findall(r"`(\w+)", section))
    missing = [n for n in mofeas.__all__ if n != "__version__" and n not in listed]
    assert not missing, f"docs/architecture.md's Python API section does not list {missing}"
    for name in ("plan", "farthest_point_sample"):
        signature, _, prose = (getattr(mofeas, name).__doc__ or "").partition("\n\n")
        assert signature.startswith(f"{name}(") and len(prose) > 200, f"mofeas.{name}: no real docstring"
