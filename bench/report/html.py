"""A self-contained HTML report: sections of text, tables and embedded figures.

Figures are PNG files embedded as base64 data URIs, so the report opens
offline from a single file. One line of script marks the page once loaded:
``<body data-images="ok">`` when every image decoded (``"broken"``
otherwise), which a headless browser test reads. The file is written
atomically.
"""

from __future__ import annotations

import base64
import html
from dataclasses import dataclass, field
from pathlib import Path

from calib.io import atomic_write_text

__all__ = ["Report", "Section"]

_CSS = """
body { font-family: system-ui, sans-serif; max-width: 1100px; margin: 2em auto; color: #222;
       line-height: 1.45; padding: 0 1em; }
h1 { border-bottom: 2px solid #446; padding-bottom: .2em; }
h2 { color: #335; margin-top: 2em; border-bottom: 1px solid #ccd; }
table { border-collapse: collapse; margin: 1em 0; font-size: 90%; }
th, td { border: 1px solid #bbc; padding: .25em .6em; text-align: right; }
th { background: #eef; }
td.l, th.l { text-align: left; }
pre { background: #f6f6fa; padding: .8em; overflow-x: auto; font-size: 85%; }
figure { margin: 1em 0; } figcaption { font-size: 90%; color: #555; }
img { max-width: 100%; border: 1px solid #ddd; }
.ok { color: #161; font-weight: bold; } .bad { color: #a11; font-weight: bold; }
"""


_CHECK = (
    "window.addEventListener('load',function(){var ok=Array.prototype.every.call("
    "document.images,function(i){return i.complete&&i.naturalWidth>0;});"
    "document.body.setAttribute('data-images',ok?'ok':'broken');});"
)


@dataclass
class Section:
    """One report section: HTML fragments appended in order.

    Attributes
    ----------
    title : str
    parts : list of str
        HTML fragments.
    """

    title: str
    parts: list[str] = field(default_factory=list)

    def text(self, s: str) -> Section:
        """Append a paragraph of (escaped) text; return the section."""
        self.parts.append(f"<p>{html.escape(s)}</p>")
        return self

    def pre(self, s: str) -> Section:
        """Append preformatted (escaped) text; return the section."""
        self.parts.append(f"<pre>{html.escape(s)}</pre>")
        return self

    def table(self, header: list[str], rows: list[list], *, left: int = 1) -> Section:
        """Append a table; return the section.

        Parameters
        ----------
        header : list of str
        rows : list of list
            Cells; floats shown with 6 significant digits.
        left : int
            The first ``left`` columns are left-aligned.

        Returns
        -------
        Section
        """

        def cell(tag, v, k):
            cls = ' class="l"' if k < left else ""
            txt = f"{v:.6g}" if isinstance(v, float) else str(v)
            return f"<{tag}{cls}>{html.escape(txt)}</{tag}>"

        head = "".join(cell("th", h, k) for k, h in enumerate(header))
        body = "".join(
            "<tr>" + "".join(cell("td", v, k) for k, v in enumerate(r)) + "</tr>" for r in rows
        )
        self.parts.append(f"<table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>")
        return self

    def figure(self, png: str | Path, caption: str) -> Section:
        """Append a PNG file embedded as a data URI, with its caption; return the section."""
        data = base64.b64encode(Path(png).read_bytes()).decode("ascii")
        self.parts.append(
            f'<figure><img alt="{html.escape(caption)}" src="data:image/png;base64,{data}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>"
        )
        return self


@dataclass
class Report:
    """The whole report.

    Attributes
    ----------
    title : str
    intro : str
        Plain text, escaped.
    sections : list of Section
    intro_html : str
        Introduction as HTML (replaces ``intro`` when given).
    """

    title: str
    intro: str = ""
    sections: list[Section] = field(default_factory=list)
    intro_html: str = ""

    def section(self, title: str) -> Section:
        """A new section appended to the report."""
        s = Section(title)
        self.sections.append(s)
        return s

    def html(self) -> str:
        """The page: title, introduction, table of contents, sections, the image check."""
        toc = "".join(
            f'<li><a href="#s{k}">{html.escape(s.title)}</a></li>'
            for k, s in enumerate(self.sections)
        )
        body = "".join(
            f'<h2 id="s{k}">{html.escape(s.title)}</h2>' + "".join(s.parts)
            for k, s in enumerate(self.sections)
        )
        return (
            '<!DOCTYPE html><html lang="en"><head><meta charset="utf-8">'
            f"<title>{html.escape(self.title)}</title><style>{_CSS}</style></head><body>"
            f"<h1>{html.escape(self.title)}</h1><p>{self.intro_html or html.escape(self.intro)}</p>"
            f"<ul>{toc}</ul>{body}<script>{_CHECK}</script></body></html>"
        )

    def write(self, path: str | Path) -> Path:
        """Write :meth:`html` to ``path`` atomically; return ``path``."""
        atomic_write_text(path, self.html())
        return Path(path)
