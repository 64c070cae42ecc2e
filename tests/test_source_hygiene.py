"""The product's docstrings and comments say what is and why, in the present tense: none cites an
issue number or a numbered work session, and none narrates dated runs. The story of how the code
got here belongs in git (and, for a decision people will question, in docs/decisions.md).

Read from the source, not by importing it: every docstring (a string standing as a statement:
module, class, function and attribute docstrings) and every comment (``#`` in Python, YAML, CMake,
shell and ROS interface files; ``<!-- -->`` in package.xml) under ``ros2_ws/src``, ``training/``,
``tests/``, ``benchmarks/``, ``scripts/`` and ``examples/``, and the whole text of the README and
the Markdown docs. Strings the code builds or prints (a generated document's text) are not
docstrings and are not read.
"""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ROOTS = (REPO / "ros2_ws" / "src", REPO / "training", REPO / "tests", REPO / "benchmarks", REPO / "scripts",
         REPO / "examples", REPO / "docs")
SKIP = ("runs_saved", "fixtures", "test_source_hygiene.py")
"""Data a run wrote, not source (the saved runs' configs, the tests' fixtures), and this file, whose
examples break the rule on purpose."""
HASH_COMMENTED = {".yaml", ".yml", ".cfg", ".msg", ".srv", ".action", ".txt", ".sh"}
PROSE = {".md"}
"""Read whole: every line of a document is its text."""
FORBIDDEN = {
    "an issue number": re.compile(r"\bissues?[\s#-]*\d+", re.IGNORECASE),
    "a numbered work session": re.compile(r"\bsessions?[\s#-]*\d+", re.IGNORECASE),
    "a date (a dated run)": re.compile(r"\b20\d\d-\d\d-\d\d\b"),
}


def _python_texts(source: str) -> list[tuple[int, str]]:
    """(line, text) of every comment and docstring of a Python source."""
    texts = [(tok.start[0], tok.string) for tok in tokenize.generate_tokens(io.StringIO(source).readline)
             if tok.type == tokenize.COMMENT]
    for node in ast.walk(ast.parse(source)):
        if (isinstance(node, ast.Expr) and isinstance(node.value, ast.Constant)
                and isinstance(node.value.value, str)):
            texts.append((node.lineno, node.value.value))
    return texts


def _texts(path: Path) -> list[tuple[int, str]]:
    """(line, text) of the comments and docstrings of a source file of any kind read here."""
    source = path.read_text(encoding="utf-8")
    if path.suffix == ".py":
        return _python_texts(source)
    if path.suffix == ".xml":
        return [(source[:m.start()].count("\n") + 1, m.group(1)) for m in re.finditer(r"<!--(.*?)-->", source, re.S)]
    if path.suffix in PROSE:
        return list(enumerate(source.splitlines(), start=1))
    if path.suffix in HASH_COMMENTED:
        return [(k + 1, line[line.index("#"):]) for k, line in enumerate(source.splitlines()) if "#" in line]
    return []


def _offences(path: Path) -> list[str]:
    where = path.relative_to(REPO) if path.is_relative_to(REPO) else path
    return [f"{where}:{line}: {what}: {match.group(0)!r}"
            for line, text in sorted(_texts(path)) for what, pattern in FORBIDDEN.items()
            for match in pattern.finditer(text)]


def _sources() -> list[Path]:
    return sorted(p for root in ROOTS for p in root.rglob("*") if p.is_file()
                  and not any(part in SKIP or part == "__pycache__" for part in p.relative_to(root).parts)
                  and (p.suffix in {".py", ".xml"} | HASH_COMMENTED | PROSE)) + [REPO / "README.md"]


def test_no_docstring_or_comment_cites_an_issue_a_session_or_a_date():
    sources = _sources()
    assert len(sources) > 250, len(sources)  # the scan reads the packages, training/, the tests and the docs
    offences = [o for path in sources for o in _offences(path)]
    assert not offences, "say what is and why, not when or in which issue:\n" + "\n".join(offences)


def test_the_scan_finds_each_kind_of_citation(tmp_path):
    """The rule can fail: a comment, a docstring, a YAML and an XML comment each with one citation."""
    code = tmp_path / "module.py"
    code.write_text('"""Fixed in issue 12."""\n\nX = 1  # measured in session 9\n'
                    'Y = "2026-12-21 in a plain string is no docstring"\n')
    config = tmp_path / "config.yaml"
    config.write_text("lr: 3.0e-4  # the run of 2026-12-15\n")
    package = tmp_path / "package.xml"
    package.write_text("<package><!-- see issue #4 --></package>\n")
    assert [o.split(": ", 1)[1] for o in _offences(code)] == ["an issue number: 'issue 12'",
                                                              "a numbered work session: 'session 9'"]
    assert len(_offences(config)) == 1 and len(_offences(package)) == 1
