"""Typeset tables: one model (:class:`Table`), two renderers: the PDF pages (matplotlib text in a proportional
font, measured) and HTML (:func:`to_html`).

PDF layout (:func:`draw`): every column as wide as its widest cell, measured in the font it is set in; numbers
right-aligned, names left-aligned; header cells wrapped at word boundaries (never inside a word), a group header
centred over the columns it spans. A table too wide for the page takes the next smaller font of ``sizes`` (never
below 7 pt), then sets each "mean ± spread" on two lines, then is split into column parts that repeat the first
``repeat`` columns. A table may name one column (``wrap``, a reason or a note) whose cells are wrapped at word
boundaries into the width the other columns leave (at least :data:`WRAP_MIN` points; a word wider than that is
broken). Rows continue onto new pages under a repeated header. Best values are bold, FAILED and not-converged cells
coloured, reference rows grey.
"""

from __future__ import annotations

import html
import math
from dataclasses import dataclass, field
from functools import lru_cache

from matplotlib.font_manager import FontProperties
from matplotlib.lines import Line2D
from matplotlib.patches import Rectangle
from matplotlib.textpath import TextToPath

MIN_FONT = 7.0  #: no text of the report is set smaller
#: page geometry of every report page [pt]: left/right margin, top margin, bottom margin (the footer sits below it)
MARGIN_X = 32.0
MARGIN_TOP = 30.0
MARGIN_BOTTOM = 30.0
SIZES = (8.0, 7.5, 7.0)
PAD = 7.0  #: points between columns
WRAP_MIN = 150.0  #: points: the narrowest a wrapped column (:attr:`Table.wrap`) is set
LEADING = 1.25
FAMILY = "sans-serif"
_TTP = TextToPath()


@dataclass
class Cell:
    """A body cell. ``sort``: the value a sortable table orders by (HTML); ``show``: drawn in the PDF (a family
    name repeated down its group is drawn once)."""

    text: str
    align: str = "right"
    bold: bool = False
    color: str | None = None
    sort: float | str | None = None
    show: bool = True


@dataclass
class Table:
    """``header``: rows of (text, column span); the last header row has one cell per column. ``kinds``: per body
    row, "data", "reference" (grey, italic, never sorted) or "section" (one cell, a group heading set across the
    table). ``notes``: footnotes under the table. ``wrap``: the index of the column whose cells are wrapped into
    the width the other columns leave (the PDF; HTML leaves the wrapping to the browser)."""

    header: list[list[tuple[str, int]]]
    rows: list[list[Cell]]
    kinds: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    repeat: int = 1
    sortable: bool = False
    title: str = ""
    wrap: int | None = None

    @property
    def ncol(self) -> int:
        return sum(span for _, span in self.header[-1]) if self.header else max((len(r) for r in self.rows),
                                                                                default=0)

    def kind(self, i: int) -> str:
        return self.kinds[i] if i < len(self.kinds) else "data"


@lru_cache(maxsize=100_000)
def width(text: str, size: float, weight: str = "normal") -> float:
    """Width [pt] of one line of ``text`` in the table font at ``size`` points."""
    if not text:
        return 0.0
    prop = FontProperties(family=FAMILY, size=size, weight=weight)
    return _TTP.get_text_width_height_descent(text, prop, ismath=False)[0]


def wrap_words(text: str, avail: float, size: float, weight: str = "normal") -> list[str]:
    """``text`` wrapped at spaces into lines no wider than ``avail`` where possible (a word is never broken)."""
    out: list[str] = []
    for para in text.split("\n"):
        line = ""
        for word in para.split(" "):
            trial = f"{line} {word}" if line else word
            if line and width(trial, size, weight) > avail:
                out.append(line)
                line = word
            else:
                line = trial
        out.append(line)
    return out


def wrap_cell(text: str, avail: float, size: float, weight: str = "normal") -> list[str]:
    """``text`` wrapped at spaces into lines no wider than ``avail`` (:func:`wrap_words`); a word wider than
    ``avail`` on its own is broken between characters."""
    out: list[str] = []
    for line in wrap_words(text, avail, size, weight):
        while width(line, size, weight) > avail and len(line) > 1:
            k = len(line) - 1
            while k > 1 and width(line[:k], size, weight) > avail:
                k -= 1
            out.append(line[:k])
            line = line[k:]
        out.append(line)
    return out


def _stack(text: str) -> str:
    return text.replace(" ± ", "\n± ")


def _col_align(table: Table, c: int) -> str:
    for i, row in enumerate(table.rows):
        if table.kind(i) != "section" and c < len(row) and row[c].text:
            return row[c].align
    return "right"


def _widths(table: Table, size: float, stacked: bool) -> list[float]:
    n = table.ncol
    w = [0.0] * n
    for i, row in enumerate(table.rows):
        if table.kind(i) == "section":
            continue
        for c, cell in enumerate(row[:n]):
            text = _stack(cell.text) if stacked else cell.text
            for line in text.split("\n"):
                w[c] = max(w[c], width(line, size, "bold" if cell.bold else "normal"))
    last = table.header[-1] if table.header else []
    for c, (text, _span) in enumerate(last[:n]):
        words = [width(x, size, "bold") for x in text.split()] or [0.0]
        w[c] = max(w[c], max(words))
        if width(text, size, "bold") <= max(w[c], 40.0):  # short heads stay on one line
            w[c] = max(w[c], width(text, size, "bold"))
    for hrow in table.header[:-1]:
        c = 0
        for text, span in hrow:
            if span > 1 and text:
                longest = max(width(x, size, "bold") for x in text.split())
                have = sum(w[c:c + span]) + PAD * (span - 1)
                if longest > have:
                    w[c + span - 1] += longest - have
            elif span == 1 and text:
                w[c] = max(w[c], max(width(x, size, "bold") for x in text.split()))
            c += span
    return w


def _wrap_min(table: Table, w: list[float]) -> float:
    """The narrowest the wrapped column is set: :data:`WRAP_MIN`, or its natural width when that is less."""
    c = table.wrap
    assert c is not None
    return min(w[c], WRAP_MIN) if w[c] > 0 else 0.0


def _fit_wrap(table: Table, w: list[float], avail: float) -> list[float]:
    """Widths with the wrapped column narrowed to what the other columns leave of ``avail`` (not below
    :func:`_wrap_min`)."""
    c = table.wrap
    if c is None or c >= len(w):
        return w
    others = sum(x for k, x in enumerate(w) if k != c) + PAD * (len(w) - 1)
    out = list(w)
    out[c] = min(w[c], max(avail - others, _wrap_min(table, w)))
    return out


def _parts(table: Table, w: list[float], avail: float) -> list[list[int]]:
    keep = list(range(min(table.repeat, table.ncol)))
    budget = avail - sum(w[c] + PAD for c in keep)
    c = table.wrap
    natural = w[c] if c is not None and c < len(w) else 0.0
    if c is not None and c < len(w):
        w[c] = _wrap_min(table, w)
    parts = [keep + p for p in pack_columns(range(len(keep), table.ncol), w, budget, PAD) if p] or [keep]
    for part in parts:  # the wrapped column takes what its part leaves over
        if c is not None and c in part:
            used = sum(w[k] for k in part) + PAD * (len(part) - 1)
            w[c] = min(natural, w[c] + max(0.0, avail - used))
    return parts


def pack_columns(cols, widths, budget: float, sep: float) -> list[list[int]]:
    """Columns ``cols`` packed greedily, in order, into parts no wider than ``budget`` (in the unit of ``widths``,
    ``sep`` between neighbouring columns of a part)."""
    parts: list[list[int]] = [[]]
    used = 0.0
    for c in cols:
        need = widths[c] + (sep if parts[-1] else 0.0)
        if parts[-1] and used + need > budget:
            parts.append([])
            used, need = 0.0, widths[c]
        parts[-1].append(c)
        used += need
    return parts


def layout(table: Table, avail: float, sizes: tuple[float, ...] = SIZES) -> tuple[float, bool, list[list[int]],
                                                                                    list[float]]:
    """``(font size, stacked, column parts, widths)``: the largest size at which the table fits ``avail`` points,
    else stacked spreads, else column parts at the smallest size."""
    sizes = tuple(max(MIN_FONT, s) for s in sizes)
    for stacked in (False, True):
        for size in sizes:
            w = _fit_wrap(table, _widths(table, size, stacked), avail)
            if sum(w) + PAD * (len(w) - 1) <= avail:
                return size, stacked, [list(range(table.ncol))], w
    size = sizes[-1]
    w = _widths(table, size, True)
    parts = _parts(table, w, avail)
    return size, True, parts, w


def draw(flow, table: Table, sizes: tuple[float, ...] = SIZES) -> None:
    """Lay ``table`` out on the pages of ``flow`` (a :class:`reports.pages.PageFlow`) from its current position."""
    if not table.rows and not table.header:
        return
    size, stacked, parts, w = layout(table, flow.width, sizes)
    for k, cols in enumerate(parts):
        label = f"part {k + 1} of {len(parts)}" if len(parts) > 1 else ""
        _draw_part(flow, table, cols, w, size, stacked, label)
        flow.space(size * LEADING * 0.6)
    for note in table.notes:
        flow.text(note, max(MIN_FONT, 7.5), color="0.2")


def _text(flow, x: float, y: float, s: str, size: float, ha: str = "left", **style) -> None:
    flow.fig.text(x / flow.w_pt, y / flow.h_pt, s, fontsize=size, family=FAMILY, va="top", ha=ha,
                  parse_math=False, **style)


def _draw_part(flow, table: Table, cols: list[int], w: list[float], size: float, stacked: bool, label: str) -> None:
    line_h = size * LEADING
    xs, x = {}, MARGIN_X
    for c in cols:
        xs[c] = x
        x += w[c] + PAD
    total = x - PAD - MARGIN_X
    aligns = {c: _col_align(table, c) for c in cols}

    head = _header_cells(table, xs, w, aligns, size)  # header rows: (x0, x1, lines, ha) per cell
    head_h = sum(max((len(c[2]) for c in cells), default=0) * line_h + (3 if cells else 0) for cells in head)

    def draw_header() -> None:
        if label:
            _text(flow, MARGIN_X, flow.y, label, size, style="italic", color="0.3")
            flow.y -= line_h
        for cells in head:
            if not cells:
                continue
            for x0, x1, lines, ha in cells:
                xx = x0 if ha == "left" else x1 if ha == "right" else (x0 + x1) / 2
                for i, line in enumerate(lines):
                    _text(flow, xx, flow.y - i * line_h, line, size, ha=ha, weight="bold")
                if ha == "center":
                    _rule(flow, x0, x1, flow.y - len(lines) * line_h + 0.1 * size, 0.4)
            flow.y -= max(len(c[2]) for c in cells) * line_h + 3
        _rule(flow, MARGIN_X, MARGIN_X + total, flow.y + 2.0, 0.7)

    def cell_text(row: list[Cell], c: int) -> str:
        if c >= len(row):
            return ""
        if c == table.wrap:
            return "\n".join(wrap_cell(row[c].text, w[c], size, "bold" if row[c].bold else "normal"))
        return _stack(row[c].text) if stacked else row[c].text

    first = True
    for i, row in enumerate(table.rows):
        texts = [cell_text(row, c) for c in cols]
        h = max(len(t.split("\n")) for t in texts) * line_h + 1.5
        if first:
            flow.ensure(head_h + h + (line_h if label else 0))
            draw_header()
            first = False
        elif flow.y - h * (2 if table.kind(i) == "section" else 1) < MARGIN_BOTTOM:
            flow.new_page()
            draw_header()
        kind = table.kind(i)
        if kind == "section":
            if row and row[0].text:
                _text(flow, MARGIN_X, flow.y - 1.0, row[0].text, size, weight="bold", color=row[0].color or "black")
            flow.y -= h
            continue
        if i % 2 == 1 and kind == "data":
            flow.fig.add_artist(Rectangle((MARGIN_X / flow.w_pt, (flow.y - h + 0.2 * size) / flow.h_pt),
                                          total / flow.w_pt, h / flow.h_pt, transform=flow.fig.transFigure,
                                          facecolor="0.94", edgecolor="none", zorder=-1))
        if kind == "reference" and (i == 0 or table.kind(i - 1) != "reference"):
            _rule(flow, MARGIN_X, MARGIN_X + total, flow.y + 1.0, 0.4)
        _draw_cells(flow, row, cols, texts, xs, w, kind, size)
        flow.y -= h
    _rule(flow, MARGIN_X, MARGIN_X + total, flow.y + 0.15 * size, 0.7)
    flow.y -= 3


def _header_cells(table: Table, xs: dict[int, float], w: list[float], aligns: dict[int, str],
                  size: float) -> list[list[tuple[float, float, list[str], str]]]:
    """The header rows of :func:`_draw_part` over the columns placed at ``xs``: ``(x0, x1, lines, ha)`` per cell
    (a spanning cell centred over its columns, the last row aligned as its column)."""
    head: list[list[tuple[float, float, list[str], str]]] = []
    for hi, hrow in enumerate(table.header):
        cells, c = [], 0
        for text, span in hrow:
            span_cols = [cc for cc in range(c, c + span) if cc in xs]
            c += span
            if not span_cols or not text:
                continue
            x0, x1 = xs[span_cols[0]], xs[span_cols[-1]] + w[span_cols[-1]]
            last = hi == len(table.header) - 1
            ha = ("left" if aligns[span_cols[0]] == "left" else "right") if last and span == 1 else "center"
            cells.append((x0, x1, wrap_words(text, x1 - x0, size, "bold"), ha))
        head.append(cells)
    return head


def _draw_cells(flow, row: list[Cell], cols: list[int], texts: list[str], xs: dict[int, float], w: list[float],
                kind: str, size: float) -> None:
    """One row's cells of :func:`_draw_part` (``texts``: each column's wrapped text; a reference row grey and
    italic)."""
    line_h = size * LEADING
    for k, c in enumerate(cols):
        cell = row[c] if c < len(row) else Cell("")
        if not cell.show or not cell.text:
            continue
        style: dict = {"weight": "bold" if cell.bold else "normal"}
        if cell.color:
            style["color"] = cell.color
        if kind == "reference":
            style.update(color="0.35", style="italic")
        ha = "left" if cell.align == "left" else "right"
        xx = xs[c] if ha == "left" else xs[c] + w[c]
        for j, line in enumerate(texts[k].split("\n")):
            _text(flow, xx, flow.y - j * line_h, line, size, ha=ha, **style)


def _rule(flow, x0: float, x1: float, y: float, lw: float) -> None:
    flow.fig.add_artist(Line2D([x0 / flow.w_pt, x1 / flow.w_pt], [y / flow.h_pt, y / flow.h_pt],
                               transform=flow.fig.transFigure, lw=lw, color="0.3"))


# --- HTML ------------------------------------------------------------------------------------------------------
def _sort_attr(cell: Cell) -> str:
    key = cell.sort
    if key is None:
        return ""
    if isinstance(key, float) and not math.isfinite(key):
        key = 1e300
    return f' data-sort="{html.escape(str(key))}"'


def to_html(table: Table, table_id: str = "") -> str:
    """The table as an HTML ``<table>`` (classes: ``num``, ``best``, ``failed``, ``nc``, ``reference``); sortable
    by a click on a column head of its last header row when ``table.sortable``."""
    cls = "tb sortable" if table.sortable else "tb"
    ident = f' id="{html.escape(table_id)}"' if table_id else ""
    out = [f'<table class="{cls}"{ident}>', "<thead>"]
    for hi, hrow in enumerate(table.header):
        out.append("<tr>")
        for text, span in hrow:
            sp = f' colspan="{span}"' if span > 1 else ""
            sort = ' class="sort" title="click to sort"' if table.sortable and hi == len(table.header) - 1 else ""
            out.append(f"<th{sp}{sort}>{html.escape(text)}</th>")
        out.append("</tr>")
    out.append("</thead><tbody>")
    for i, row in enumerate(table.rows):
        kind = table.kind(i)
        if kind == "section":
            color = f' style="color:{row[0].color}"' if row and row[0].color else ""
            out.append(f'<tr class="section"><th colspan="{table.ncol}" class="txt"{color}>'
                       f"{html.escape(row[0].text if row else '')}</th></tr>")
            continue
        out.append(f'<tr class="{kind}">')
        for cell in row:
            classes = ["num" if cell.align != "left" else "txt"]
            if cell.bold:
                classes.append("best")
            if cell.text == "FAILED":
                classes.append("failed")
            elif cell.text.endswith("†"):
                classes.append("nc")
            style = f' style="color:{cell.color}"' if cell.color and kind == "data" else ""
            out.append(f'<td class="{" ".join(classes)}"{style}{_sort_attr(cell)}>{html.escape(cell.text)}</td>')
        out.append("</tr>")
    out.append("</tbody></table>")
    for note in table.notes:
        out.append(f'<p class="note">{html.escape(note)}</p>')
    return "\n".join(out)


def from_frame(df, best: dict | None = None, repeat: int = 1, sortable: bool = True) -> Table:
    """A display DataFrame (strings, as :func:`benchmark.tables.paper_table` writes them) as a :class:`Table`:
    text columns left, numbers right, ``best`` (column -> row index, ``df.attrs["best"]``) bold, FAILED and
    not-converged rows coloured, ``status == "reference"`` rows as references."""
    best = df.attrs.get("best", {}) if best is None else best
    cols = [str(c) for c in df.columns]
    text_cols = {"predictor", "filter", "status", "note", "detector", "kind", "thresholds"}
    rows, kinds = [], []
    for i, rec in enumerate(df.to_dict(orient="records")):
        status = str(rec.get("status", ""))
        kinds.append("reference" if status == "reference" else "data")
        color = "firebrick" if status == "FAILED" else "#9a5200" if status == "not converged" else None
        row = []
        for c in cols:
            text = str(rec[c])
            left = c in text_cols
            try:
                sort: float | str | None = float(text.split(" ")[0].rstrip("†*"))
            except ValueError:
                sort = text
            row.append(Cell(text, align="left" if left else "right", bold=best.get(c) == i and bool(text),
                            color=color, sort=sort))
        rows.append(row)
    return Table(header=[[(c, 1) for c in cols]], rows=rows, kinds=kinds, repeat=repeat, sortable=sortable)
