"""The run report's text machinery, and the reader of a rendered report.

:class:`ReportText` and :func:`check_report` read a report page (the written
``report.html`` or the page headless Chromium built; tests/test_pipeline.py
uses them on a real run) and check every quoted number against the summary
record. The tests here check the machinery on small records: a number is
printed from its value, a cell without a value is a dash with its reason, a
verdict follows its numbers, the estimate figure draws the truth and no
zero-length error bar, and files are written with the usual mode.
"""

from __future__ import annotations

import os
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from bench.report.document import Document, Missing, Number
from bench.report.run_text import z_verdict

__all__ = [
    "NUMBER",
    "REFERENCE",
    "ReportText",
    "check_claims",
    "check_numbers",
    "lookup",
    "markdown_numbers",
    "read_report",
    "unquoted_numbers",
]

#: a number standing alone (not part of a name such as a2 or theta01)
NUMBER = re.compile(r"(?<![\w.])[-+]?\d+(?:\.\d+)?(?:e[-+]?\d+)?(?![\w])")
#: numbers that name things rather than state results
REFERENCE = re.compile(
    r"\b(?:Tables?|Figures?|Fig\.|case|posture|section)\s+\d+(?:\.\d+)?(?:-\d+(?:\.\d+)?)?"
)


def lookup(record, key: str):
    """The value at a ``/``-separated path (keys or list indices) of ``record``."""
    v = record
    for part in key.split("/"):
        v = v[int(part)] if isinstance(v, list) else v[part]
    return v


class ReportText(HTMLParser):
    """Visible text (outside script, style and verbatim file excerpts) and the quoted numbers.

    Attributes
    ----------
    text : list of str
        Visible text outside the number spans, in order.
    full : list of str
        All visible text but the file excerpts, numbers included (``"".join`` it;
        a space stands for each tag but a number's span).
    numbers : list of (key, fmt, scale, text)
        Every ``<span data-key>``.
    pre_sources : list of (source, text)
        Every ``<pre data-source>`` (a file's excerpt, checked against the file).
    tables : int
        ``<table>`` elements.
    """

    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.text: list[str] = []
        self.full: list[str] = []
        self.numbers: list[tuple[str, str, float, str]] = []
        self.pre_sources: list[tuple[str, str]] = []
        self.tables = 0
        self._skip = 0
        self._num: list | None = None
        self._pre: list | None = None

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag != "span":  # cells, paragraphs, headings: words do not run together
            self.full.append(" ")
        if tag in ("script", "style", "title"):
            self._skip += 1
        elif tag == "table":
            self.tables += 1
        elif tag == "span" and "data-key" in a:
            self._num = [a["data-key"], a["data-fmt"], float(a["data-scale"]), ""]
        elif tag == "pre" and "data-source" in a:
            self._pre = [a["data-source"], ""]

    def handle_endtag(self, tag):
        if tag != "span":
            self.full.append(" ")
        if tag in ("script", "style", "title"):
            self._skip -= 1
        elif tag == "span" and self._num is not None:
            self.numbers.append(tuple(self._num))
            self._num = None
        elif tag == "pre" and self._pre is not None:
            self.pre_sources.append(tuple(self._pre))
            self._pre = None

    def handle_data(self, data):
        if self._skip:
            return
        if self._pre is None:
            self.full.append(data)
        if self._num is not None:
            self._num[3] += data
        elif self._pre is not None:
            self._pre[1] += data
        else:
            self.text.append(data)


def read_report(page: str) -> ReportText:
    """Parse a report page."""
    r = ReportText()
    r.feed(page)
    r.close()
    return r


def unquoted_numbers(text: str) -> list[str]:
    """Numbers in ``text`` that are neither quoted values nor references (Table 3.1, case 7)."""
    return NUMBER.findall(REFERENCE.sub(" ", text))


#: the printed unit of each recorded quantity that is not printed as recorded: shares and
#: damping ratios in percent, time constants in minutes; every other number as recorded
SCALES = {
    "explained_median": 100.0,
    "truth_damping_ratio": 100.0,
    "identified_damping": 100.0,
    "time_constant_s": 1 / 60,
    "true_time_constant_s": 1 / 60,
}


def check_numbers(page: str, summary, folder: Path) -> ReportText:
    """Every quoted number of ``page`` is its value in ``summary``; no other number, no None.

    Returns the parsed page for further checks.
    """
    r = read_report(page)
    assert len(r.numbers) > 50 and r.tables >= 5
    for key, fmt, scale, text in r.numbers:
        v = lookup(summary, key)
        name = next(p for p in reversed(key.split("/")) if not p.isdigit())
        assert scale == SCALES.get(name, 1.0), key
        if fmt == "s":
            assert text == str(v), key
            continue
        assert text == format(v if scale == 1 else v * scale, fmt), (key, text, v)
        # read back as a number: within half a unit of the last digit printed
        x, shown = v * scale, float(text)
        if "e" in text:
            assert shown == pytest.approx(x, rel=0.05), (key, text, v)
        else:
            digits = len(text.split(".")[1]) if "." in text else 0
            assert abs(shown - x) <= 0.5 * 10.0**-digits * (1 + 1e-9), (key, text, v)
    visible = " ".join(r.text)
    assert "None" not in visible and not re.search(r"\bnan\b", visible, re.I)
    for line in visible.splitlines():  # no raw Markdown: tables, headings, emphasis
        assert not re.fullmatch(r"\s*\|.*\|\s*", line), line
        assert not re.match(r"\s*#{1,6} ", line) and "**" not in line, line
    assert "| ---" not in visible
    assert unquoted_numbers(visible) == [], unquoted_numbers(visible)
    for source, text in r.pre_sources:  # verbatim excerpts of the run's own files
        assert text == (folder / source).read_text(), source
    return r


def markdown_numbers(md: str) -> list[str]:
    """The numbers of ``summary.md`` outside code blocks and figure file names, sorted."""
    md = re.sub(r"```.*?```", " ", md, flags=re.S)
    md = re.sub(r"\]\([^)]*\)", "]", md)
    return sorted(unquoted_numbers(md))


def _phrase(prefix: str, agree, names) -> str:
    return prefix + ", ".join(
        f"{n} {agree[n]['z_rms']:.2f} (range {agree[n]['z_rms_honest_range'][0]:.2f}-"
        f"{agree[n]['z_rms_honest_range'][1]:.2f})"
        for n in names
    )


def check_claims(text: str, s) -> None:
    """Each verdict of the report follows the numbers of ``s`` (the summary record)."""
    text = re.sub(r"\s+", " ", text)
    dd = s["decomposition"]
    for agree in (
        dd["selected_only"]["agreement_where_coherence_above_0.9"],
        dd["bias_where_compliance_is_elsewhere_too"],
    ):
        agree = {n: v for n, v in agree.items() if v["z_rms_honest_range"] is not None}
        lo_hi = {n: v["z_rms_honest_range"] for n, v in agree.items()}
        above = [n for n, v in agree.items() if v["z_rms"] > lo_hi[n][1]]
        below = [n for n, v in agree.items() if v["z_rms"] < lo_hi[n][0]]
        within = [n for n in agree if n not in above + below]
        for prefix, names in (
            ("the errors are consistent with their standard errors for ", within),
            ("the errors exceed their standard errors for ", above),
            ("the standard errors overstate the errors for ", below),
        ):
            if names:
                assert _phrase(prefix, agree, names) in text, (prefix, names)
    assert "exact up to noise" not in text  # the claim the numbers never backed
    cases = s["static_cases"]
    sels = {sel for r in cases.values() for sel in r}

    def conv(r, sel):
        return r.get(sel, {}).get("converged", True)

    never = sorted(sel for sel in sels if all(not conv(r, sel) for r in cases.values()))
    some = [s_ for s_ in sels if s_ not in never and any(not conv(r, s_) for r in cases.values())]
    if some:  # the sentence names them, after those that never converged
        m = re.search(r"Of the selections, ([^:]*) did not converge in some runs:", text)
        assert m and all(sel in m[1] for sel in some), some
    if never:
        assert re.search(
            rf"Of the selections, {re.escape(', '.join(never))}[^.]*did not converge in any run",
            text,
        )
        for sel in never:  # its table row (HTML cells or Markdown pipes) says so for every run
            rows = re.findall(rf"{sel}(?: \|)?((?: did not converge(?: \|)?)+)", text)
            assert max(r.count("did not converge") for r in rows) == len(cases), sel
    if not never and not some:
        assert "Every selection converged in every run." in text
    limit = s["report_limits"]["holdout_over_floor"]
    high = [k for k, v in s["static"].items() if v["holdout_after_over_floor"] > limit]
    if high:
        assert "Calibrated held-out error above" in text
        for k in high:
            assert f"run {k} ({s['static'][k]['holdout_after_over_floor']:.2f}x)" in text
    else:
        assert "Every run's calibrated held-out error is within" in text
    m = s["modal"]
    n_model = len(m["matches"]) + len(m["unmatched_truth_hz"])
    assert f"Identified {len(m['matches'])} of the model's {n_model} modes" in text
    worst = max(abs(x["error_percent"]) for x in m["matches"])
    assert f"largest frequency error {worst:.2f} %" in text


# -- the machinery on small records ----------------------------------------------------------


def _doc(tmp_path, record):
    return Document(record, tmp_path, "t", ("seed ", Number("seed", record["seed"], "d")))


def test_numbers_are_printed_from_the_record_and_missing_cells_are_dashes(tmp_path):
    rec = {"seed": 7, "a": {"share": 0.8312, "list": [1.5, 2.25]}, "n": 12}
    doc = _doc(tmp_path, rec).section("S")
    doc.text("explains ", doc.num("a/share", ".1f", 100), " %")
    doc.table(
        ["x", "y"],
        [["one", doc.num("a/list/1", ".2f")], ["two", Missing("no line")]],
    )
    page = doc.report.html()
    r = read_report(page)
    assert r.numbers[0] == ("seed", "d", 1.0, "7")
    assert ("a/share", ".1f", 100.0, "83.1") in r.numbers
    assert ("a/list/1", ".2f", 1.0, "2.25") in r.numbers
    assert "None" not in page and "<table>" in page and "A dash: no line." in page
    md = doc.markdown()
    assert "explains 83.1 %" in md and "| two | - |" in md and "A dash: no line." in md
    assert unquoted_numbers(" ".join(r.text)) == []


def test_z_verdict_follows_the_numbers():
    assert z_verdict(1.0, (0.9, 1.2)) == "within"
    assert z_verdict(1.3, (0.9, 1.2)) == "above"
    assert z_verdict(0.14, (0.9, 1.2)) == "below"


def test_estimate_figure_draws_the_truth_and_no_zero_length_error_bar(tmp_path, monkeypatch):
    import bench.report.figures as figures

    drawn = []
    monkeypatch.setattr(figures, "save_figure", lambda fig, path: drawn.append(fig) or path)
    rec = {
        "unit": "in",
        "runs": {
            "I": {
                "truth": 15.75,
                "cases": {
                    "auto": {"estimate": 15.7501, "std": 2e-4},
                    "case 5": {"estimate": 15.7512, "std": None},
                    "case 7": {"estimate": 99.0, "std": 1.0, "converged": False},
                },
            },
            "II": {"truth": 15.7502, "cases": {"auto": {"estimate": 15.7499, "std": 3e-4}}},
        },
    }
    figures.plot_estimate_record(rec, "b2", tmp_path / "b2.png")
    (ax,) = drawn[0].axes
    from matplotlib.container import ErrorbarContainer

    bars = [c for c in ax.containers if isinstance(c, ErrorbarContainer)]
    segments = [seg for c in bars for coll in c.lines[2] for seg in coll.get_segments()]
    lengths = sorted(abs(seg[1][1] - seg[0][1]) for seg in segments)
    # the two identifiable estimates only, +/- 2 standard errors each
    np.testing.assert_allclose(lengths, [8e-4, 1.2e-3], rtol=1e-9)
    in_bars = {id(coll) for c in bars for coll in c.lines[2]}
    truth = [
        seg for coll in ax.collections if id(coll) not in in_bars for seg in coll.get_segments()
    ]
    assert sorted(seg[0][1] for seg in truth) == [15.75, 15.7502]
    ys = [y for line in ax.lines for y in line.get_ydata()]
    assert 15.7512 in ys and 99.0 not in ys  # unidentifiable drawn bare, unconverged not at all
    assert "case 7" in ax.get_title()


def test_atomic_writer_honours_the_umask(tmp_path):
    from calib.io.atomic import (
        atomic_output,
        atomic_write_bytes,
        atomic_write_group,
        atomic_write_text,
    )

    old = os.umask(0o027)
    try:
        atomic_write_text(tmp_path / "a.txt", "x")
        atomic_write_bytes(tmp_path / "b.bin", b"x")
        atomic_write_group([(tmp_path / "c.txt", b"x")])
        with atomic_output(tmp_path / "d.txt") as tmp:
            tmp.write_text("x")
    finally:
        os.umask(old)
    for name in ("a.txt", "b.bin", "c.txt", "d.txt"):
        assert (tmp_path / name).stat().st_mode & 0o777 == 0o640, name
    os.chmod(tmp_path / "a.txt", 0o600)  # an existing file keeps its mode
    atomic_write_text(tmp_path / "a.txt", "y")
    assert (tmp_path / "a.txt").stat().st_mode & 0o777 == 0o600
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.bin", "c.txt", "d.txt"]
