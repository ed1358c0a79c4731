"""One report, two renderings: the HTML page and its Markdown twin, numbers tied to the data.

Every number a sentence or a table cell quotes is a :class:`Number`: the value
read from the summary record by its path, with the format it is printed in.
The HTML rendering marks it ``<span data-key="path" data-fmt="fmt"
data-scale="scale">``, so a test can read the rendered page, look each number
up in ``summary.json`` and compare; the Markdown rendering (``summary.md``)
prints the same text. A cell without a value is a :class:`Missing` with the
reason (never ``None``).
"""

from __future__ import annotations

import html
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from bench.report.html import Report

__all__ = ["Document", "Missing", "Number", "lookup"]


def lookup(record: Mapping[str, Any], key: str) -> Any:
    """The value at ``key`` (``"/"``-separated path of keys or list indices) in ``record``."""
    v: Any = record
    for part in key.split("/"):
        v = v[int(part)] if isinstance(v, list) else v[part]
    return v


@dataclass(frozen=True)
class Number:
    """A quoted number: ``format(value * scale, fmt)`` of the record's value at ``key``.

    Attributes
    ----------
    key : str
        Path in the summary record (:func:`lookup`).
    value : float or int or str
        The record's value there.
    fmt : str
        Format spec of the printed text (``"s"`` for strings).
    scale : float
        Printed value per recorded value (100 for a share printed in percent).
    """

    key: str
    value: Any
    fmt: str
    scale: float = 1.0

    @property
    def text(self) -> str:
        """The printed text."""
        v = (
            self.value
            if isinstance(self.value, str) or self.scale == 1
            else self.value * self.scale
        )
        return format(v, self.fmt)

    def html(self) -> str:
        """``<span data-key=...>text</span>``."""
        return (
            f'<span class="n" data-key="{html.escape(self.key)}" data-fmt="{html.escape(self.fmt)}"'
            f' data-scale="{self.scale!r}">{html.escape(self.text)}</span>'
        )


@dataclass(frozen=True)
class Missing:
    """A table cell without a value, and why (shown as a dash with the reason as a tooltip)."""

    reason: str


Part = str | Number
Cell = str | Number | Missing


def _html_parts(parts: Sequence[Part]) -> str:
    return "".join(p.html() if isinstance(p, Number) else html.escape(p) for p in parts)


def _md_parts(parts: Sequence[Part]) -> str:
    return "".join(p.text if isinstance(p, Number) else p for p in parts)


def _html_cell(tag: str, v: Cell, left: bool) -> str:
    cls = ' class="l"' if left else ""
    if isinstance(v, Missing):
        return f'<{tag}{cls} title="{html.escape(v.reason)}">&ndash;</{tag}>'
    inner = v.html() if isinstance(v, Number) else html.escape(v)
    return f"<{tag}{cls}>{inner}</{tag}>"


def _md_cell(v: Cell) -> str:
    if isinstance(v, Missing):
        return "-"
    return (v.text if isinstance(v, Number) else v).replace("|", "\\|")


@dataclass
class Document:
    """Sections of sentences, tables and figures, rendered as HTML and as Markdown.

    Attributes
    ----------
    record : dict
        The summary record every :meth:`num` reads.
    folder : Path
        Where ``summary.md`` goes (its figure links are relative to it).
    title : str
    intro : sequence of (str, Number)
    report : Report
        The HTML rendering being built.
    md : list of str
        The Markdown lines being built.
    """

    record: Mapping[str, Any]
    folder: Path
    title: str
    intro: Sequence[Part] = ()
    report: Report = field(init=False)
    md: list[str] = field(init=False)
    _section: Any = field(init=False, default=None)

    def __post_init__(self) -> None:
        self.report = Report(self.title)
        self.report.intro_html = _html_parts(self.intro)
        self.md = [f"# {self.title}", "", _md_parts(self.intro), ""]

    def num(self, key: str, fmt: str, scale: float = 1.0) -> Number:
        """The record's value at ``key`` as a :class:`Number` printed with ``fmt``."""
        return Number(key, lookup(self.record, key), fmt, scale)

    def section(self, title: str) -> Document:
        """Start a section; return the document."""
        self._section = self.report.section(title)
        self.md += [f"## {title}", ""]
        return self

    def text(self, *parts: Part) -> Document:
        """A paragraph of text and numbers; return the document."""
        self._section.parts.append(f"<p>{_html_parts(parts)}</p>")
        self.md += [_md_parts(parts), ""]
        return self

    def table(self, header: Sequence[str], rows: Sequence[Sequence[Cell]], left: int = 1):
        """A table (HTML ``<table>``, Markdown pipes in ``summary.md``); return the document.

        Parameters
        ----------
        header : sequence of str
        rows : sequence of sequence of (str, Number, Missing)
        left : int
            The first ``left`` columns are left-aligned.
        """
        head = "".join(_html_cell("th", h, k < left) for k, h in enumerate(header))
        body = "".join(
            "<tr>" + "".join(_html_cell("td", v, k < left) for k, v in enumerate(r)) + "</tr>"
            for r in rows
        )
        notes = sorted({v.reason for r in rows for v in r if isinstance(v, Missing)})
        self._section.parts.append(
            f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"
            + "".join(f'<p class="note">A dash: {html.escape(n)}.</p>' for n in notes)
        )
        self.md.append("| " + " | ".join(_md_cell(h) for h in header) + " |")
        self.md.append("|" + " --- |" * len(header))
        self.md += ["| " + " | ".join(_md_cell(v) for v in r) + " |" for r in rows]
        self.md += [""] + [f"A dash: {n}." for n in notes] + ([""] if notes else [])
        return self

    def pre(self, text: str, source: str) -> Document:
        """A file's fixed-width text, verbatim (``data-source``: the file); return the document."""
        self._section.parts.append(
            f'<pre data-source="{html.escape(source)}">{html.escape(text)}</pre>'
        )
        self.md += ["```", text.rstrip("\n"), "```", ""]
        return self

    def figure(self, png: str | Path, caption: str) -> Document:
        """An embedded figure (HTML) or a link to its file (Markdown); return the document."""
        self._section.figure(png, caption)
        rel = Path(png).resolve().relative_to(Path(self.folder).resolve())
        self.md += [f"![{caption}]({rel.as_posix()})", ""]
        return self

    def markdown(self) -> str:
        """The ``summary.md`` text."""
        return "\n".join(self.md).rstrip("\n") + "\n"
