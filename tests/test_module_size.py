"""No module of the project over about 500 lines unless its docstring says why."""

from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
LIMIT = 500
#: A module over the limit carries a paragraph of its docstring starting with this.
REASON = re.compile(r"^Size: over 500 lines because \S.{80,}", re.M | re.S)


def _modules():
    for pkg in ("plant", "vision", "calibration", "servo"):
        yield from sorted((ROOT / pkg).rglob("*.py"))


def oversized(paths) -> list[str]:
    """The modules over :data:`LIMIT` lines whose docstring gives no reason."""
    bad = []
    for path in paths:
        text = path.read_text()
        n = text.count("\n")
        if n > LIMIT and not REASON.search(ast.get_docstring(ast.parse(text)) or ""):
            bad.append(f"{path.relative_to(path.parents[1])}: {n} lines")
    return bad


def test_no_module_over_500_lines_without_a_reason():
    assert not oversized(_modules())


def test_a_long_module_without_a_reason_is_caught(tmp_path):
    pkg = tmp_path / "servo"
    pkg.mkdir()
    body = "x = 1\n" * (LIMIT + 1)
    (pkg / "long.py").write_text('"""Long."""\n' + body)
    (pkg / "said.py").write_text('"""Long.\n\nSize: over 500 lines because ' + "it must " * 12
                                 + '.\n"""\n' + body)
    (pkg / "short.py").write_text('"""Short."""\n' + "x = 1\n" * 10)
    assert oversized(sorted(pkg.glob("*.py"))) == ["servo/long.py: 502 lines"]
