"""Every number in README.md and docs/ is tied to a committed file, so none can be edited by hand
unnoticed:

- a generated table (between `<!-- table NAME -->` and `<!-- end table -->`) must equal what
  examples/doc_tables.py makes of its JSON files, digit for digit;
- any other number in prose or a table must occur in a file cited in the same paragraph (or,
  for a table, in the paragraph before it): a path such as `examples/mcu/table.json`, or a bare
  file name found beside another cited file. A JSON file's numbers match at the precision the
  prose gives (64.14 matches 64.1414), as do a source file's (113 matches 113.0); a binary
  file (a zip, a graph) offers only the numbers in its name.
- the quick start's printed output and `show` excerpt are compared with what the code prints
  (tests/test_readme_quickstart.py).

Code blocks and inline code are commands and identifiers, not figures, and are not scanned.
The test fails naming the file, the line and the number."""

import json
import re
import subprocess
import sys
from functools import lru_cache
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "examples"))
import doc_tables  # noqa: E402  (examples/ is not a package)

NUMBER = re.compile(r"(?<![\w.])-?\d[\d,]*(?:\.\d+)?(?:e-?\d+)?")
# numbers that are part of a name, not figures: Loihi 2, Table 1, Python 3.11, issue 30
NAMED = re.compile(r"(?:Loihi|SpiNNaker|Table|Tables|Fig\.|Figure|issue|Python|eq\.|section|"
                   r"Cortex-M|N-MNIST|NIR|layers?)[ -]$")
FILE_NUMBER = re.compile(r"(?<![\w.])-?\d+(?:\.\d+)?(?:e-?\d+)?|(?<=[A-Za-z_])\d+")
THOUSANDS = re.compile(r"(?<=\d),(?=\d{3}(?!\d))")  # 1,074 is 1074; (1,2) stays two numbers
PATH = re.compile(r"[\w./*-]*[\w*]\.(?:json|csv|toml|py|md|zip|snn|nir|h|c|txt|sh|cpp|png)\b")
# files whose numbers a figure may come from (a page of docs is not a source of its figures)
TEXT_SUFFIXES = {".json", ".csv", ".toml", ".py", ".h", ".c", ".txt", ".sh", ".cpp"}
FENCE = re.compile(r"^```.*?^```", re.S | re.M)
COMMENT = re.compile(r"<!--.*?-->", re.S)


def _docs() -> list[Path]:
    return doc_tables.DOCS


@lru_cache(maxsize=None)
def _tracked() -> dict[str, list[Path]]:
    """File name -> tracked paths with that name."""
    names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True,
                           check=True).stdout.split()
    index: dict[str, list[Path]] = {}
    for name in names:
        index.setdefault(Path(name).name, []).append(ROOT / name)
    return index


@lru_cache(maxsize=None)
def _numbers_of(path: Path) -> tuple[frozenset, tuple]:
    """(number strings in the file's text, float values of its JSON numbers)."""
    values: list[float] = []
    if path.suffix not in TEXT_SUFFIXES:
        return frozenset(FILE_NUMBER.findall(path.name)), ()
    text = path.read_text(errors="replace")
    if path.suffix == ".json":
        def walk(node):
            if isinstance(node, bool):
                return
            if isinstance(node, (int, float)):
                values.append(float(node))
            elif isinstance(node, dict):
                for value in node.values():
                    walk(value)
            elif isinstance(node, list):
                for value in node:
                    walk(value)
        walk(json.loads(text))
    numbers = FILE_NUMBER.findall(THOUSANDS.sub("", text)) + FILE_NUMBER.findall(path.name)
    if path.suffix != ".json":  # a source file's 113.0 is the prose's 113
        values = [float(n) for n in numbers]
    return frozenset(numbers), tuple(values)


def _cited(unit: str, doc: Path) -> list[Path]:
    """Files a paragraph names: paths from the repository root or the doc's folder, globs,
    and bare names beside a cited file or unique in the repository (pages of docs/ are
    links, not sources: they offer no numbers)."""
    found: list[Path] = []
    for token in PATH.findall(unit):
        token = token.strip("./") if token.startswith("./") else token
        for base in (ROOT, doc.parent):
            matches = sorted(base.glob(token)) if "*" in token else \
                [base / token] if (base / token).is_file() else []
            if matches:
                found += matches
                break
        else:
            beside = [d / Path(token).name for d in {p.parent for p in found}
                      if (d / Path(token).name).is_file()]
            unique = _tracked().get(Path(token).name, [])
            found += beside or (unique if len(unique) == 1 else [])
    return found


def _ties(number: str, files: list[Path]) -> bool:
    """The number occurs in a file: as written (thousands separators aside), or as a JSON (or
    source) number that rounds to it at the precision written: 64.14 for 64.1414, 3e-5 for
    3.04e-5 (the mantissa's digits, at its exponent)."""
    plain = number.replace(",", "")
    mantissa, _, exponent = plain.partition("e")
    decimals = len(mantissa.split(".")[1]) if "." in mantissa else 0
    tolerance = 0.5 * 10.0 ** (int(exponent or 0) - decimals)
    value = float(plain)
    for path in files:
        if path.suffix == ".md":
            continue
        texts, values = _numbers_of(path)
        if plain in texts or any(abs(v - value) <= tolerance * (1 + 1e-9) for v in values):
            return True
    return False


def _units(text: str) -> list[tuple[int, str, str]]:
    """(first line, paragraph scanned, text citing) per paragraph; generated tables, code
    blocks and comments removed; a table cites with the paragraph before it."""
    text = doc_tables.BLOCK.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    text = FENCE.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    text = COMMENT.sub(lambda m: "\n" * m.group(0).count("\n"), text)
    units, line, previous, heading = [], 1, "", None
    for block in re.split(r"(\n\s*\n)", text):
        if block.strip() and not block.startswith("\n"):
            if block.startswith("#"):  # a heading cites with the paragraph under it
                heading = (line, block)
            else:
                citing = block + (previous if block.lstrip().startswith("|") else "")
                units.append((line, block, citing))
                if heading:
                    units.append((heading[0], heading[1], heading[1] + block))
                heading, previous = None, block
        line += block.count("\n")
    return units


def untied(doc: Path, text: str | None = None) -> list[str]:
    """'file:line: number' for each number no cited file holds."""
    doc = doc.resolve()
    text = doc.read_text() if text is None else text
    problems = []
    for line, unit, citing in _units(text):
        scanned = re.sub(r"`[^`]*`", " ", unit)
        scanned = re.sub(r"\]\([^)]*\)", "]", scanned)  # link targets are addresses
        files = _cited(citing, doc)
        for match in NUMBER.finditer(scanned):
            number = match.group(0).rstrip(",")
            if NAMED.search(scanned[max(0, match.start() - 12):match.start()]):
                continue
            if not _ties(number, files):
                where = line + scanned[:match.start()].count("\n")
                cited = ", ".join(str(f.relative_to(ROOT)) for f in files) or "no file"
                problems.append(f"{doc.relative_to(ROOT)}:{where}: {number} (cited: {cited})")
    return problems


def test_every_generated_table_equals_its_files():
    assert doc_tables.stale() == [], "run python examples/doc_tables.py"


@pytest.mark.parametrize("doc", _docs(), ids=lambda p: p.name)
def test_every_number_is_in_a_file_cited_beside_it(doc):
    problems = untied(doc)
    assert not problems, "numbers no cited file holds:\n" + "\n".join(problems)


def test_a_number_edited_by_hand_is_caught():
    """The checks fail on a hand edit: a prose number changed, and a table cell changed."""
    doc = ROOT / "docs" / "results.md"
    text = doc.read_text()
    assert "44.8 %" in text and not untied(doc, text)
    assert untied(doc, text.replace("44.8 %", "48.4 %", 1))
    table = next(doc_tables.BLOCK.finditer(text))
    cell = re.search(r"\| (\d+\.\d+) ", table.group(3))
    edited = text.replace(table.group(3), table.group(3).replace(
        cell.group(0), f"| {float(cell.group(1)) + 1:.2f} ", 1), 1)
    signed = "\n\nThe paper's crashed episodes: -2.75 (`examples/paper.json`).\n"
    assert not untied(doc, text + signed) and untied(doc, text + signed.replace("-2.75", "2.75"))
    weight = "\n\nW = 3e-6 (`examples/training/m7/frontier/frontier.json`).\n"
    assert not untied(doc, text + weight) and untied(doc, text + weight.replace("3e-6", "7e-6"))
    edited_path = ROOT / "docs" / ".edited.md"
    try:
        edited_path.write_text(edited)
        assert doc_tables.stale([edited_path]), "an edited table cell went unnoticed"
    finally:
        edited_path.unlink()


def test_the_tables_command_checks_and_rewrites(tmp_path, monkeypatch):
    doc = tmp_path / "page.md"
    doc.write_text("before\n<!-- table mcu -->\nstale\n<!-- end table -->\nafter\n")
    monkeypatch.setattr(doc_tables, "DOCS", [doc])
    assert doc_tables.main(["doc_tables.py", "--check"]) == 1
    assert doc_tables.main(["doc_tables.py"]) == 0
    assert doc_tables.main(["doc_tables.py", "--check"]) == 0
    assert "ANN, int8" in doc.read_text() and doc.read_text().endswith("after\n")
    doc.write_text("<!-- table nosuch -->\n<!-- end table -->\n")
    with pytest.raises(SystemExit, match="unknown table 'nosuch'"):
        doc_tables.main(["doc_tables.py", "--check"])
