"""The README's quick start runs as written and prints what the README shows.

The Python block runs in a fresh interpreter in a scratch folder holding the repository's
examples/ (the README runs it from the repository root); its output must equal the README's
output block line for line. The command-line block runs command by command, each to exit
status 0, and `show`'s output must contain the README's excerpt, in order. The figures printed
come from the integer graph (bit-exact on any CPU); its scales come from calibration flights of
the float graph, whose power-of-two scales survive the BLAS differences between CPUs."""

import re
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from snncompile.cli import main

ROOT = Path(__file__).resolve().parent.parent


def _quick_start_blocks() -> list[tuple[str, str]]:
    """(language, body) of each code block of the README's Quick start section."""
    text = (ROOT / "README.md").read_text()
    section = text.split("## Quick start", 1)[1].split("\n## ", 1)[0]
    return re.findall(r"^```(\w*)\n(.*?)^```", section, flags=re.S | re.M)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory):
    folder = tmp_path_factory.mktemp("quickstart")
    (folder / "examples").symlink_to(ROOT / "examples")
    return folder


def test_the_quick_start_prints_what_the_readme_shows(scratch):
    blocks = _quick_start_blocks()
    code = next(body for language, body in blocks if language == "python")
    shown = blocks[[b for _, b in blocks].index(code) + 1][1]
    done = subprocess.run([sys.executable, "-c", code], cwd=scratch, capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.splitlines() == shown.splitlines(), \
        f"the quick start printed:\n{done.stdout}\nthe README shows:\n{shown}"


def test_the_command_line_quick_start_runs_and_show_prints_the_excerpt(scratch, capsys,
                                                                       monkeypatch):
    blocks = [body for _, body in _quick_start_blocks()]
    commands = next(b for b in blocks if b.startswith("snncompile "))
    excerpt = blocks[blocks.index(commands) + 1].splitlines()
    monkeypatch.chdir(scratch)
    for line in commands.splitlines():
        capsys.readouterr()
        assert main(shlex.split(line)[1:]) == 0, line
    printed = capsys.readouterr().out.splitlines()  # the last command's: show
    positions = [printed.index(line) for line in excerpt]  # ValueError: a line not printed
    assert positions == sorted(positions), "show printed the excerpt's lines in another order"
