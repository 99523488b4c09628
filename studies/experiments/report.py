"""The report model of ``lvs experiment paper``: claims, tables, one experiment's result.

Every experiment module of this package builds an :class:`ExperimentResult` from the numbers
it measured: its ``numbers`` dict holds each of them, and the claim's prose (``ours``,
``reason``) is formatted from those numbers with :func:`fmt` in the same function, beside the
test that sets the verdict, so that text and numbers cannot drift apart.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

#: The three verdicts, from best to worst.
VERDICTS = ("HELD", "PARTLY", "DID NOT HOLD")

#: The paper's own printed values (quoted as "paper" in the report; nothing else is copied).
PAPER = {"R": [[-12.1, -2.26], [22.9, 1.94]], "C": [2.93, -1.98], "W_opt_mm": -160.0,
         "KG_opt_mm": [-200.0, 0.0], "WKG_chosen_mm": [-200.0, -200.0, 0.0],
         "human_WKG_mm": [-200.0, -200.0, 50.0], "turn_freq_hz": 1.0}


def fmt(x) -> str:
    """The one number format of the report: 4 significant digits; lists element-wise."""
    if x is None:
        return "n/a"
    if isinstance(x, bool | np.bool_):
        return "yes" if x else "no"
    if isinstance(x, int | np.integer):
        return str(int(x))
    if isinstance(x, list | tuple | np.ndarray):
        return "[" + ", ".join(fmt(v) for v in x) + "]"
    x = float(x)
    if not math.isfinite(x):
        return str(x)
    return f"{x:.4g}"


def pct(x) -> str:
    """A fraction as a percentage in the report's format."""
    return "n/a" if x is None else f"{fmt(100 * x)} %"


def verdict(held: bool, partly: bool) -> str:
    """The verdict of a claim from its two tests (held, else partly, else did not hold)."""
    return VERDICTS[0] if held else VERDICTS[1] if partly else VERDICTS[2]


@dataclass
class Claim:
    """One claim of the paper checked against our run.

    Attributes
    ----------
    claim : str
        What the paper says, in words (section cited).
    paper : str
        The paper's own printed values or statement.
    ours : str
        Our measured result, formatted from the experiment's ``numbers`` with :func:`fmt`.
    verdict : one of :data:`VERDICTS`
    reason : str
        The likely reason, and the threshold the verdict used.
    """

    claim: str
    paper: str
    ours: str
    verdict: str
    reason: str

    def __post_init__(self) -> None:
        if self.verdict not in VERDICTS:
            raise ValueError(f"verdict must be one of {VERDICTS}, got {self.verdict!r}")


@dataclass
class Table:
    """A markdown table: caption, header, rows of raw values (formatted by :func:`fmt`)."""

    caption: str
    header: list[str]
    rows: list[list]

    def to_markdown(self) -> str:
        cell = lambda v: v if isinstance(v, str) else fmt(v)  # noqa: E731
        lines = [f"*{self.caption}*", "", "| " + " | ".join(self.header) + " |",
                 "|" + "---|" * len(self.header)]
        lines += ["| " + " | ".join(cell(v) for v in row) + " |" for row in self.rows]
        return "\n".join(lines)


@dataclass
class ExperimentResult:
    """One experiment of the report.

    Attributes
    ----------
    key : str
        ``geometry``, ``design``, ``attraction``, ``trajectory``, ``calibration`` or
        ``camera_turn``.
    title : str
        Section title (with the paper's section and figures).
    claims : list of Claim
    numbers : dict
        Every measured number the claims quote (JSON-ready; mm, deg, %, rad^2 in the names).
    tables : list of Table
    figures : list of str
        PNG file names in the report's folder.
    notes : str
        Method in one paragraph (markdown).
    """

    key: str
    title: str
    claims: list[Claim]
    numbers: dict
    tables: list[Table] = field(default_factory=list)
    figures: list[str] = field(default_factory=list)
    notes: str = ""

    @property
    def verdict(self) -> str:
        """The worst verdict among the claims."""
        return max((c.verdict for c in self.claims), key=VERDICTS.index)

    def to_markdown(self, number: int) -> str:
        out = [f"## {number}. {self.title}", ""]
        if self.notes:
            out += [self.notes, ""]
        for i, c in enumerate(self.claims, 1):
            out += [f"**Claim {number}.{i}.** {c.claim}", "",
                    f"- Paper: {c.paper}", f"- Ours: {c.ours}",
                    f"- **Verdict: {c.verdict}** - {c.reason}", ""]
        for t in self.tables:
            out += [t.to_markdown(), ""]
        for f in self.figures:
            out += [f"![{f}]({f})", ""]
        return "\n".join(out)
