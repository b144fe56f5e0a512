"""Plain tables as text: CSV and LaTeX (booktabs), one implementation for every command
and the report (``--csv``, ``--latex``, report/tables/*.csv|tex), and the report's
cells (:class:`Num`, :class:`Name`): numbers formatted only where they are shown, at
full precision in CSV. No I/O."""

from __future__ import annotations

import csv
import io
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

_LATEX_SPECIAL = {"\\": r"\textbackslash{}", "&": r"\&", "%": r"\%", "$": r"\$", "#": r"\#",
                  "_": r"\_", "{": r"\{", "}": r"\}", "~": r"\textasciitilde{}",
                  "^": r"\textasciicircum{}"}
_LATEX_TEXT = {"±": r"$\pm$", "ρ": r"$\rho$", "σ": r"$\sigma$", "†": r"$^\dagger$",
               "→": r"$\rightarrow$", "−": "-"}


def cell(v: Any, digits: int | None = 4) -> str:
    """One value as text: floats with ``digits`` decimals (None: full precision, the
    shortest text that reads back as the same float), NaN/inf/None as empty."""
    if v is None:
        return ""
    if isinstance(v, float):
        if not math.isfinite(v):
            return ""
        return repr(v) if digits is None else f"{v:.{digits}f}"
    return str(v)


def to_csv(columns: Sequence[str], rows: Sequence[Sequence[Any]], digits: int | None = 6) -> str:
    """RFC 4180 CSV with a header row (``\\n`` line ends); ``digits=None``: floats at full
    precision (the commands' --csv)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([cell(v, digits) for v in r])
    return buf.getvalue()


def latex_escape(text: str) -> str:
    out = "".join(_LATEX_SPECIAL.get(ch, ch) for ch in str(text))
    for k, v in _LATEX_TEXT.items():
        out = out.replace(k, v)
    return out


def to_latex(columns: Sequence[str], rows: Sequence[Sequence[Any]], caption: str = "",
             label: str = "", digits: int = 4, spec: str | None = None) -> str:
    """A booktabs ``table`` environment: first column left-aligned, the others right
    (or ``spec``, a tabular column spec such as ``p{5cm}p{3cm}``, for text that wraps)."""
    spec = spec or "l" + "r" * (len(columns) - 1)
    lines = [r"\begin{table}[t]", r"\centering"]
    if caption:
        lines.append(rf"\caption{{{latex_escape(caption)}}}")
    if label:
        lines.append(rf"\label{{{label}}}")
    lines += [rf"\begin{{tabular}}{{{spec}}}", r"\toprule",
              " & ".join(latex_escape(c) for c in columns) + r" \\", r"\midrule"]
    for r in rows:
        lines.append(" & ".join(latex_escape(cell(v, digits)) for v in r) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}", r"\end{table}", ""]
    return "\n".join(lines)


# ------------------------------------------------------------------ report cells
@dataclass(frozen=True)
class Num:
    """A number of a report table: the value at full precision and what qualifies it (a
    95% half-width ``ci95``, an interval ``lo``..``hi``, a denominator ``of``, the paper's
    value ``paper``); ``str()`` is the text HTML, Markdown and LaTeX show (``digits``
    decimals; ``pct``: a fraction shown as a percentage; ``signed``: with its sign;
    ``count``: a count, its interval in whole counts rounded outward), :func:`csv_columns`
    the full-precision CSV columns."""

    value: float | int | None
    digits: int = 3
    ci95: float | None = None
    lo: float | None = None
    hi: float | None = None
    of: int | None = None
    paper: float | None = None
    pct: bool = False
    signed: bool = False
    count: bool = False

    def _f(self, v: float | int | None, bound: str = "") -> str:
        if v is None or (isinstance(v, float) and not math.isfinite(v)):
            return "-"
        if self.count or (isinstance(v, int) and not self.pct):
            if bound:
                v = math.floor(v + 1e-9) if bound == "lo" else math.ceil(v - 1e-9)
            return f"{v:+g}" if self.signed else f"{v:g}"
        x = 100 * v if self.pct else v
        text = f"{x:+.{self.digits}f}" if self.signed else f"{x:.{self.digits}f}"
        return text + ("%" if self.pct else "")

    def __str__(self) -> str:
        if self.value is None or (isinstance(self.value, float) and
                                  not math.isfinite(self.value)):
            text = "-"
        else:
            text = self._f(self.value) + (f"/{self.of}" if self.of is not None else "")
        if text != "-" and self.ci95 is not None and math.isfinite(self.ci95):
            text += f" ± {self._f(self.ci95)}"
        if text != "-" and self.lo is not None and self.hi is not None:
            text += f" [{self._f(self.lo, 'lo')}, {self._f(self.hi, 'hi')}]"
        if self.paper is not None:
            text += f" (paper {self._f(self.paper)})"
        return text


@dataclass(frozen=True)
class Name:
    """A name shown by its display form (an observer: ``GRU-EKF†``) and kept as its id
    (``gru_ekf+lb``) in CSV."""

    id: str
    shown: str

    def __str__(self) -> str:
        return self.shown


_UNIT = re.compile(r"^(?P<name>.*?)\s*\((?P<unit>[^()]*)\)$")
_ASCII = {"ρ": "rho", "σ": "sigma", "†": "+lb", "±": "+-", "Δ": "delta", "→": "->", "−": "-"}


def _plain(text: str) -> str:
    for k, v in _ASCII.items():
        text = text.replace(k, v)
    return " ".join(text.split())


def _header(header: str, part: str, cell: Num) -> str:
    """A CSV column name with its unit last: ``cross-track RMSE (m)`` + ``95% half-width``
    -> ``cross-track RMSE 95% half-width (m)``; percentages ``(%)``, counts ``(count)``."""
    m = _UNIT.match(_plain(header))
    name, unit = (m["name"], m["unit"]) if m else (_plain(header), "")
    if cell.pct:
        unit = "%"
    elif cell.count and not unit:
        unit = "count"
    if part == "of":
        name, unit = f"{name}: out of", "count"
    label = f"{name} {part}".strip() if part not in ("", "of") else name
    return f"{label} ({unit})" if unit else label


def csv_columns(columns: Sequence[str], rows: Sequence[Sequence[Any]]
                ) -> tuple[list[str], list[list[Any]]]:
    """A report table as CSV columns and rows: a column of :class:`Num` becomes one column
    per quantity it holds, each a full-precision number (the value; ``95% half-width``,
    ``lo``, ``hi``, ``out of``, ``paper`` where any cell has one), its header carrying
    the unit; a percentage is in percent; a :class:`Name` is its id; text stays text.
    A ``paper`` column (the paper's value of the column before it) is named after that
    column: ``cross-track RMSE, paper (m)``."""
    parts = ("", "95% half-width", "lo", "hi", "of", "paper")
    attr = {"": "value", "95% half-width": "ci95", "lo": "lo", "hi": "hi", "of": "of",
            "paper": "paper"}
    out_cols: list[str] = []
    plan: list[tuple[int, str | None]] = []
    for j, c in enumerate(columns):
        cells = [r[j] for r in rows]
        nums = [x for x in cells if isinstance(x, Num)]
        head = c
        if c.startswith("paper") and j > 0 and c == "paper":
            m = _UNIT.match(_plain(columns[j - 1]))
            head = (f"{m['name']}, paper ({m['unit']})" if m else
                    f"{_plain(columns[j - 1])}, paper")
        if nums:
            proto = nums[0]
            for part in parts:
                if part == "" or any(getattr(n, attr[part]) is not None for n in nums):
                    out_cols.append(_header(head, part, proto))
                    plan.append((j, part))
        else:
            out_cols.append(_plain(head))
            plan.append((j, None))
    out_rows = []
    for r in rows:
        line: list[Any] = []
        for j, col_part in plan:
            v = r[j]
            if col_part is None:
                line.append(v.id if isinstance(v, Name) else
                            None if v is None or str(v) in ("", "-") else str(v))
                continue
            if not isinstance(v, Num):
                line.append(None)
                continue
            x = getattr(v, attr[col_part])
            if v.pct and col_part not in ("of",) and x is not None:
                x = 100 * x
            line.append(x)
        out_rows.append(line)
    return _distinct(out_cols), out_rows


def _distinct(names: Sequence[str]) -> list[str]:
    out: list[str] = []
    for n in names:
        name, i = n, 1
        while name in out:
            i += 1
            name = f"{n} {i}"
        out.append(name)
    return out
