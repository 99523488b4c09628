"""No module of the project over about 500 lines unless its docstring says why; the code cites
only files the project contains."""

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


#: A file the code points a reader to: a path of the repository, or a bare *.md name.
CITED = re.compile(r"(?<![\w/.])((?:docs|benchmarks|tests|calibration|servo|plant|vision)/[\w/.-]*\w"
                   r"\.(?:md|py|json)|[A-Z][\w-]*\.md)\b")


def test_the_code_cites_only_files_the_project_contains():
    cited = {(m, str(path.relative_to(ROOT))) for path in _modules()
             for m in CITED.findall(path.read_text())}
    missing = sorted((c, where) for c, where in cited if not (ROOT / c).exists())
    assert not missing, missing
    assert ("docs/architecture.md", "servo/cli.py") in cited  # the walk sees citations
