"""No module of the package over 600 lines unless it carries the long-module marker; the code
cites only files the project contains."""

from __future__ import annotations

import re
from pathlib import Path

from test_imports import _modules

ROOT = Path(__file__).resolve().parents[1]
LIMIT = 600
#: A module over the limit (compiled kernels, which numba wants in one module) carries this line.
MARKER = "# lvs: long module --"


def oversized(paths) -> list[str]:
    """The modules over :data:`LIMIT` lines without :data:`MARKER`."""
    bad = []
    for path in paths:
        text = path.read_text()
        n = text.count("\n")
        if n > LIMIT and not any(line.startswith(MARKER) for line in text.splitlines()):
            bad.append(f"{path.name}: {n} lines")
    return bad


def test_no_module_over_600_lines_without_the_marker():
    assert not oversized(_modules(ROOT).values())


def test_a_long_module_without_the_marker_is_caught(tmp_path):
    body = "x = 1\n" * (LIMIT + 1)
    (tmp_path / "long.py").write_text('"""Long."""\n' + body)
    (tmp_path / "said.py").write_text(f'"""Long."""\n{MARKER} compiled kernels\n' + body)
    (tmp_path / "short.py").write_text('"""Short."""\n' + "x = 1\n" * 10)
    assert oversized(sorted(tmp_path.glob("*.py"))) == ["long.py: 602 lines"]


#: A file the code points a reader to: a path of the repository, or a bare *.md name.
CITED = re.compile(r"(?<![\w/.])((?:docs|benchmarks|tests|lvs|model|plant|vision|runtime|calibration|servo|"
                   r"studies|examples)/[\w/.-]*\w\.(?:md|py|json)|[A-Z][\w-]*\.md)\b")


def test_the_code_cites_only_files_the_project_contains():
    cited = {(m, str(path.relative_to(ROOT))) for path in _modules(ROOT).values()
             for m in CITED.findall(path.read_text())}
    missing = sorted((c, where) for c, where in cited if not (ROOT / c).exists())
    assert not missing, missing
    assert ("docs/architecture.md", "lvs/cli.py") in cited  # the walk sees citations
