"""Tables that fit the terminal without cutting text: wrap, then stack.

rich shrinks every column of a table wider than the console and cuts cells with an
ellipsis (``1.048±…``, ``rollout_pos_…``): a reader can no longer tell two rows apart.
:func:`fit` lays a table out so that nothing is cut:

1. every column as wide as its widest cell (headers may wrap at spaces), one table;
2. else cells given as :class:`Pair` (a value and its interval) put the interval on a
   second line;
3. else the table is *stacked*: the value columns are split into parts that each fit,
   every part repeating the identifying (``key``) columns, so each row stays readable;
4. only where the key columns alone are wider than the terminal are they wrapped
   (folded, never cut).

Between 2 and 3, columns of running text (``wrap``: a description, a label) are narrowed
and wrap at spaces, so a long list is not stacked for one wide column.

The width is the console's (``$COLUMNS``; 160 when output is piped, wmbench.cli.common).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rich.console import Console
    from rich.table import Table


# wmbench's stdout console, installed by wmbench.cli.common (which imports this module, so
# this module never imports it back)
_DEFAULT: list[Callable[[], Console]] = []


def set_default_console(fn: Callable[[], Console]) -> None:
    _DEFAULT[:] = [fn]


def default_console() -> Console:
    if not _DEFAULT:
        from rich.console import Console

        return Console()
    return _DEFAULT[0]()


@dataclass(frozen=True)
class Column:
    """A column: its header (``\\n`` or spaces where it may wrap), alignment, whether it
    identifies a row (``key``: repeated in every stacked part, never cut) and its group
    (neighbouring columns of one group are never stacked apart)."""

    header: str
    justify: str = "right"
    key: bool = False
    style: str | None = None
    group: str | None = None  # columns of one group stay in one stacked part
    wrap: bool = False  # text that may wrap (at spaces) before the table is stacked


@dataclass(frozen=True)
class Pair:
    """A cell of a value and what qualifies it (an interval): ``1.048±0.127`` on one line,
    or the value above ``±0.127`` where the table must be narrower."""

    value: str
    extra: str = ""
    sep: str = ""  # between them on one line ("±" is part of ``extra``)

    def text(self, two_lines: bool) -> str:
        if not self.extra:
            return self.value
        return f"{self.value}\n{self.extra}" if two_lines else f"{self.value}{self.sep}{self.extra}"


@dataclass
class Layout:
    """What :func:`fit` chose: the parts (column indices each), two-line pairs or not, the
    columns' widths."""

    parts: list[list[int]] = field(default_factory=list)
    two_lines: bool = False
    widths: list[list[int]] = field(default_factory=list)  # per part
    folded: list[bool] = field(default_factory=list)  # per part: key columns wrapped


def _width(markup: str) -> int:
    from rich.text import Text

    return max((Text.from_markup(line).cell_len for line in markup.split("\n")), default=0)


def _header_width(header: str, lines: int) -> int:
    """The narrowest a header can be when it may take ``lines`` lines (wrapped at spaces;
    each of its own lines, split at ``\n``, wrapped on its own)."""
    from rich.text import Text

    own = header.split("\n")
    words = [[Text.from_markup(w).cell_len for w in part.split()] for part in own]
    longest = max((w for ws in words for w in ws), default=0)
    full = max((sum(ws) + len(ws) - 1 for ws in words if ws), default=0)
    for width in range(longest, full + 1):
        if sum(_wrapped_lines(ws, width) for ws in words) <= max(lines, len(own)):
            return width
    return full


def _wrapped_lines(words: list[int], width: int) -> int:
    n, cur = 1, -1
    for w in words:
        if cur >= 0 and cur + 1 + w > width:
            n, cur = n + 1, w
        else:
            cur = w if cur < 0 else cur + 1 + w
    return n


def _cell(v: Any, two_lines: bool) -> str:
    return v.text(two_lines) if isinstance(v, Pair) else ("" if v is None else str(v))


def _col_widths(columns: Sequence[Column], rows: Sequence[Sequence[Any]], two_lines: bool,
                header_lines: int = 2) -> list[int]:
    out = []
    for j, c in enumerate(columns):
        cells = [_width(_cell(r[j], two_lines)) for r in rows]
        out.append(max([_header_width(c.header, header_lines), 1, *cells]))
    return out


def _table(title: str | None, columns: Sequence[Column], widths: Sequence[int],
           rows: Sequence[Sequence[Any]], idx: Sequence[int], two_lines: bool,
           fold: bool = False, **table_kw: Any) -> Table:
    from rich.table import Table

    t = Table(title=title, title_justify="left", **table_kw)
    for j in idx:
        c = columns[j]
        free = fold and c.key
        t.add_column(c.header, justify=c.justify, style=c.style,  # type: ignore[arg-type]
                     width=None if free else widths[j], min_width=1 if free else None,
                     overflow="fold")  # a cell wider than its column wraps, never cut
    for r in rows:
        t.add_row(*[_cell(r[j], two_lines) for j in idx])
    return t


def _total(console: Console, table: Table) -> int:
    """The width ``table`` takes with its columns at their fixed widths."""
    from rich.measure import Measurement

    return Measurement.get(console, console.options.update_width(100_000), table).maximum


def _shrunk(columns: Sequence[Column], rows: Sequence[Sequence[Any]], widths: list[int],
            excess: int, idx: Sequence[int] | None = None) -> list[int] | None:
    """Widths with the ``wrap`` columns narrowed by ``excess`` in all (the widest first,
    none below its longest word or 8 characters); None when they cannot give that much."""
    from rich.text import Text

    floor = {}
    for j, c in enumerate(columns):
        if c.wrap and (idx is None or j in idx):
            words = [Text.from_markup(w).cell_len for r in rows for w in _cell(r[j], False).split()]
            floor[j] = min(widths[j], max([8, _header_width(c.header, 3), *words]))
    if sum(widths[j] - f for j, f in floor.items()) < excess:
        return None
    out = list(widths)
    if excess <= 0:
        return out
    while excess > 0:
        j = max(floor, key=lambda i: out[i] - floor[i])
        out[j] -= 1
        excess -= 1
    return out


def layout(columns: Sequence[Column], rows: Sequence[Sequence[Any]], width: int,
           console: Console, **table_kw: Any) -> Layout:
    """The layout :func:`fit` uses at ``width`` columns."""
    n = len(columns)
    keys = [j for j in range(n) if columns[j].key]
    values = [j for j in range(n) if not columns[j].key]
    has_pairs = any(isinstance(v, Pair) and v.extra for r in rows for v in r)

    def need(idx: Sequence[int], widths: Sequence[int], two: bool) -> int:
        return _total(console, _table(None, columns, widths, rows[:1], idx, two, **table_kw))

    tries = [(two, lines) for two in ([False, True] if has_pairs else [False])
             for lines in (1, 2, 3)]
    for two, lines in tries:
        w = _col_widths(columns, rows, two, lines)
        if need(range(n), w, two) <= width:
            return Layout([list(range(n))], two, [w], [False])
    two = has_pairs
    w = _col_widths(columns, rows, two, 2)

    def widths_for(idx: Sequence[int]) -> list[int] | None:
        """Widths that fit ``idx`` in ``width`` (text columns wrapped), None if none do."""
        return _shrunk(columns, rows, w, need(idx, w, two) - width, idx)

    whole = widths_for(range(n))
    if whole is not None:  # text columns wrapped: one table still
        return Layout([list(range(n))], two, [whole], [False])
    groups: list[list[int]] = []
    for j in values:
        g = columns[j].group
        if groups and g is not None and columns[groups[-1][-1]].group == g:
            groups[-1].append(j)
        else:
            groups.append([j])
    parts: list[list[int]] = []
    cur: list[int] = []
    for grp in groups:
        if cur and widths_for(sorted([*keys, *cur, *grp])) is None:
            parts.append(cur)
            cur = []
        cur += grp
    if cur or not parts:
        parts.append(cur)
    out = [sorted([*keys, *p]) for p in parts]
    fits = [widths_for(p) for p in out]
    return Layout(out, two, [f or w for f in fits], [f is None for f in fits])


def fit(title: str, columns: Sequence[Column], rows: Sequence[Sequence[Any]],
        console: Console | None = None, width: int | None = None,
        **table_kw: Any) -> list[Any]:
    """The table (or the title, then its stacked parts) laid out to fit ``width``
    (default: the console's). ``rows``: cells as markup text or :class:`Pair`;
    ``table_kw``: rich Table options (box, padding, ...). Print each returned renderable
    in turn."""
    from rich.text import Text

    if console is None:
        console = default_console()
    width = width or console.width
    lay = layout(columns, rows, width, console, **table_kw)
    out: list[Any] = []
    if len(lay.parts) > 1 and title:
        out.append(Text.from_markup(title, style="table.title"))
    for i, idx in enumerate(lay.parts):
        t = title if len(lay.parts) == 1 else f"part {i + 1} of {len(lay.parts)}"
        table = _table(t, columns, lay.widths[i], rows, idx, lay.two_lines, lay.folded[i],
                       **table_kw)
        if t and len(lay.parts) == 1 and _width(t) > _total(console, table):
            # rich cuts a title wider than its table ("...study.toml..."): on its own line
            # it wraps, whole
            table.title = None
            out.append(Text.from_markup(t, style="table.title"))
        out.append(table)
    return out


def print_fitted(title: str, columns: Sequence[Column], rows: Sequence[Sequence[Any]],
                 console: Console | None = None, **table_kw: Any) -> None:
    """:func:`fit` and print every part (on ``console``, default stdout)."""
    if console is None:
        console = default_console()
    for t in fit(title, columns, rows, console, **table_kw):
        console.print(t)
