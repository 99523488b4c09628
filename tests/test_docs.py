"""Docs that are docs: no date or timing figure in the package's docstrings and comments (a
measurement goes to docs/ with its command), and docs/architecture.md names every module."""

from __future__ import annotations

import ast
import io
import re
import tokenize
from pathlib import Path

from test_imports import _modules

ROOT = Path(__file__).resolve().parents[1]
#: A date, or a duration in milliseconds or microseconds ("3 ms", "0.5 us", "12 µs").
FIGURE = re.compile(r"20\d\d-\d\d-\d\d|\d\s*(?:ms|us|µs)\b")


def prose(source: str) -> list[tuple[int, str]]:
    """(line, text) of every docstring and comment of a module's source: every bare string
    statement (module, class and function docstrings, and attribute docstrings) and every comment."""
    out = [(n.lineno, n.value.value) for n in ast.walk(ast.parse(source))
           if isinstance(n, ast.Expr) and isinstance(n.value, ast.Constant)
           and isinstance(n.value.value, str)]
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT:
            out.append((tok.start[0], tok.string))
    return out


def figures(path: Path) -> list[str]:
    return [f"{path.relative_to(ROOT)}:{line}: {m.group(0)!r}" for line, text in prose(path.read_text())
            for m in FIGURE.finditer(text)]


def test_no_date_or_timing_in_the_packages_docstrings_and_comments():
    found = [f for path in _modules(ROOT).values() for f in figures(path)]
    assert not found, "\n".join(found)


def test_the_figure_test_sees_docstrings_and_comments(tmp_path):
    p = tmp_path / "m.py"
    p.write_text('"""Measured 2026-12-17."""\nx = 1  # costs 3 ms\n\n\ndef f():\n    """Takes 5 us."""\n'
                 '    return f"{x} ms"\n')
    assert len(figures_in(p)) == 3


def figures_in(path: Path) -> list[str]:
    return [m.group(0) for _, text in prose(path.read_text()) for m in FIGURE.finditer(text)]


def named_modules(text: str) -> dict[str, set[str]]:
    """Room folder -> the file names its block of the layout table mentions (a block starts at a
    line ``room/  ...`` and runs to the next)."""
    out: dict[str, set[str]] = {}
    room = None
    for line in text.splitlines():
        m = re.match(r"^(\w+)/\s", line)
        if m:
            room = m.group(1)
        if room is not None:
            out.setdefault(room, set()).update(re.findall(r"\b\w+\.py\b", line))
    return out


def test_architecture_names_every_module():
    named = named_modules((ROOT / "docs" / "architecture.md").read_text())
    rel = [path.relative_to(ROOT) for path in _modules(ROOT).values() if path.name != "__init__.py"]
    missing = [str(r) for r in rel if r.name not in named.get(r.parts[0], ())]
    assert not missing, f"docs/architecture.md does not name: {missing}"
    assert "loop.py" in named["servo"] and "loop.py" not in named["vision"]  # the table is read
